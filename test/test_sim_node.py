"""Topic-level tests: the real ``lfd_sim`` process, driven by a tiny in-test rclpy client.

The client (private Context, EventsExecutor in a background thread) answers each
/joint_states message with one torque command computed from it — what a controller
does in lockstep mode.
"""
import json
import os
import math
import threading
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.context import Context
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from lfd_ros.ros import qos
from lfd_ros.experiment.processes import ProcessGroup, pick_domain_id, wait_until
from lfd_ros.core.robot_model import JOINT_NAMES, RobotModel
from lfd_ros.tasks import HOME_Q
from lfd_ros.ros.conversions import fill_pose_msg, fill_wrench_msg, pose_from_msg, \
    stamp_to_sec, wrench_from_msg
from sim_bridge.sim import scenes


_GROUPS = iter(range(1000))


def private_group():
    """A ProcessGroup on a domain of its own (the module fixture's sim keeps running)."""
    return ProcessGroup(domain_id=pick_domain_id(os.getpid() + 17 * next(_GROUPS)))


class SimClient:
    """Subscribes to the sim's outputs and (optionally) answers each state with a command."""

    def __init__(self, domain_id, record=False):
        from rclpy.experimental import EventsExecutor
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(domain_id))
        self.node = rclpy.create_node(f'sim_test_client_{domain_id}', context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        n = self.node
        self.pub_cmd = n.create_publisher(Float64MultiArray, 'franka/effort_command',
                                          qos.COMMAND)
        self.pub_hand = n.create_publisher(WrenchStamped, 'sim/hand_wrench', qos.INPUT)
        # best effort like the publishers, but deep: a test process that is not scheduled
        # for a few ms (2 shared cores) must not lose samples while counting rates
        deep = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
        n.create_subscription(JointState, 'joint_states', self._on_js, deep)
        n.create_subscription(PoseStamped, 'franka/ee_pose', self._on_pose, deep)
        n.create_subscription(WrenchStamped, 'ft_sensor/wrench', self._on_wrench, deep)
        n.create_subscription(String, 'sim/stats', self._on_stats, qos.LATCHED)
        self.lock = threading.Lock()
        self.policy = None          # f(q, dq) -> 7 torques, or ('hand', wrench6)
        self.record = record
        self.js, self.poses, self.wrenches, self.stats = [], [], [], None
        self.n_js = 0
        self.q = None
        self.dq = None
        self._cmd = Float64MultiArray()
        self._hand = WrenchStamped()
        self._hand.header.frame_id = 'base'
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def _on_js(self, msg):
        index = [list(msg.name).index(name) for name in JOINT_NAMES]
        q = np.asarray(msg.position)[index]
        dq = np.asarray(msg.velocity)[index]
        with self.lock:
            self.q, self.dq = q, dq
            self.n_js += 1
            self.js.append((time.monotonic(), stamp_to_sec(msg.header.stamp), q))
        policy = self.policy
        if policy is not None:
            out = policy(q, dq)
            if isinstance(out, tuple) and out[0] == 'hand':
                fill_wrench_msg(self._hand, out[1])
                self.pub_hand.publish(self._hand)
            else:
                self._cmd.data = [float(v) for v in out]
                self.pub_cmd.publish(self._cmd)

    def _on_pose(self, msg):
        with self.lock:
            self.poses.append((time.monotonic(), stamp_to_sec(msg.header.stamp),
                               *pose_from_msg(msg)))

    def _on_wrench(self, msg):
        with self.lock:
            self.wrenches.append((time.monotonic(), stamp_to_sec(msg.header.stamp),
                                  wrench_from_msg(msg)))

    def _on_stats(self, msg):
        self.stats = json.loads(msg.data)

    def send(self, values):
        msg = Float64MultiArray()
        msg.data = [float(v) for v in values]
        self.pub_cmd.publish(msg)

    def steps(self):
        with self.lock:
            return self.n_js

    def run(self, policy, n_steps, timeout=60.0):
        """Answer states with ``policy`` until ``n_steps`` more states arrived."""
        start = self.steps()
        self.policy = policy
        if self.q is not None:      # kick: answer the state we already have
            out = policy(self.q, self.dq)
            if isinstance(out, tuple):
                fill_wrench_msg(self._hand, out[1])
                self.pub_hand.publish(self._hand)
            else:
                self.send(out)
        ok = wait_until(lambda: self.steps() - start >= n_steps, timeout, period=0.01)
        self.policy = None
        assert ok, f'only {self.steps() - start} of {n_steps} steps within {timeout} s'

    def call(self, service, timeout=20.0):
        client = self.node.create_client(Trigger, service)
        assert client.wait_for_service(timeout_sec=timeout), f'no service {service}'
        future = client.call_async(Trigger.Request())
        assert wait_until(future.done, timeout), f'{service} did not answer'
        return future.result()

    def wait_stats(self, predicate, timeout=10.0):
        return wait_until(lambda: self.stats is not None and predicate(self.stats), timeout)

    def close(self):
        self._stop = True
        self._thread.join(timeout=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def start_sim(group, **params):
    base = {'stats_period': 0.2}
    base.update(params)
    sim = group.start('lfd_sim', params=base)
    assert wait_until(lambda: 'lfd_sim: scene' in sim.log_text() or not sim.alive(), 90), \
        sim.log_text()
    assert sim.alive(), sim.log_text()
    return sim


@pytest.fixture(scope='module')
def lockstep_empty():
    with private_group() as group:
        # no joint friction: stiction must not hide a wrong gravity torque in the hold test
        sim = start_sim(group, mode='lockstep', scene='empty', joint_friction_scale=0.0)
        client = SimClient(group.domain_id)
        assert wait_until(lambda: client.q is not None, 30), 'no joint_states'
        yield sim, client
        client.close()


def test_zero_torque_the_arm_falls(lockstep_empty):
    sim, client = lockstep_empty
    q0 = client.q.copy()
    assert np.allclose(q0, HOME_Q['empty'], atol=1e-9)
    client.run(lambda q, dq: np.zeros(7), 300)
    rm = RobotModel('none')
    rm.update(q0, np.zeros(7))
    g = rm.gravity
    dq = client.q - q0
    loaded = np.abs(g) > 2.0
    assert np.all(np.sign(dq[loaded]) == -np.sign(g[loaded])), (dq, g)
    assert np.linalg.norm(dq) > 0.05
    # reset puts it back at rest at the start, and the same commands give the same run
    with client.lock:
        first = {round(s * 1e3): q for _, s, q in client.js}
        n0 = len(client.js)
    response = client.call('sim/reset')
    assert response.success
    assert wait_until(lambda: np.allclose(client.q, q0, atol=1e-9), 10)
    client.run(lambda q, dq: np.zeros(7), 300)
    with client.lock:
        second = {round(s * 1e3): q for _, s, q in client.js[n0:]
                  if not np.array_equal(q, client.js[n0 - 1][2])}
    k_reset = min(k for k, q in second.items() if np.array_equal(q, q0))
    common = [k for k in first if k + k_reset in second and 0 < k <= 250]
    assert len(common) > 200
    assert all(np.array_equal(first[k], second[k + k_reset]) for k in common)   # determinism


def test_gravity_torques_hold_the_arm_still(lockstep_empty):
    sim, client = lockstep_empty
    client.call('sim/reset')
    rm = RobotModel('none')

    def gravity(q, dq):
        rm.update(q, dq)
        return rm.nonlinear

    client.run(gravity, 5)
    with client.lock:
        n0, (_, t0, p0, _) = len(client.poses), client.poses[-1]
    client.run(gravity, 2000)
    time.sleep(0.1)
    with client.lock:
        _, t1, p1, _ = client.poses[-1]
        stamps = np.array([s for _, s, *_ in client.poses[n0:]])
    assert 2.0 - 1e-9 <= t1 - t0 < 2.5          # (at least) 2 s of simulated time
    assert np.linalg.norm(p1 - p0) < 1e-3
    assert np.allclose(stamps * 1e3, np.round(stamps * 1e3), atol=1e-6)   # k * 1 ms


def test_malformed_commands_are_counted_and_ignored(lockstep_empty):
    sim, client = lockstep_empty
    client.call('sim/reset')
    time.sleep(0.6)                  # > 2 stats periods: the counters are current
    before = client.stats['rejected_commands']
    steps_before = client.stats['steps']
    # one at a time: COMMAND is KEEP_LAST(1), a burst would be coalesced by DDS
    for k, bad in enumerate(([math.nan] * 7, [1.0, 2.0, 3.0], [0.0] * 8)):
        client.send(bad)
        assert client.wait_stats(lambda s: s['rejected_commands'] == before + k + 1), \
            client.stats
    assert client.stats['steps'] == steps_before    # none of them stepped the sim
    assert sim.alive()
    client.run(lambda q, dq: np.zeros(7), 10)       # and it still steps
    assert 'rejected' in sim.log_text()


def test_render_service_writes_a_png(lockstep_empty, tmp_path):
    from sim_bridge.sim.render import rendering_available
    ok, why = rendering_available()
    if not ok:
        pytest.skip(why)
    sim, client = lockstep_empty
    response = client.call('sim/render', timeout=60)
    assert response.success, response.message
    with open(response.message, 'rb') as f:
        assert f.read(8) == b'\x89PNG\r\n\x1a\n'


def test_push_on_the_board_reads_fx_of_the_push():
    """J^T F + gravity/Coriolis from the client, F = 10 N along +x into the board."""
    with private_group() as group:
        start_sim(group, mode='lockstep', scene='whiteboard', joint_friction_scale=0.0)
        client = SimClient(group.domain_id)
        try:
            assert wait_until(lambda: client.q is not None, 30)
            rm = RobotModel('pen')
            force = np.array([10.0, 0.0, 0.0, 0.0, 0.0, 0.0])

            def push(q, dq):
                rm.update(q, dq)
                v = rm.jacobian @ dq
                return rm.nonlinear + rm.jacobian.T @ (force - np.r_[30.0 * v[:3],
                                                                     1.0 * v[3:]])

            client.run(push, 1500)
            n = len(client.wrenches)
            client.run(push, 200)
            with client.lock:
                w = np.array([x for _, _, x in client.wrenches[n:]])
                p = client.poses[-1][2]
            assert p[0] == pytest.approx(scenes.BOARD_X, abs=1e-3)
            assert w[:, 0].mean() == pytest.approx(10.0, rel=0.02)
            assert np.all(np.abs(w[:, 1:3].mean(axis=0)) < 0.2)
        finally:
            client.close()


def test_teach_mode_hand_wrench_drives_the_lockstep():
    with private_group() as group:
        start_sim(group, mode='lockstep', scene='whiteboard', teach_mode=True,
                  ft_noise_force=0.0, ft_noise_torque=0.0)
        client = SimClient(group.domain_id)
        try:
            # the pose goes out once the sim has seen the subscription (within 100 steps or
            # one lockstep re-publication): wait for it too
            assert wait_until(lambda: client.q is not None and client.poses, 30)
            p0 = client.poses[-1][2].copy()
            # sideways, pulling a little back from the board (the arm's coupling would
            # otherwise drift the pen into it)
            client.run(lambda q, dq: ('hand', np.array([-1.0, 3.0, 0.0, 0, 0, 0])), 400)
            time.sleep(0.05)
            with client.lock:
                p1 = client.poses[-1][2]
                w = client.wrenches[-1][2]
            assert p1[1] - p0[1] > 0.005          # the hand moved the arm along +y
            assert p1[0] < scenes.BOARD_X - 0.005  # no contact with the board
            assert np.abs(w).max() < 1e-3          # no contact: the sensor reads nothing
        finally:
            client.close()


def test_realtime_rates_and_stale_command_hold():
    rates = {'joint_states_rate': 1000.0, 'wrench_rate': 500.0, 'ee_pose_rate': 250.0}
    with private_group() as group:
        sim = start_sim(group, mode='realtime', scene='empty', **rates)
        client = SimClient(group.domain_id)
        try:
            assert wait_until(lambda: client.q is not None, 30)
            # 1) the streams' stamps, seen by a passive client (no commands: the sim holds
            # itself). How many a loaded machine delivers per wall second is bench_sim.py's
            # matter; the stamps say what was published: simulated time, step k stamped
            # k ms, each stream on its own period's grid (best effort: a gap is a whole
            # number of periods), never ahead of the wall clock.
            time.sleep(0.5)
            with client.lock:
                marks = len(client.js), len(client.wrenches), len(client.poses)
            time.sleep(3.0)
            with client.lock:
                streams = (client.js[marks[0]:], client.wrenches[marks[1]:],
                           client.poses[marks[2]:])
            for (name, rate), msgs in zip(rates.items(), streams):
                period_ns = round(1e9 / rate)
                stamps = np.array([round(m[1] * 1e9) for m in msgs])
                gaps = np.diff(stamps)
                assert len(msgs) > 10, (name, len(msgs))
                assert np.all(stamps % period_ns == 0), (name, stamps[stamps % period_ns != 0])
                assert gaps.min() == period_ns, (name, gaps.min())   # the stream's period
                assert np.all(gaps % period_ns == 0), name   # lost ones: whole periods
                # paced by the wall clock: never faster than real time (the catch-up after
                # of a lag of up to 250 ms and the receipt jitter aside)
                wall = msgs[-1][0] - msgs[0][0]
                assert (stamps[-1] - stamps[0]) * 1e-9 <= wall + 0.35, (name, wall)
            assert client.stats['stale_events'] == 0 and client.stats['holding']
            # 2) a controller sends gravity torques, then dies: the sim holds (reflex)
            rm = RobotModel('none')

            def gravity(q, dq):
                rm.update(q, dq)
                return rm.nonlinear

            client.policy = gravity
            assert client.wait_stats(lambda s: not s['holding'], 5), client.stats
            time.sleep(0.5)
            stale_before = client.stats['stale_events']
            q_before = client.q.copy()
            client.policy = None
            assert client.wait_stats(lambda s: s['holding'] and
                                     s['stale_events'] >= stale_before + 1, 5), client.stats
            time.sleep(1.0)
            assert np.abs(client.q - q_before).max() < 0.01      # held, did not fall
            assert 'stale' in sim.log_text()
        finally:
            client.close()


def test_realtime_teach_mode_hand_guiding():
    with private_group() as group:
        start_sim(group, mode='realtime', scene='whiteboard', teach_mode=True)
        client = SimClient(group.domain_id)
        try:
            assert wait_until(lambda: client.q is not None, 30)
            time.sleep(0.3)
            p0 = client.poses[-1][2].copy()
            hand = WrenchStamped()
            hand.header.frame_id = 'base'
            fill_wrench_msg(hand, [0.0, 0.0, 4.0, 0.0, 0.0, 0.0])
            t_end = time.monotonic() + 0.6
            while time.monotonic() < t_end:      # the teacher lifts the pen, 100 Hz
                client.pub_hand.publish(hand)
                time.sleep(0.01)
            p1 = client.poses[-1][2].copy()
            speed_released = np.linalg.norm(client.dq)
            assert p1[2] - p0[2] > 0.01
            time.sleep(1.0)                       # let go: joint friction slows the arm
            with client.lock:
                w = np.array([x for _, _, x in client.wrenches[-200:]])
            assert np.linalg.norm(client.dq) < 0.7 * speed_released
            assert np.abs(w.mean(axis=0)[:3]).max() < 0.05     # no contact, noise only
            assert not client.stats['holding'] and client.stats['stale_events'] == 0
        finally:
            client.close()


def test_the_hand_intent_drives_the_lockstep_as_far_as_it_reaches():
    """The hand inside lfd_sim: the sim steps while its state is before the newest stamp
    all three intent streams have, then waits there; the hand pulls the arm towards the
    intended pose; a malformed intent message is rejected and counted; hand/engaged false
    lets go (the stream's end)."""
    from geometry_msgs.msg import TwistStamped
    from std_msgs.msg import Bool
    with private_group() as group:
        start_sim(group, mode='lockstep', scene='empty', teach_mode=True,
                  ft_noise_force=0.0, ft_noise_torque=0.0)
        client = SimClient(group.domain_id)
        try:
            n = client.node
            pubs = {'pose': n.create_publisher(PoseStamped, 'hand/pose', qos.SETPOINT),
                    'twist': n.create_publisher(TwistStamped, 'hand/twist', qos.SETPOINT),
                    'press': n.create_publisher(WrenchStamped, 'hand/press', qos.SETPOINT)}
            engaged = n.create_publisher(Bool, 'hand/engaged', qos.LATCHED)
            assert wait_until(lambda: client.q is not None and client.poses, 30)
            with client.lock:
                t0, p0, q0 = client.poses[-1][1:]
            assert wait_until(lambda: all(p.get_subscription_count() for p in pubs.values()),
                              30)
            target = p0 + np.array([0.0, 0.03, 0.0])

            def intent(stamp_ns, which=('pose', 'twist', 'press'), position=target):
                for key in which:
                    msg = {'pose': PoseStamped, 'twist': TwistStamped,
                           'press': WrenchStamped}[key]()
                    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10 ** 9)
                    if key == 'pose':
                        fill_pose_msg(msg, position, q0)
                    pubs[key].publish(msg)

            t0_ns = round(t0 * 1e9)
            engaged.publish(Bool(data=True))
            for k in range(0, 31):                     # 300 ms of intent, 100 Hz
                intent(t0_ns + k * 10_000_000)
            intent(t0_ns + 400_000_000, which=('pose', 'twist'))   # press missing: not yet
            end = t0 + 0.3
            assert wait_until(lambda: client.poses and client.poses[-1][1] >= end - 1e-9, 60)
            time.sleep(0.5)                          # ... and it waits there
            with client.lock:
                stamps = [s for _, s, *_ in client.poses]
                p1 = client.poses[-1][2]
            assert max(stamps) == pytest.approx(end, abs=1e-9)
            assert p1[1] - p0[1] > 0.005             # pulled towards the intended pose
            # malformed: a non-finite hand/pose is rejected, the node lives on
            bad = PoseStamped()
            bad.pose.position.x = math.nan
            bad.header.stamp.sec, bad.header.stamp.nanosec = divmod(t0_ns + 500_000_000,
                                                                    10 ** 9)
            pubs['pose'].publish(bad)
            assert client.wait_stats(lambda s: s['rejected_hand_intent'] >= 1, 30)
            intent(t0_ns + 400_000_000, which=('press',))   # now 400 ms reach
            assert wait_until(lambda: client.poses[-1][1] >= t0 + 0.4 - 1e-9, 60)
            engaged.publish(Bool(data=False))        # let go: the intent is forgotten
            time.sleep(0.3)
            intent(t0_ns + 600_000_000)
            time.sleep(0.5)
            with client.lock:
                assert max(s for _, s, *_ in client.poses) == pytest.approx(t0 + 0.4, abs=1e-9)
            assert client.wait_stats(lambda s: s['hand_steps'] >= 400, 30)
        finally:
            client.close()
