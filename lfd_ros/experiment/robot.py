"""The protocol of a robot task of ``lfd-experiment`` (see :mod:`lfd_ros.cli.experiment`):
demonstrate, learn, reproduce each variant, generalise, the realtime check, over the node
processes; the progress (:mod:`lfd_ros.experiment.progress`).

:class:`RobotExperiment` raises :class:`~lfd_ros.experiment.client.OrchestrationError`
(naming the task and its log directory) when a node does not do its part.
"""
import json
import os
import subprocess
import sys

import numpy as np

from lfd_ros.core import quaternion as Q
from lfd_ros.experiment.processes import ProcessGroup, free_domain_id
from lfd_ros.experiment.progress import Progress, parse_demo_state
from lfd_ros.io.params import config_dir
from lfd_ros.tasks import get_task, task_names

__all__ = ['Progress', 'RobotExperiment']


class RobotExperiment:
    """The protocol of one robot task (a registered task with the robot, e.g. watering)."""

    def __init__(self, task, args, run=None):
        self.task = task
        self.spec = get_task(task)
        self.args = args
        self.out = os.path.abspath(os.path.join(args.out, task))
        self.bag_root = os.path.join(self.out, 'bags')
        self.model_path = os.path.join(self.out, 'model.npz')
        self.progress = Progress(task, run=run)   # run: the whole run's plan (estimates)
        self.scene = self.spec.scene
        self.tool = self.spec.tool
        self.quick = args.quick
        self.n_demos = args.demos or (2 if self.quick else 5)
        self.hold_after = 1.0 if self.quick else 3.0
        self.controller = None
        self.reproductions = {}
        self.timing_floor = None     # the machine's own 1 kHz loop floor (lfd_ros.core.timing)
        self.realtime_params = {}    # real-time settings of the realtime check's 1 kHz pair
        self.realtime_cpus = None    # the CPUs of every other process during it
        self.realtime_grant = None   # what the OS granted the pair
        self.ft_mode = args.ft
        self.ft_calibration = None   # the calibration's summary line (--ft raw)

    # ------------------------------------------------------------------ helpers
    def _controller_files(self, variant, lockstep=True):
        files = [os.path.join(config_dir(), 'controller.yaml')]
        if self.spec.controller_params:             # the task's own overrides
            files.append(os.path.join(config_dir(), self.spec.controller_params))
        if self.spec.variant_mode(variant)[1]:      # force feedback: the task's tuning
            files.append(os.path.join(config_dir(), self.spec.feedback_params))
        if lockstep:                  # a tick waits for the playback's setpoint, the F/T
            files.append(os.path.join(config_dir(), 'controller_lockstep.yaml'))
        return files

    def _start_controller(self, g, variant, name):
        stats = os.path.join(self.out, 'logs', f'controller_{name}.json')
        if os.path.exists(stats):
            os.remove(stats)
        # lockstep runs at normal scheduling: a FIFO controller would only take CPU from
        # the playback and the recorder there (the lockstep loop runs as fast as it can)
        params = {'task': self.task, 'stats_file': stats, 'thread_priority': 0,
                  'lock_memory': False}
        cpus = None
        if name == 'realtime':            # the pair's core (see _realtime)
            # best-effort commands: the realtime sim takes the newest (a cheaper write); the
            # tick as a C thread where it is built (docs/realtime.md; the lockstep runs keep
            # the Python tick, the reference)
            params.update(self.realtime_params, thread_priority=50,
                          command_reliability='best_effort', tick_backend='auto')
            cpus = self.realtime_cpus
        self.controller = g.start('lfd_controller', params_file=self._controller_files(
                                      variant, lockstep=name != 'realtime'),
                                  params=params, log_name=f'controller_{name}', cpus=cpus)
        return stats

    def _stop_controller(self):
        if self.controller is not None:
            self.controller.stop()
            self.controller = None

    def demo_fingerprint(self):
        """The fingerprint of this task's demonstrations as this run would make them
        (:mod:`lfd_ros.experiment.fingerprint`): scene, plan (defaults with the run's
        overrides), seed, count, F/T path, code versions."""
        from lfd_ros.experiment.fingerprint import demo_fingerprint
        plan = {k: pp.default for k, pp in self.spec.plan_parameters().items()}
        if self.quick:
            plan.update(self.spec.quick_plan)
        return demo_fingerprint(self.task, self.scene, plan, self.args.seed, self.n_demos,
                                extra={'ft': self.ft_mode})

    def demo_poll(self, client):
        """The progress update while lfd_demonstrator runs: its k/N, the sim's clock."""
        return lambda: self.progress.update(
            client.sim_time(), *parse_demo_state(client.states.get('/demonstrator/state')))

    def _reset_arm(self, client, q):
        client.set_params('lfd_sim', {'initial_q': list(map(float, q))})
        client.call('/sim/reset')

    def _ik(self, position, quaternion):
        from lfd_ros.core.robot_model import RobotModel
        model = RobotModel(self.tool)
        return model.inverse_kinematics(position, quaternion, q_init=self.spec.home_q)

    # ------------------------------------------------------------------ protocol
    def run(self):
        from lfd_ros.experiment.client import ExperimentClient, OrchestrationError
        os.makedirs(self.out, exist_ok=True)
        domain = free_domain_id(os.getpid() + 17 * task_names().index(self.task))
        try:
            with ProcessGroup(domain_id=domain, log_dir=os.path.join(self.out, 'logs')) as g:
                client = ExperimentClient()
                try:
                    self._protocol(g, client)
                finally:
                    self._stop_controller()
                    client.close()
        except OrchestrationError as exc:
            raise OrchestrationError(f'{self.task}: {exc} (node logs in {self.out}/logs)') from None
        self.progress.end()
        from lfd_ros.experiment.report import write_robot_report
        self.progress.phase('report', 'metrics.json, report.md, figures')
        metrics = write_robot_report(self)
        self.progress.end()
        return metrics

    def _protocol(self, g, client):
        from lfd_ros.experiment.client import OrchestrationError
        p = self.progress
        # /clock at 200 Hz instead of 1 kHz: the playback node's 100 Hz timer and this
        # client's waits need no more, and every /clock message costs the Python nodes
        # that listen to it CPU the 2-core machine's lockstep pair then lacks
        sim_params = {'scene': self.scene, 'mode': 'lockstep', 'teach_mode': True,
                      'publish_clock': True, 'clock_rate': 200.0, 'seed': self.args.seed}
        if self.ft_mode == 'raw':
            cal_path = self._calibrate_tool(g, client)
            sim_params.update(ft_output='raw', ee_pose_rate=0.0)
            # the real arm's chain: joint states + raw F/T -> adapter -> pose and wrench
            g.start('lfd_robot_adapter', params={
                'tool': self.tool, 'joint_states_topic': 'joint_states',
                'calibration_file': cal_path, 'sensor_frame_id': 'ft_sensor0'})
        p.phase('start', f'lfd_sim ({self.scene}, lockstep), lfd_recorder on ROS_DOMAIN_ID '
                         f'{g.domain_id}; logs in {g.log_dir}')
        sim = g.start('lfd_sim', params=sim_params)
        # raw 1 kHz streams off: on 2 loaded cores they cost the recorder paired samples
        g.start('lfd_recorder', params={'demo_dir': self.bag_root, 'task': self.task,
                                        'record_raw': False})
        client.wait_for_sim(60)
        demo_dir = os.path.join(self.bag_root, self.task)
        have = os.path.isdir(demo_dir) and any(n.startswith('demo_') for n in os.listdir(demo_dir))
        if self.args.reuse and have:
            p.phase('demonstrate', f'--reuse: keeping the bags in {demo_dir}')
        else:
            from lfd_ros.experiment.fingerprint import remove_fingerprint
            remove_fingerprint(self.bag_root)      # the bags are rewritten from here on
            if have:
                import shutil
                shutil.rmtree(demo_dir)
            p.phase('demonstrate', f'{self.n_demos} demonstrations by lfd_demonstrator '
                                   '(teach mode, hand wrench)')
            demo_params = {'task': self.task, 'n_demos': self.n_demos, 'seed': self.args.seed,
                           'auto_start': False}
            if self.quick:   # shorter demonstrations (the CI integration test)
                demo_params.update({f'{self.task}.{k}': v
                                    for k, v in self.spec.quick_plan.items()})
            demonstrator = g.start('lfd_demonstrator', params=demo_params)
            client.call('/demonstrator/run', timeout=1800 if not self.quick else 600,
                        poll=self.demo_poll(client))
            demonstrator.stop()
        p.phase('learn', 'learner/learn (DTW, rolling-window inference, DMP)')
        learner = g.start('lfd_learner', params={'demo_dir': self.bag_root, 'task': self.task,
                                                 'model_path': self.model_path})
        p.note(client.call('/learner/learn', timeout=600))
        learner.stop()
        from lfd_ros.io.model_file import LfDModel
        self.model = LfDModel.load(self.model_path)
        if not (self.args.reuse and have):   # what the bags and the model came from
            from lfd_ros.experiment.fingerprint import write_fingerprint
            write_fingerprint(self.bag_root, self.demo_fingerprint(), self.model_path)
        client.set_params('lfd_sim', {'teach_mode': False})
        # min_subscribers: this client and the controller started for each reproduction (a
        # fresh process may take seconds to be discovered; setpoints before that are lost)
        playback_params = {'model_path': self.model_path, 'use_sim_time': True,
                           'hold_after': self.hold_after, 'start_from_current': True,
                           'min_subscribers': 2}
        playback = g.start('lfd_playback', params=playback_params)
        dmp = self.model.dmp
        for variant in self.spec.variants:
            p.phase('reproduce', f'{variant}: reset to the learned start, play back')
            self.reproductions[variant] = self._reproduce(
                g, client, variant, dmp.start_position_, dmp.start_quaternion_)
        gen = self.spec.generalisation
        if gen is not None:
            p.phase('generalise', gen.describe())
            start, goal = gen.apply(dmp.start_position_, dmp.start_quaternion_,
                                    dmp.goal_position_, dmp.goal_quaternion_)
            self.generalisation_goal = goal
            self.reproductions['generalised'] = self._reproduce(
                g, client, self.spec.main_variant, *start, goal=goal, name='generalised',
                hold=max(self.hold_after, gen.quick_hold if self.quick else gen.hold))
        if not (self.quick or self.args.no_realtime) and self.spec.main_variant:
            p.phase('realtime', f'{self.spec.main_variant} again with lfd_sim on the wall '
                                'clock (1 kHz)')
            try:
                self._realtime(g, client, sim, sim_params, playback, playback_params)
            except OrchestrationError as exc:   # the lockstep results stand without it
                p.note(f'realtime check skipped: {exc}')

    def _calibrate_tool(self, g, client):
        """lfd-ft-calibrate on a realtime lfd_sim publishing the raw stream (the arm held at
        the suggested orientations); returns the calibration file."""
        from lfd_ros.experiment.client import OrchestrationError
        from lfd_ros.experiment.ft_calibration import run_calibration
        self.progress.phase('calibrate', f'lfd-ft-calibrate: {self.tool} on the raw F/T '
                                         'stream, 8 held poses')
        path = os.path.join(self.out, 'ft_calibration.yaml')
        sim = g.start('lfd_sim', params={'scene': self.scene, 'ft_output': 'raw',
                                         'seed': self.args.seed, 'thread_priority': 0,
                                         'lock_memory': False},
                      log_name='lfd_sim_calibration')
        try:
            client.wait_for_sim(60)
            cli = run_calibration(g, lambda q: self._reset_arm(client, q), self.tool,
                                  self.spec.home_q, path, timeout=120.0)
        finally:
            sim.stop()
            g.procs.remove(sim)
            client.reset_sim_time()          # the lockstep sim's time starts from 0
        text = cli.log_text()
        if cli.popen.returncode != 0:
            raise OrchestrationError(f'tool calibration failed: {text[-600:]}')
        self.ft_calibration = next((ln for ln in text.splitlines() if ln.startswith('mass ')),
                                   '')
        self.progress.note(self.ft_calibration)
        return path

    def _realtime(self, g, client, sim, sim_params, playback, playback_params):
        """The main variant's reproduction with lfd_sim on the wall clock (a fresh sim,
        time from 0).

        The 1 kHz pair runs as a real-time system: lfd_sim's stepping loop and
        lfd_controller's tick thread SCHED_FIFO (49 / 50), pinned as
        :func:`lfd_ros.ros.realtime.cpu_layout` says for ``--realtime-layout``: both on one
        core and every other process of the run -- the recorder, the playback, this
        client -- on the others ('shared'), or a core each ('split').
        """
        from lfd_ros.ros.realtime import cpu_layout, pin_process
        dmp = self.model.dmp
        self._stop_controller()
        sim.stop()
        playback.stop()          # its clock would jump back to 0 with the new sim
        layout = cpu_layout(self.args.realtime_layout)
        others = layout['others']
        all_cpus = tuple(sorted(os.sched_getaffinity(0)))
        if others:
            pin_process(0, others)
            for proc in g.procs:
                if proc.alive():
                    pin_process(proc.pid, others)
        self.realtime_params = {'cpu_affinity': list(layout['controller']),
                                'lock_memory': True}
        self.realtime_cpus = others
        loop_cpus = layout['sim']
        try:                     # what any 1 kHz loop with these settings gets right now
            cmd = [sys.executable, '-m', 'lfd_ros.ros.timing_floor', '3', '--priority', '50']
            if layout['controller']:
                cmd += ['--cpus', ','.join(map(str, layout['controller']))]
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=True)
            self.timing_floor = json.loads(r.stdout)
        except (OSError, subprocess.SubprocessError, ValueError):
            self.timing_floor = None
        q0 = self._ik(dmp.start_position_, dmp.start_quaternion_)
        sim_params = dict(sim_params, mode='realtime', teach_mode=False, initial_q=list(q0),
                          thread_priority=49, lock_memory=True, cpu_affinity=list(loop_cpus))
        client.reset_sim_time()
        sim_rt = g.start('lfd_sim', params=sim_params, log_name='lfd_sim_realtime', cpus=others)
        client.wait_for_sim(60)
        g.start('lfd_playback', params=playback_params, log_name='lfd_playback_realtime',
                cpus=others)
        try:
            self.reproductions['realtime'] = self._reproduce(
                g, client, self.spec.main_variant, dmp.start_position_,
                dmp.start_quaternion_,
                name='realtime', reset=False)
        finally:
            if others:
                pin_process(0, all_cpus)
        granted = [ln.split('realtime loop: ', 1)[1] for ln in sim_rt.log_text().splitlines()
                   if 'realtime loop: ' in ln]
        stats = self.reproductions['realtime'].get('controller_stats') or {}
        rt = stats.get('realtime') or {}
        self.realtime_grant = {'lfd_sim': granted[0] if granted else None,
                               'lfd_controller': rt}
        self.progress.note(f'realtime: lfd_sim {granted[0] if granted else "?"}; '
                           f'lfd_controller {rt.get("policy")} {rt.get("priority")} on CPUs '
                           f'{rt.get("cpus")}, memory {"locked" if rt.get("memory_locked") else "not locked"}'
                           f', {rt.get("refused", 0)} refused; missed cycles '
                           f'{100 * (stats.get("missed_fraction") or 0):.2f} %')

    def _timelapse(self, client, name, tau, n_frames=4):
        """Render ``n_frames`` PNGs over [0, tau] of a running playback (sim/render).

        Rendering is optional (it needs an offscreen OpenGL, see scripts/ci_system_deps.sh):
        the first failure is noted and the frames are skipped.
        """
        import shutil
        frames_dir = os.path.join(self.out, 'frames')
        os.makedirs(frames_dir, exist_ok=True)
        t0 = client.sim_time()
        for k in range(n_frames):
            t_k = t0 + k * tau / (n_frames - 1)
            client.wait_for(lambda: client.sim_time() >= t_k, 60 + 20 * tau,
                            f'simulated time {t_k:.2f} s for frame {k}')
            ok, msg = client.call('/sim/render', timeout=30, check=False)
            if not ok or not os.path.isfile(msg):
                self.progress.note(f'timelapse skipped: {msg}')
                return
            shutil.copy(msg, os.path.join(frames_dir, f'{name}_{k}.png'))

    def _reproduce(self, g, client, variant, start_pos, start_quat, goal=None, name=None,
                   hold=None, reset=True):
        """One reproduction: returns a dict of the logged setpoints and the recorded bag."""
        from lfd_ros.io.bags import read_demonstration
        from lfd_ros.experiment.client import OrchestrationError
        name = name or variant
        self._stop_controller()
        if reset:
            self._reset_arm(client, self._ik(start_pos, start_quat))
        stats_path = self._start_controller(g, variant, name)
        client.wait_sim_time(0.5, 60)     # the controller takes over and settles
        client.set_params('recorder', {'demo_dir': os.path.join(self.out, 'bags'),
                                       'task': f'repro_{name}'})
        mode = self.spec.variant_mode(variant)[0]
        hold = self.hold_after if hold is None else hold
        goal_param = [] if goal is None else [*goal[0], *Q.xyzw_from_wxyz(goal[1])]
        client.set_params('playback', {'stiffness_profile': mode, 'goal': goal_param,
                                       'hold_after': float(hold)})
        client.call('/recorder/start')
        client.setpoints.clear()
        client.states.pop('/lfd/playback/state', None)
        for _ in range(200):  # a fresh playback may lack a pose or clock, a fresh controller
            ok, msg = client.call('/playback/start', check=False)   # may not be matched yet
            if ok or not any(m in msg for m in ('no /franka/ee_pose', 'no /clock',
                                                'subscriber(s) matched')):
                break
            client.wait_sim_time(0.05, 60)
        if not ok:
            raise OrchestrationError(f'/playback/start failed: {msg}')
        tau = float(self.model.dmp.tau_)
        if name in ('K_var', 'generalised') and not self.quick:
            self._timelapse(client, name, tau)      # Fig. 4: frames while it runs
        client.wait_state('/lfd/playback/state', 'done', timeout=60 + 20 * (tau + hold),
                          poll=lambda: self.progress.update(client.sim_time()))
        msg = client.call('/recorder/stop', timeout=60)
        bag_dir = os.path.join(self.out, 'bags', f'repro_{name}')
        bag = sorted(os.path.join(bag_dir, d) for d in os.listdir(bag_dir)
                     if os.path.isdir(os.path.join(bag_dir, d)))[-1]
        self._stop_controller()
        stats = None
        if os.path.exists(stats_path):
            with open(stats_path, encoding='utf-8') as f:
                stats = json.load(f)
        t, pos, quat, wrench = client.setpoints.arrays()
        # the setpoints as the controller got them, beside the recorded bag: the metrics can
        # be recomputed from the two without re-running anything
        np.savez_compressed(f'{bag}_setpoints.npz', t_s=t, position_m=pos,
                            quaternion_wxyz=quat, wrench_n_nm=wrench)
        actual = read_demonstration(bag)
        self.progress.note(f'{name}: {len(t)} setpoints, {len(actual)} recorded samples '
                           f'({msg.splitlines()[0][:80]})')
        return {'variant': variant, 'setpoint_t': t, 'setpoint_position': pos,
                'setpoint_quaternion': quat, 'setpoint_wrench': wrench, 'actual': actual,
                'bag': bag, 'controller_stats': stats, 'tau': tau, 'hold': hold}
