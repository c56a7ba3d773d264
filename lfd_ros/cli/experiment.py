"""lfd-experiment: the thesis' evaluation (section 4), reproduced in simulation, end to end.

    lfd-experiment {watering,drawing,orientation,all} [--out results] [--seed N] [--reuse]
                   [--demos N] [--quick] [--no-realtime] [--results-md PATH]

For the robot tasks it starts ``lfd_sim``, ``lfd_recorder``, ``lfd_demonstrator``,
``lfd_learner``, ``lfd_playback`` and ``lfd_controller`` as processes on a private
ROS_DOMAIN_ID with localhost discovery, runs the protocol over topics and services only,
and stops every process it started (also on Ctrl-C, SIGTERM or an error):

1. demonstrate: the sim in teach mode (lockstep), the scripted teacher guides the arm N
   times, the recorder writes one bag per demonstration (``OUT/<task>/bags/<task>``);
2. learn: ``learner/learn`` writes ``OUT/<task>/model.npz``;
3. reproduce: the sim out of teach mode, the arm reset to the learned start pose, the
   controller started for the variant, ``playback/start``; the recorder records what the
   arm did, this tool logs the setpoints; one full reproduction per variant
   (watering: K_var, K_min, K_max; drawing: force feedback off and on);
4. generalise (watering): new start (+0.05 m x, +pi/66 about y) and goal (+0.15 m z,
   -pi/16 about y), 4.2.3;
5. realtime check: the main variant's reproduction (watering: K_var, drawing: K_var_fb)
   again with the sim on the wall clock at 1 kHz, for the controller's period statistics.

What a task brings -- scene, tool, demonstrator plan, variants, generalisation, report --
is its registry entry (:mod:`lfd_ros.tasks`); TASK is any registered task.
``orientation`` is the Fig. 5 ablation (no robot needed). Output per task:
``OUT/<task>/metrics.json``, ``report.md`` and PNG figures; bags and the model are kept
(``--reuse`` skips the recording and learns from the kept bags), with
``bags/fingerprint.json`` saying what they came from (the constraint experiment reuses the
drawing task's model when it matches). Progress: a tqdm bar per phase in a terminal,
plain lines otherwise (:mod:`lfd_ros.experiment.progress`).
"""
import argparse
import os
import signal
import sys

from lfd_ros.cli.common import CliError, run
from lfd_ros.experiment.progress import run_plan
from lfd_ros.experiment.robot import Progress, RobotExperiment  # noqa: F401  (re-exported)
from lfd_ros.tasks import get_task, resolve, task_names

PROG = 'lfd-experiment'


def build_parser():
    p = argparse.ArgumentParser(prog=PROG, description='Reproduce the thesis\' evaluation '
                                '(Fig. 5-12, Tables 1-2) in simulation, over ROS 2 topics.')
    p.add_argument('task', choices=task_names() + ('all',),
                   help='a registered task, or all of them')
    p.add_argument('--out', default='results', help='output directory (default: results/)')
    p.add_argument('--seed', type=int, default=0, help='seed of the demonstrator and the sim')
    p.add_argument('--reuse', action='store_true',
                   help='skip recording: learn from the bags kept in OUT/<task>/bags')
    p.add_argument('--demos', type=int, default=None, help='number of demonstrations '
                   '(default: 5, as in the thesis)')
    p.add_argument('--quick', action='store_true', help='shortened protocol for tests: 2 '
                   'short demonstrations, no realtime check, short holds')
    p.add_argument('--no-realtime', action='store_true', help='skip the 1 kHz wall-clock check')
    p.add_argument('--ft', choices=('compensated', 'raw'), default='compensated',
                   help="F/T path: the sim's compensated wrench, or (raw) the Bota-like raw "
                   'stream through lfd_robot_adapter, with the tool calibrated by '
                   'lfd-ft-calibrate first -- the real arm\'s chain (lfd_sim also leaves '
                   'franka/ee_pose to the adapter)')
    p.add_argument('--results-md', default=None, metavar='PATH',
                   help='also write one results page with every task\'s tables, stamped '
                   'with the commit and the machine (scripts/quickstart.sh: docs/results.md)')
    p.add_argument('--realtime-layout', choices=('auto', 'shared', 'split'), default='auto',
                   help='CPUs of the realtime check\'s 1 kHz pair: one core for both, the '
                   'other processes on the rest (shared, = auto, the default), or a core '
                   'each (split)')
    return p


def main(argv=None):
    # SIGTERM -> KeyboardInterrupt so every ``finally`` stops its processes.
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    sys.exit(run(PROG, _main, argv))


def _main(argv):
    args = build_parser().parse_args(argv)
    from lfd_ros.experiment.client import OrchestrationError   # rclpy: only when running
    try:
        return _run(args, argv)
    except OrchestrationError as exc:      # names the task and its node logs
        raise CliError(str(exc)) from None


def _run(args, argv=None):
    # 'all': every task that runs on its own (a part_of task runs inside its group's)
    tasks = ([t for t in task_names() if not get_task(t).part_of] if args.task == 'all'
             else (args.task,))
    os.makedirs(args.out, exist_ok=True)
    summary = {}
    # the whole run's phases, for the estimated time left (lfd_ros.experiment.progress)
    run_state = Progress.plan_run(run_plan(tasks, args.demos or (2 if args.quick else 5),
                                           args.quick, not args.no_realtime))
    for task in tasks:
        spec = get_task(task)
        if not spec.robot:      # its own experiment (the Fig. 5 ablation, the constraints)
            metrics = resolve(spec.experiment)(os.path.join(args.out, task),
                                               Progress(task, run=run_state), args)
        else:
            metrics = RobotExperiment(task, args, run=run_state).run()
        summary[task] = metrics
    print(f'{PROG}: results in {os.path.abspath(args.out)}: '
          + ', '.join(f'{t}/report.md' for t in summary))
    if args.results_md:
        from lfd_ros.experiment.results_page import write_results_page
        write_results_page(args.results_md, summary,
                           ' '.join([PROG, *(sys.argv[1:] if argv is None else argv)]),
                           args.out)
        print(f'{PROG}: results page {os.path.abspath(args.results_md)}')
    return 0


if __name__ == '__main__':
    main()
