"""The whole teaching workflow as a person does it, with nothing scripted but the keys:
``lfd-launch teach.launch.yaml`` (lfd_sim in teach mode, the 3D view under Xvfb, teleop,
recorder, learner), ``lfd_teleop_keyboard`` in a terminal (tmux, send-keys): three short
demonstrations, the second discarded, learn; then ``lfd-launch reproduce.launch.yaml``
with the learned model and the keyboard's play key. The reproduction must end where the
kept demonstrations ended."""
import json
import os
import re
import sys
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from desktop import Tmux, launch, launch_logs, launched_alive, missing, screenshot, xvfb
from lfd_ros.core import quaternion as Q
from lfd_ros.experiment.processes import pick_domain_id, ros_env, wait_until
from lfd_ros.io.bags import read_demonstration
from lfd_ros.ros import qos
from lfd_ros.ros.conversions import pose_from_msg
from rclpy_harness import RosHarness

_TOOLS = ('tmux', 'Xvfb', 'xwd', 'convert')
pytestmark = pytest.mark.skipif(bool(missing(*_TOOLS)), reason=f'needs {", ".join(_TOOLS)} '
                                '(scripts/ci_system_deps.sh installs them)')


def _pose_stamps(bag):
    """Header stamps [s] of the bag's /franka/ee_pose, read with rosbags directly (not
    through lfd_ros.io.bags, whose resampling would hide gaps)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == '/franka/ee_pose']
        out = []
        for conn, _, raw in reader.messages(connections=conns):
            s = store.deserialize_cdr(raw, conn.msgtype).header.stamp
            out.append(s.sec + 1e-9 * s.nanosec)
    return np.sort(np.array(out))


def _coverage_100hz(stamps):
    """Fraction of the 100 Hz grid over the bag's span with a recorded pose within half a
    period (5 ms)."""
    grid = np.arange(stamps[0], stamps[-1], 0.01)
    idx = np.clip(np.searchsorted(stamps, grid), 1, len(stamps) - 1)
    near = np.minimum(np.abs(stamps[idx] - grid), np.abs(stamps[idx - 1] - grid))
    return float(np.mean(near <= 0.005))


class _Workflow:
    """The person's side: the keyboard in tmux, the test's own eyes on the topics."""

    def __init__(self, h, env, tmp_path):
        self.h, self.env, self.tmp = h, env, tmp_path
        self.poses, self.states, self.playback, self.teleop = [], [], [], []
        be = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        h.node.create_subscription(PoseStamped, '/franka/ee_pose',
                                   lambda m: self.poses.append(pose_from_msg(m)), be)
        h.node.create_subscription(String, '/recorder/state',
                                   lambda m: self.states.append(json.loads(m.data)),
                                   qos.LATCHED)
        h.node.create_subscription(String, '/lfd/playback/state',
                                   lambda m: self.playback.append(m.data), qos.LATCHED)
        h.node.create_subscription(String, '/teleop/state',
                                   lambda m: self.teleop.append(json.loads(m.data)),
                                   qos.LATCHED)
        exe = os.path.join(os.path.dirname(sys.executable), 'lfd_teleop_keyboard')
        self.tmux = Tmux(env, f'{exe} --linear 0.05 --call-timeout 10', width=160,
                         height=24)

    def wait_screen(self, text, timeout=30.0):
        assert wait_until(lambda: text in self.tmux.screen(), timeout), self.tmux.screen()

    def calls(self):
        """The number of the keyboard's newest service answer (its ``#n``), 0 if none."""
        lines = [ln for ln in self.tmux.screen().splitlines() if re.match(r'#\d+ ', ln)]
        return int(lines[-1].split()[0][1:]) if lines else 0

    def key_until_ok(self, key, service, timeout=60.0, done=None):
        """Press ``key`` until its answer (the next ``#n``) says ``service: ok``, or
        ``done()`` says it took effect (a lost reply: the keyboard reports no answer). A
        node still starting refuses, or is not there yet: pressed again. Returns the
        answer line."""
        deadline = time.monotonic() + timeout
        while True:
            n = self.calls() + 1
            self.tmux.keys(key)
            prefix = f'#{n} {service}: '

            def answered():
                hits = [ln for ln in self.tmux.screen().splitlines()
                        if ln.startswith(prefix)]
                return hits[-1].strip() if hits else None
            assert wait_until(lambda: answered() or (done is not None and done()),
                              timeout), self.tmux.screen()
            ans = answered() or ''
            if ans.startswith(prefix + 'ok') or (done is not None and done()):
                return ans
            assert time.monotonic() < deadline, ans
            time.sleep(1.0)

    def still(self, radius=0.001, span=0.5, timeout=30.0):
        """Wait until the TCP has stayed within ``radius`` [m] for ``span`` [s] of wall
        time (the hand let go, the arm at rest)."""
        def at_rest():
            p0 = self.poses[-1][0].copy()
            time.sleep(span)
            return np.linalg.norm(self.poses[-1][0] - p0) < radius
        assert wait_until(at_rest, timeout), self.poses[-1]

    def demonstrate(self, hold_s=1.2):
        """home, start recording, hold 'a' (+y) as a terminal's key repeat does, let go,
        stop; returns the recorder's state after it."""
        self.key_until_ok('h', 'sim/reset')
        self.still()
        kept = self.states[-1]['kept']
        self.tmux.keys('r')
        assert wait_until(lambda: self.states[-1]['state'] == 'recording', 30.0), \
            self.states[-1:]
        for _ in range(int(hold_s / 0.05)):
            self.tmux.keys('a')
            time.sleep(0.05)
        self.still()
        self.tmux.keys('r')
        assert wait_until(lambda: self.states[-1]['state'] == 'idle'
                          and self.states[-1]['kept'] == kept + 1, 30.0), self.states[-1:]
        return self.states[-1]


def test_teach_three_discard_one_learn_and_reproduce_with_the_keyboard(tmp_path):
    domain = pick_domain_id(os.getpid() + 517)
    demo_dir, model_dir = tmp_path / 'demos', tmp_path / 'models'
    with xvfb(base=20) as display:
        env = ros_env(domain, {'DISPLAY': display})
        env.pop('MUJOCO_GL', None)                     # the view opens a real window
        h = RosHarness(domain, 'workflow_probe')
        teach = launch('teach.launch.yaml', env, tmp_path / 'teach_logs', 'task:=e2e',
                       f'demo_dir:={demo_dir}', f'model_dir:={model_dir}')
        procs = [teach]
        flow = None
        try:
            flow = _Workflow(h, env, tmp_path)
            flow.wait_screen('kept 0', 120.0)
            assert wait_until(lambda: flow.poses, 60.0)
            # the view is up (its window, top left: GLFW without a window manager)
            assert wait_until(lambda: 'frames/s' in launch_logs(
                tmp_path / 'teach_logs').get('view.log', ''), 90.0), \
                launch_logs(tmp_path / 'teach_logs')
            time.sleep(1.0)
            before = screenshot(display, tmp_path / 'before.png')[:400, :600]
            assert before.std() > 20.0, 'the view is blank'

            # the keyboard's twist publisher is new: tap until lfd_teleop has heard one
            assert wait_until(lambda: flow.tmux.keys('a') or (
                flow.teleop and flow.teleop[-1]['twists']), 30.0, 0.2), flow.teleop[-1:]
            first = flow.demonstrate()
            time.sleep(1.0)                            # a few frames of the new pose
            after = screenshot(display, tmp_path / 'after.png')[:400, :600]
            changed = np.mean(np.abs(after - before).max(axis=2) > 30.0)
            second = flow.demonstrate(hold_s=0.6)       # too short: discarded
            flow.tmux.keys('x')
            assert wait_until(lambda: flow.states[-1]['kept'] == 1, 30.0), flow.states[-1:]
            assert not os.path.exists(second['last_bag'])
            third = flow.demonstrate()
            bags = sorted(os.path.join(r, '') for r, _, f in os.walk(demo_dir / 'e2e')
                          if 'metadata.yaml' in f)
            assert [os.path.normpath(b) for b in bags] == sorted(
                os.path.normpath(s['last_bag']) for s in (first, third))
            ends, moved = [], []
            for bag in bags:
                stamps = _pose_stamps(bag)
                assert _coverage_100hz(stamps) >= 0.95, (bag, _coverage_100hz(stamps))
                demo = read_demonstration(bag)
                ends.append((demo.position[-1], demo.quaternion[-1]))
                moved.append(demo.position[-1] - demo.position[0])
            for d in moved:                            # +y, as the key said
                assert d[1] > 0.03 and np.hypot(d[0], d[2]) < 0.005, d
            # (their lengths differ as a person's do: key repeats and a busy machine)
            assert np.linalg.norm(ends[0][0] - ends[1][0]) < 0.1
            ans = flow.key_until_ok('g', 'learner/learn', 120.0)
            model = model_dir / 'e2e.npz'
            assert model.is_file(), ans
            teach.send_signal(2)
            out, _ = teach.communicate(timeout=60)
            assert 'Traceback' not in out, out
            assert launched_alive(str(tmp_path / 'teach_logs')) == []

            # reproduce: a fresh sim at home, the controller, playback of the model
            repro = launch('reproduce.launch.yaml', env, tmp_path / 'repro_logs',
                           f'model:={model}')
            procs.append(repro)
            assert wait_until(lambda: 'first joint state' in launch_logs(
                tmp_path / 'repro_logs').get('controller.log', ''), 120.0), \
                launch_logs(tmp_path / 'repro_logs')
            n_states = len(flow.playback)
            flow.key_until_ok('p', 'playback/start', 90.0, done=lambda: any(
                st in ('running', 'done') for st in flow.playback[n_states:]))
            assert wait_until(lambda: flow.playback[n_states:].count('done'), 120.0), \
                (flow.playback, launch_logs(tmp_path / 'repro_logs'))
            flow.still(radius=0.0005)
            p_end, q_end = flow.poses[-1]
            goal_p = np.mean([e[0] for e in ends], axis=0)
            goal_q = Q.normalize(ends[0][1] + np.sign(ends[0][1] @ ends[1][1]) * ends[1][1])
            err_p = np.linalg.norm(p_end - goal_p)
            err_q = Q.rotation_angle(q_end, goal_q)
            print(f'\nview: {changed * 100:.1f} % of the window changed by the first demo; '
                  f'demos moved {[np.round(d * 1e3, 1).tolist() for d in moved]} mm; '
                  f'the reproduction ended {err_p * 1e3:.2f} mm / {err_q:.4f} rad from the '
                  f'taught end pose')
            assert changed > 0.005, 'the view did not follow the arm'
            assert err_p < 0.005 and err_q < 0.02
        finally:
            if flow is not None:
                flow.tmux.close()
            for p in procs:
                if p.poll() is None:
                    p.send_signal(2)
                    p.communicate(timeout=60)
            h.close()
