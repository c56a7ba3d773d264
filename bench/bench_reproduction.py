"""Speed of a lockstep reproduction with all its nodes, against the bare lockstep pair of
the same run (issue 22).

1. ``bare pair``: ``lfd_sim`` in ``mode:=lockstep`` driven by a minimal torque echo
   (``bench_sim.bench_lockstep``: the echo answers each joint_states with a zero
   command) -- the ceiling of any lockstep loop with lfd_sim on this machine now.
2. ``reproduction``: what ``lfd-experiment`` runs per variant -- ``lfd_sim`` (lockstep,
   /clock at 200 Hz), ``lfd_controller`` (lockstep config), ``lfd_playback`` and
   ``lfd_recorder`` recording, and the experiment client logging the setpoints -- one
   reproduction of a learned model (``RobotExperiment._reproduce``), its simulated
   seconds per wall second measured from the client's samples of /clock while the
   playback runs (the reset and the controller's settling excluded), and each
   process's CPU time per simulated millisecond over the same window (/proc).

Printed: both as simulated steps per wall second and their ratio (target >= 0.8).
The model: ``--model PATH`` (a ``model.npz`` of ``--task``), else one is made first with
``lfd-experiment TASK --quick --no-realtime`` into a temporary directory (minutes).

    python bench/bench_reproduction.py [--task drawing] [--model results/drawing/model.npz]
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time
from argparse import Namespace

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_sim import bench_lockstep  # noqa: E402  (the same bare pair as bench_sim)
from lfd_ros.experiment.processes import free_domain_id  # noqa: E402


def make_model(task, out):
    subprocess.run([sys.executable, '-m', 'lfd_ros.cli.experiment', task, '--quick',
                    '--no-realtime', '--out', out], check=True, stdout=subprocess.DEVNULL)
    return os.path.join(out, task, 'model.npz')


def bench_reproduction(task, model_path, out, domain_id, variant=None):
    """(simulated s per wall s while the playback runs, samples) of one lockstep
    reproduction of ``model_path`` with every node of lfd-experiment's."""
    from lfd_ros.experiment.client import ExperimentClient
    from lfd_ros.experiment.processes import ProcessGroup
    from lfd_ros.experiment.robot import RobotExperiment
    from lfd_ros.io.model_file import LfDModel
    args = Namespace(out=out, quick=True, demos=None, seed=0, ft='compensated',
                     no_realtime=True, reuse=False, realtime_layout='auto')
    exp = RobotExperiment(task, args)
    os.makedirs(os.path.join(exp.out, 'logs'), exist_ok=True)
    exp.model_path, exp.model = model_path, LfDModel.load(model_path)
    samples = []          # (wall s, simulated s) while the playback runs
    with ProcessGroup(domain_id=domain_id, log_dir=os.path.join(exp.out, 'logs')) as g:
        client = ExperimentClient()
        try:
            g.start('lfd_sim', params={'scene': exp.scene, 'mode': 'lockstep',
                                       'teach_mode': False, 'publish_clock': True,
                                       'clock_rate': 200.0, 'seed': 0})
            g.start('lfd_recorder', params={'demo_dir': exp.bag_root, 'task': task,
                                            'record_raw': False})
            client.wait_for_sim(60)
            g.start('lfd_playback', params={'model_path': model_path, 'use_sim_time': True,
                                            'hold_after': 0.5, 'start_from_current': True,
                                            'min_subscribers': 2})

            def poll():
                if client.states.get('/lfd/playback/state') == 'running':
                    procs = {p.name: p.pid for p in g.procs if p.alive()}
                    cpu = {name: cpu_seconds(pid) for name, pid in procs.items()}
                    cpu['client (this process)'] = cpu_seconds(os.getpid())
                    samples.append((time.monotonic(), client.sim_time(), cpu))
            exp.progress.update = lambda *_a, **_k: poll()
            dmp = exp.model.dmp
            exp._reproduce(g, client, variant or exp.spec.main_variant, dmp.start_position_,
                           dmp.start_quaternion_, hold=0.5)
            exp._stop_controller()
        finally:
            client.close()
    samples = [s for s in samples if s[1] is not None]
    if len(samples) < 3:
        raise RuntimeError(f'too few samples of a playing reproduction: {samples}')
    (w0, s0, c0), (w1, s1, c1) = samples[0], samples[-1]
    # CPU ms each process spent per simulated ms while the playback ran
    cpu = {k: (c1[k] - c0[k]) / (s1 - s0) for k in c1 if k in c0 and c1[k] is not None
           and c0[k] is not None}
    return (s1 - s0) / (w1 - w0), len(samples), cpu


def cpu_seconds(pid):
    """User + system CPU seconds of process ``pid`` (with its threads), None if gone."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--task', default='drawing')
    parser.add_argument('--model', default=None, help='model.npz of --task (default: '
                        'learn one with lfd-experiment --quick first)')
    parser.add_argument('--seconds', type=float, default=5.0,
                        help="the bare pair's measurement window [s]")
    args = parser.parse_args(argv)
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    with tempfile.TemporaryDirectory(prefix='bench_repro_') as tmp:
        model = args.model or make_model(args.task, tmp)
        print(f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; '
              f'model {model}')
        domain = free_domain_id(os.getpid() + 4242)
        bare_before = bench_lockstep(args.seconds, {}, domain_id=domain)
        ratio, n, cpu = bench_reproduction(args.task, os.path.abspath(model), tmp, domain)
        bare_after = bench_lockstep(args.seconds, {}, domain_id=domain)
    bare = 0.5 * (bare_before + bare_after)    # the pair before and after, averaged
    repro = 1000.0 * ratio
    print(f'{"":44s} {"steps/s":>10s} {"x 1 kHz":>8s} {"/ bare":>8s}')
    print(f'{"bare lockstep pair (lfd_sim + torque echo)":44s} {bare:10.0f} '
          f'{bare / 1000:8.2f} {1.0:8.2f}   (before {bare_before:.0f}, after '
          f'{bare_after:.0f})')
    print(f'{"lockstep reproduction, all nodes":44s} {repro:10.0f} {ratio:8.2f} '
          f'{repro / bare:8.2f}   ({n} samples of /clock)')
    print('CPU ms per simulated ms while the playback ran (2 cores: up to 2 per wall ms):')
    for name, c in sorted(cpu.items(), key=lambda kv: -kv[1]):
        print(f'  {name:42s} {c:6.3f}')
    print(f'  {"sum":42s} {sum(cpu.values()):6.3f}; wall ms per simulated ms '
          f'{1.0 / ratio:.3f}')
    print(f'target reproduction >= 0.8 x bare pair: '
          f'{"met" if repro >= 0.8 * bare else "NOT met"} ({repro / bare:.2f}); load '
          f'average now {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
