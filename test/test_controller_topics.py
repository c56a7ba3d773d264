"""Topic-level tests of lfd_controller: the real ``lfd_sim`` (lockstep) and ``lfd_controller``
processes, with an in-test rclpy client that publishes the setpoints.

The client paces itself on the simulated time: it subscribes to /clock (200 Hz) and
publishes desired poses (and wrenches, stiffness) stamped on a 5 ms grid 50 ms ahead of
the clock, as lfd_playback does. It measures on /franka/ee_pose (200 Hz) and
/ft_sensor/wrench (1 kHz). The sim's lockstep mode makes the loop run as fast as the
controller computes; since the controller renders setpoints by their stamps, a run does
not depend on when the setpoints arrived (tested below).
"""
import json
import math
import os
import threading
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, QuaternionStamped, WrenchStamped
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String

from lfd_ros.ros import qos
from lfd_ros.core import quaternion as Q
from lfd_ros.experiment.processes import ProcessGroup, pick_domain_id, wait_until
from lfd_ros.io.params import config_dir, load_params
from lfd_ros.ros.conversions import fill_pose_msg, fill_stamp, fill_wrench_msg, \
    pose_from_msg, stamp_to_sec, wrench_from_msg
from sim_bridge.sim import scenes

from rclpy_harness import spin_until_stopped

_GROUPS = iter(range(1000))
NS = 1_000_000_000
GRID_NS = 5_000_000          # setpoint stamps every 5 ms (200 Hz) of simulated time
LOOKAHEAD = 0.05             # stamped this far ahead of the clock [s], like lfd_playback
DRAWING_YAML = os.path.join(config_dir(), 'controller_drawing.yaml')
LOCKSTEP_YAML = os.path.join(config_dir(), 'controller_lockstep.yaml')


class SetpointClient:
    """Publishes setpoints paced by /clock and records the TCP pose and the F/T wrench."""

    def __init__(self, domain_id):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(domain_id))
        n = self.node = rclpy.create_node(f'controller_test_{domain_id}', context=self.context)
        from rclpy.experimental import EventsExecutor   # SingleThreaded is too slow here
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(n)
        self.pub_pose = n.create_publisher(PoseStamped, 'lfd/desired_pose', qos.SETPOINT)
        self.pub_wrench = n.create_publisher(WrenchStamped, 'lfd/desired_wrench', qos.SETPOINT)
        self.pub_k = n.create_publisher(Float64MultiArray, 'lfd/stiffness', qos.SETPOINT)
        self.pub_frame = n.create_publisher(QuaternionStamped, 'lfd/constraint_frame',
                                            qos.SETPOINT)
        deep = QoSProfile(depth=500, reliability=ReliabilityPolicy.BEST_EFFORT)
        # newest clock only: a briefly descheduled client must not publish a backlog of
        # setpoints stamped in the past
        n.create_subscription(Clock, '/clock', self._on_clock, qos.CLOCK)
        n.create_subscription(PoseStamped, 'franka/ee_pose', self._on_pose, deep)
        self._wrench_sub = None
        n.create_subscription(String, 'lfd/controller/stats', self._on_stats, qos.LATCHED)
        n.create_subscription(String, 'sim/stats', self._on_sim_stats, qos.LATCHED)
        self.lock = threading.Lock()
        self.t_sim = None
        self.ref = None            # fn(t) -> (pos, quat, wrench or None, stiffness or None)
        self.frame = None          # constraint frame (w, x, y, z) published with each pose
        self.t_ref0 = 0.0          # stamp [s] of ref(0)
        self._ref0_ns = 0
        self._absolute = False
        self.first_stamp = None    # first stamp published for the current reference [s]
        self.lookahead_ns = int(LOOKAHEAD * NS)
        self.burst = False         # publish every other clock tick only (arrival jitter)
        self.paused = False        # publish nothing (a starved playback), the clock still read
        self._clock_lock = threading.Lock()
        self._last_clock = None
        self._ticks = 0
        self._next_ns = None       # next grid stamp to publish [ns]
        self._last_ns = 0
        self._ref0_ready = threading.Event()
        self.poses = []            # (t, pos (3,), quat (4,))
        self.wrenches = []         # (t, wrench (6,))
        self.stats = None
        self.sim_stats = None
        self._pose_msg = PoseStamped()
        self._pose_msg.header.frame_id = 'base'
        self._wrench_msg = WrenchStamped()
        self._wrench_msg.header.frame_id = 'base'
        self._frame_msg = QuaternionStamped()
        self._frame_msg.header.frame_id = 'base'
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        spin_until_stopped(self)

    # -- callbacks ----------------------------------------------------------------------
    def _on_clock(self, msg):
        with self._clock_lock:
            self._last_clock = msg
            self._publish_due(msg)

    def resume(self):
        """End a pause as a starved process wakes: with the newest clock it received."""
        with self._clock_lock:
            self.paused = False
            if self._last_clock is not None:
                self._publish_due(self._last_clock)

    def _publish_due(self, msg):
        t_ns = msg.clock.sec * NS + msg.clock.nanosec
        self.t_sim = t_ns / NS
        ref = self.ref
        if ref is None or self.paused:
            return
        self._ticks += 1
        if self.burst and self._ticks % 2:
            return                         # publish in pairs: later arrival, same stamps
        if self._next_ns is None:          # first tick of a new reference
            self._next_ns = max(t_ns, self._last_ns + GRID_NS)
            self._ref0_ns = 0 if self._absolute else self._next_ns
            self.t_ref0 = self._ref0_ns / NS
            self.first_stamp = self._next_ns / NS
            self._ref0_ready.set()
        # every grid stamp up to now + lookahead (also the ones of a missed clock tick)
        while self._next_ns <= t_ns + self.lookahead_ns:
            self._publish_setpoint(ref, self._next_ns)
            self._last_ns = self._next_ns
            self._next_ns += GRID_NS

    def _publish_setpoint(self, ref, s_ns):
        pos, quat, wrench, stiff = ref((s_ns - self._ref0_ns) / NS)
        s = s_ns / NS
        if pos is not None:
            fill_stamp(self._pose_msg.header.stamp, s)
            fill_pose_msg(self._pose_msg, pos, quat)
            self.pub_pose.publish(self._pose_msg)
        if wrench is not None:
            fill_stamp(self._wrench_msg.header.stamp, s)
            fill_wrench_msg(self._wrench_msg, wrench)
            self.pub_wrench.publish(self._wrench_msg)
        if stiff is not None:
            self.pub_k.publish(Float64MultiArray(data=[float(v) for v in stiff]))
        frame = self.frame
        if frame is not None:
            fill_stamp(self._frame_msg.header.stamp, s)
            o = self._frame_msg.quaternion
            o.w, o.x, o.y, o.z = (float(v) for v in frame)
            self.pub_frame.publish(self._frame_msg)

    def _on_pose(self, msg):
        pos, quat = pose_from_msg(msg)
        with self.lock:
            self.poses.append((stamp_to_sec(msg.header.stamp), pos, quat))

    def _on_wrench(self, msg):
        with self.lock:
            self.wrenches.append((stamp_to_sec(msg.header.stamp), wrench_from_msg(msg)))

    def _on_stats(self, msg):
        self.stats = json.loads(msg.data)

    def _on_sim_stats(self, msg):
        self.sim_stats = json.loads(msg.data)

    @property
    def cmd_ok(self):
        """No command rejected by the sim (every torque vector finite, 7 long)."""
        assert wait_until(lambda: self.sim_stats is not None, 15.0), 'no sim/stats'
        return self.sim_stats.get('rejected_commands', 0) == 0

    # -- helpers ------------------------------------------------------------------------
    def record_wrench(self):
        """Record every /ft_sensor/wrench message (1 kHz; deep queue: the raw signal
        chatters at the ms scale, so 100 ms means need all of its samples)."""
        if self._wrench_sub is None:
            deep = QoSProfile(depth=2000, reliability=ReliabilityPolicy.BEST_EFFORT)
            self._wrench_sub = self.node.create_subscription(
                WrenchStamped, 'ft_sensor/wrench', self._on_wrench, deep)

    def wait_sim(self, duration, timeout=120.0):
        """Block until the simulated time advanced by ``duration`` [s]."""
        assert wait_until(lambda: self.t_sim is not None, 60.0), 'no /clock from lfd_sim'
        t_end = self.t_sim + duration
        assert wait_until(lambda: self.t_sim >= t_end, timeout), \
            f'simulated time stuck at {self.t_sim:.3f} s (target {t_end:.3f} s)'
        # the poses come through another callback than the clock: on a busy machine the
        # clock can be read ahead of them; let the pose stream catch up (its newest within
        # 50 ms of simulated time: it is best effort)
        wait_until(lambda: self.poses and self.poses[-1][0] >= t_end - 0.05, 60.0)

    def current_pose(self):
        assert wait_until(lambda: len(self.poses) > 0, 60.0), 'no /franka/ee_pose'
        with self.lock:
            _, p, q = self.poses[-1]
        return p.copy(), q.copy()

    def drive(self, ref, absolute=False):
        """Publish ``ref(t - t0)`` stamped ``t`` on a 5 ms grid, ``lookahead`` s ahead of the
        simulated time, as lfd_playback does; ``t0`` (returned) is the first stamp of the
        new reference, right after the last one published for the previous reference
        (``absolute``: ``ref(t)``, t0 = 0)."""
        with self._clock_lock:       # not while the spin thread publishes the old one
            self._ref0_ready.clear()
            self._next_ns = None
            self._absolute = absolute
            self.ref = ref
        assert self._ref0_ready.wait(30.0), 'no /clock tick to start the reference'
        return self.t_ref0

    def poses_since(self, t0):
        with self.lock:
            rows = [(t, p, q) for t, p, q in self.poses if t >= t0]
        t = np.array([r[0] for r in rows])
        return t, np.array([r[1] for r in rows]), np.array([r[2] for r in rows])

    def wrenches_since(self, t0):
        with self.lock:
            rows = [(t, w) for t, w in self.wrenches if t >= t0]
        return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])

    def set_parameters(self, node_name, values, timeout=10.0, attempts=3):
        cli = self.node.create_client(SetParameters, f'/{node_name}/set_parameters')
        assert cli.wait_for_service(timeout_sec=timeout), 'no set_parameters service'
        req = SetParameters.Request()
        for name, v in values.items():
            req.parameters.append(ParameterMsg(name=name, value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                double_array_value=[float(x) for x in v])))
        # setting a parameter again is harmless: a reply lost on a loaded machine (to a
        # server that had not yet discovered this client; no response in 10 s in one
        # loaded run) is asked for again
        for _ in range(attempts):
            fut = cli.call_async(req)
            if wait_until(fut.done, timeout):
                return [r.successful for r in fut.result().results]
        raise AssertionError(f'set_parameters: no response in {attempts} x {timeout} s')

    def close(self):
        self._stop = True
        self._thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def constant(pos, quat, wrench=None, stiffness=None):
    return lambda t: (pos, quat, wrench, stiffness)


class Rig:
    def __init__(self, scene, controller_params=None, params_file=None, sim_params=None,
                 controller_remap=None):
        self.group = ProcessGroup(domain_id=pick_domain_id(os.getpid() + 31 * next(_GROUPS)))
        self.group.__enter__()
        try:
            self.sim = self.group.start('lfd_sim', params={
                'mode': 'lockstep', 'scene': scene, 'clock_rate': 200.0,
                'ee_pose_rate': 200.0, 'stats_period': 5.0, **(sim_params or {})})
            # watchdog 0.5 s (default 0.1 s): the test client is a Python process on 2 shared
            # cores and can be descheduled for a few 100 ms of simulated time; the watchdog
            # test below uses this value too
            # lockstep: normal scheduling (a FIFO controller would only take CPU from the
            # test client; lfd-experiment's lockstep runs do the same)
            self.ctl = self.group.start('lfd_controller', params=dict(
                {'stats_period': 2.0, 'watchdog_timeout': 0.5, 'thread_priority': 0,
                 'lock_memory': False}, **(controller_params or {})),
                params_file=params_file, remap=controller_remap)
            self.client = SetpointClient(self.group.domain_id)
            self.client.wait_sim(0.3)
        except BaseException:
            self.close()
            raise

    def close(self):
        client = getattr(self, 'client', None)
        if client is not None:
            client.close()
        self.group.__exit__(None, None, None)


@pytest.fixture(scope='module')
def empty_rig():
    rig = Rig('empty')
    yield rig
    print(rig.ctl.log_text()[-1500:])
    rig.close()


# ---------------------------------------------------------------------------------------

def test_same_stamps_same_motion_whatever_the_arrival():
    """Setpoints are rendered by stamp: two runs of the same stamped reference, one with
    every setpoint published as soon as due, one publishing in pairs on every other clock
    tick (5 ms of simulated time later, plus whatever the machine adds), give the same
    motion. The reference starts at the pose the controller holds at t = 0 (Pinocchio
    forward kinematics of HOME_Q, as in the controller) and moves from t = 8 s. First in
    this module: the module's shared rigs, spinning in lockstep, would load the machine."""
    from lfd_ros.core.robot_model import RobotModel
    from lfd_ros.tasks import HOME_Q
    m = RobotModel('none')
    m.update(np.asarray(HOME_Q['empty'], float), np.zeros(7))
    p0, q0 = m.tcp_position.copy(), m.tcp_quaternion.copy()
    move = _tracking_ref(p0, q0, None)
    # the client must be publishing before t_move in both runs: the lockstep pair runs
    # several times faster than real time while a loaded machine starts the client
    t_move, t_end = 8.0, 10.6

    def ref(t):
        return move(t - t_move) if t >= t_move else (p0, q0, None, None)

    runs = []
    for burst in (False, True):
        # setpoint_sync_timeout (config/controller_lockstep.yaml's): a tick past the newest
        # setpoint waits for the next one. Without it a test process starved for longer
        # than its look-ahead (46 late setpoints in one loaded run) made the controller
        # extrapolate in one run and not the other: the machine's timing, not the arrival
        # pattern under test
        rig = Rig('empty', sim_params={'lockstep_timeout': 2.0, 'joint_position_noise': 0.0,
                                       'joint_velocity_noise': 0.0},
                  controller_params={'setpoint_sync_timeout': 1.0})
        try:
            c = rig.client
            c.burst = burst
            # stamped 0.15 s ahead (not 0.05; lfd_playback's default, 30 setpoints of the
            # controller's 64-deep track at 200 Hz): a test process starved for a few 10 ms on
            # 2 shared cores must not make a setpoint late (then rendered by extrapolation,
            # which is where arrival would matter); the arrival pattern still differs
            c.lookahead_ns = int(0.15 * NS)
            c.drive(ref, absolute=True)
            assert c.first_stamp < t_move - 0.2, \
                f'the client started publishing at t = {c.first_stamp:.3f} s, too late'
            c.wait_sim(t_end + 0.1 - c.t_sim)
            t, pos, quat = c.poses_since(t_move)
            c.wait_sim(0.05)
            runs.append(({round(ti, 4): i for i, ti in enumerate(t) if ti <= t_end}, pos, quat,
                         dict(c.stats)))
        finally:
            rig.close()
    (ia, pa, qa, sa), (ib, pb, qb, sb) = runs
    common = sorted(set(ia) & set(ib))
    # the poses compared are those both runs received (best effort: how many a busy client
    # gets is the machine's matter); every stamp is on the sim's 5 ms pose grid, and the
    # common ones reach both ends of the motion: a difference, once there, stays to the end
    for stamps in (ia, ib):
        k = np.array(sorted(stamps)) * 200
        assert np.all(np.abs(k - np.round(k)) < 1e-6) and np.all(np.diff(k) > 0.5)
    assert common and common[0] < t_move + 0.5 and common[-1] > t_end - 0.5, \
        (len(common), common[:1], common[-1:])
    dp = np.array([np.linalg.norm(pa[ia[k]] - pb[ib[k]]) for k in common])
    dq = np.array([Q.rotation_angle(qa[ia[k]], qb[ib[k]]) for k in common])
    ref_p = np.array([ref(k)[0] for k in common])
    err = np.array([np.linalg.norm(pa[ia[k]] - ref(k)[0]) for k in common])
    print(f'same stamps, different arrival: max position difference {dp.max():.3e} m, '
          f'orientation {dq.max():.3e} rad over {len(common)} poses; tracking RMS '
          f'{np.sqrt(np.mean(err ** 2)) * 1e3:.3f} mm (moved up to '
          f'{np.linalg.norm(ref_p - p0, axis=1).max() * 1e3:.0f} mm); restamped '
          f'{sa["restamped_setpoints"]}/{sb["restamped_setpoints"]}, dropped '
          f'{sa["dropped_setpoints"]}/{sb["dropped_setpoints"]}, late '
          f'{sa["late_setpoints"]}/{sb["late_setpoints"]}')
    assert sa['watchdog_trips'] == sb['watchdog_trips'] == 0, 'setpoint stream stalled'
    assert np.linalg.norm(ref_p - p0, axis=1).max() > 0.1      # it really moved
    assert dp.max() < 1e-12 and dq.max() < 1e-12             # bit for bit, in practice


@pytest.mark.parametrize('timing', ['stamp', 'arrival'])
def test_lockstep_waits_for_a_starved_setpoint_stream(timing):
    """config/controller_lockstep.yaml (setpoint_sync_timeout): a setpoint stream that
    stops (here until the pair has stood still for 0.3 s of wall time), as a playback node
    does when it gets no CPU, holds the lockstep pair: simulated time advances only
    through the stream's look-ahead meanwhile (stamp timing; with arrival timing, where
    the stream is stamped at its send time as crisp's, up to its next setpoint's time),
    the tick past it waits for the next setpoint, and the stream goes on without a watchdog
    trip. Without the overlay the pair runs on past the last
    setpoint (the reference is then extrapolated or held, which is where a lockstep
    reproduction depended on the machine)."""
    arrival = timing == 'arrival'
    ctl = {'interpolation.timing': 'arrival', 'interpolation.arrival_ramp': GRID_NS / NS} \
        if arrival else None
    advance = {}
    for sync in (True, False):
        rig = Rig('empty', controller_params=ctl, params_file=LOCKSTEP_YAML if sync else None)
        try:
            c = rig.client
            if arrival:
                c.lookahead_ns = 0        # stamped when sent
            p0, q0 = c.current_pose()
            # the controller must hear the stream from its start (discovery)
            assert wait_until(lambda: c.pub_pose.get_subscription_count() > 0, 30.0)
            c.drive(constant(p0, q0))
            c.wait_sim(0.3)
            c.paused = True
            t_a = c.t_sim
            if sync:     # until the pair stops (the look-ahead used up), then 0.3 s more
                marks = [(time.monotonic(), t_a)]

                def stalled():
                    now, t = time.monotonic(), c.t_sim
                    if t != marks[-1][1]:
                        marks.append((now, t))
                    return now - marks[-1][0] > 0.3
                assert wait_until(stalled, 20.0), 'the lockstep pair did not wait'
            else:        # the pair runs on past the look-ahead (however loaded the machine)
                assert wait_until(lambda: c.t_sim > t_a + 0.3, 20.0)
            t_b = c.t_sim
            c.resume()
            c.wait_sim(0.3)
            w0 = c.stats['wall_time_s'] if c.stats else 0.0    # a report after the pause
            assert wait_until(lambda: c.stats and c.stats['wall_time_s'] > w0 + 0.5, 30.0)
            st = dict(c.stats)
            advance[sync] = t_b - t_a
            print(f'sync {sync}: {t_b - t_a:.3f} s simulated in the pause; waits '
                  f'{st["setpoint_sync_waits"]}, timeouts {st["setpoint_sync_timeouts"]}, '
                  f'late {st["late_setpoints"]}, trips {st["watchdog_trips"]}')
            if sync:
                assert st['setpoint_sync_waits'] >= 1 and st['setpoint_sync_timeouts'] == 0
                assert st['watchdog_trips'] == 0, st
            else:
                assert st['setpoint_sync_waits'] == 0
        finally:
            rig.close()
    # the look-ahead or one stream period (and one clock period of reading)
    assert advance[True] < (GRID_NS / NS if arrival else LOOKAHEAD) + 0.02, advance
    assert advance[False] > 0.3, advance


def test_hold_drift_below_1mm(empty_rig):
    c = empty_rig.client
    p0, q0 = c.current_pose()
    t0 = c.drive(constant(p0, q0, stiffness=[400.0] * 3 + [12.0] * 3))
    c.wait_sim(5.0)
    t, pos, quat = c.poses_since(t0)
    drift = np.linalg.norm(pos - p0, axis=1)
    rot = Q.rotation_angle(quat, q0)
    print(f'hold: max drift {drift.max() * 1e3:.4f} mm, final {drift[-1] * 1e3:.4f} mm, '
          f'max rotation {np.degrees(rot.max()):.4f} deg over {t[-1] - t[0]:.2f} s')
    assert t[-1] - t[0] > 4.9
    assert drift.max() < 1e-3
    assert c.cmd_ok


def _step_response(c, p0, q0, step, k):
    t0 = c.drive(constant(p0 + step, q0, stiffness=[k] * 3 + [15.0] * 3))
    c.wait_sim(2.5)
    t, pos, _ = c.poses_since(t0)
    axis = int(np.argmax(np.abs(step)))
    prog = (pos[:, axis] - p0[axis]) / step[axis]
    err = np.linalg.norm(pos - (p0 + step), axis=1)
    late = np.nonzero(err > 2e-3)[0]
    settle = (t[late[-1] + 1] - t0 if late[-1] + 1 < len(t) else np.inf) if late.size else 0.0
    return max(prog.max() - 1.0, 0.0), err[-1], settle


def test_step_5cm_K600_settles_without_overshoot(empty_rig):
    c = empty_rig.client
    p0, q0 = c.current_pose()
    c.drive(constant(p0, q0, stiffness=[600.0] * 3 + [15.0] * 3))   # K = 600 at zero error
    c.wait_sim(0.2)
    assert wait_until(lambda: c.stats is not None, 15.0), 'no /lfd/controller/stats'
    trips0 = c.stats['watchdog_trips']
    over, final, settle = _step_response(c, p0, q0, np.array([0.05, 0.0, 0.0]), 600.0)
    print(f'step +5 cm x at K=600: overshoot {over * 100:.2f} %, final error '
          f'{final * 1e3:.3f} mm, within 2 mm after {settle:.3f} s')
    over_b, final_b, settle_b = _step_response(c, p0 + [0.05, 0, 0], q0,
                                               np.array([-0.05, 0.0, 0.0]), 600.0)
    print(f'step back: overshoot {over_b * 100:.2f} %, final error {final_b * 1e3:.3f} mm, '
          f'within 2 mm after {settle_b:.3f} s')
    assert over <= 0.05 and over_b <= 0.05
    assert final < 2e-3 and final_b < 2e-3
    c.wait_sim(0.1)
    assert c.stats['watchdog_trips'] == trips0            # the setpoint stream was healthy


def _tracking_ref(p0, q0, k6, amp=0.15, period=2.4, angle=0.3):
    """Out and back along y (+z), peak speed amp * pi / period = 0.2 m/s, with a
    rotation about base y by up to ``angle`` rad; holds at the start afterwards."""
    direction = np.array([0.0, 1.0, 0.5]) / np.linalg.norm([0.0, 1.0, 0.5])

    def ref(t):
        s = math.sin(math.pi * min(max(t, 0.0), period) / period) ** 2
        pos = p0 + amp * s * direction
        quat = Q.multiply(Q.quat_from_rotvec([0.0, angle * s, 0.0]), q0)
        return pos, quat, None, k6
    return ref


def test_tracking_rms_per_stiffness(empty_rig):
    c = empty_rig.client
    p0, q0 = c.current_pose()
    results = {}
    for name, k6 in (('K_max', [600.0] * 3 + [15.0] * 3), ('K_const', [400.0] * 3 + [12.0] * 3),
                     ('K_min', [40.0] * 3 + [3.0] * 3)):
        c.drive(constant(p0, q0, stiffness=k6))           # change K at rest (free)
        c.wait_sim(0.3)
        ref = _tracking_ref(p0, q0, k6)
        t0 = c.drive(ref)
        c.wait_sim(2.4)
        t, pos, quat = c.poses_since(t0)
        t = t[t - t0 <= 2.4]
        ref_p = np.array([ref(ti - t0)[0] for ti in t])
        ref_q = np.array([ref(ti - t0)[1] for ti in t])
        e_p = np.linalg.norm(pos[:len(t)] - ref_p, axis=1)
        e_o = Q.rotation_angle(quat[:len(t)], ref_q)
        results[name] = (np.sqrt(np.mean(e_p ** 2)), np.sqrt(np.mean(e_o ** 2)))
        print(f'tracking 0.2 m/s, {name} {k6[0]:.0f} N/m {k6[3]:.0f} Nm/rad: RMS position '
              f'error {results[name][0] * 1e3:.2f} mm, RMS orientation error '
              f'{np.degrees(results[name][1]):.3f} deg')
        c.drive(constant(p0, q0, stiffness=k6))
        c.wait_sim(1.5 if name == 'K_min' else 0.6)       # settle back at the start
    assert results['K_max'][0] < results['K_const'][0] < results['K_min'][0]
    # the orientation follows for every K (not following at all: RMS of 0.3 sin^2 =
    # 10.5 deg). Its error does not order with K: translation and rotation are coupled
    # through Lambda(q) (with the Pinocchio plant: 600/15 -> 4.0 deg, 40/3 -> 4.5 deg,
    # 600/3 -> 9.7 deg, 40/15 -> 1.7 deg).
    not_following = 0.3 * math.sqrt(3.0 / 8.0)
    assert all(r[1] < 0.7 * not_following for r in results.values())
    assert c.cmd_ok


def test_bad_input_rejected_and_stale_setpoints_hold(empty_rig):
    c, ctl = empty_rig.client, empty_rig.ctl
    p0, q0 = c.current_pose()
    c.drive(constant(p0, q0, stiffness=[400.0] * 3 + [12.0] * 3))
    c.wait_sim(0.3)
    c.wait_sim(0.3)
    before = dict(c.stats or {})
    bad = PoseStamped()
    bad.header.frame_id = 'base'
    fill_stamp(bad.header.stamp, c.t_sim)
    # while good setpoints keep coming, inject malformed ones
    fill_pose_msg(bad, [np.nan, 0.0, 0.4], q0)
    c.pub_pose.publish(bad)                                           # NaN position
    fill_pose_msg(bad, p0 + [0.2, 0, 0], [0.0, 0.0, 0.0, 0.0])
    c.pub_pose.publish(bad)                                           # zero quaternion
    fill_pose_msg(bad, p0 + [0.2, 0, 0], q0)
    bad.header.frame_id = 'world'
    c.pub_pose.publish(bad)                                           # wrong frame
    c.pub_k.publish(Float64MultiArray(data=[600.0] * 5))              # wrong length
    asym = np.diag([600.0] * 6)
    asym[0, 1] = 50.0
    c.pub_k.publish(Float64MultiArray(data=asym.ravel().tolist()))    # not symmetric
    c.pub_k.publish(Float64MultiArray(data=[-1.0] + [600.0] * 5))    # negative
    wbad = WrenchStamped()
    wbad.header.frame_id = 'base'
    fill_wrench_msg(wbad, [np.inf, 0, 0, 0, 0, 0])
    c.pub_wrench.publish(wbad)                                        # non-finite wrench
    c.wait_sim(0.5)
    # then move slowly and stop publishing mid-way: the watchdog must hold the pose
    # measured when the setpoints went stale
    t_move = c.drive(lambda t: (p0 + [0.0, min(t, 1.0) * 0.05, 0.0], q0, None, None))
    c.wait_sim(0.5)
    c.ref = None
    t_stop = c.t_sim
    c.wait_sim(2.0)
    t, pos, _ = c.poses_since(t_move)
    after = c.stats
    assert wait_until(lambda: c.stats is not None and c.stats.get('watchdog_trips', 0) >= 1,
                      10.0)
    after = c.stats
    log = ctl.log_text()
    print(f'phases: move from {t_move:.3f} s, setpoints stopped at {t_stop:.3f} s')
    print('\n'.join(ln for ln in log.splitlines() if 'watchdog' in ln or 'active' in ln))
    print({k: after[k] - before.get(k, 0) for k in ('rejected_pose', 'rejected_stiffness',
                                                     'rejected_wrench', 'watchdog_trips')})
    assert ctl.alive()
    assert after['rejected_pose'] - before.get('rejected_pose', 0) >= 3
    assert after['rejected_stiffness'] - before.get('rejected_stiffness', 0) >= 3
    assert after['rejected_wrench'] - before.get('rejected_wrench', 0) >= 1
    assert after['nonfinite_ticks'] == 0
    assert 'watchdog' in log and 'rejected pose' in log and 'rejected stiffness' in log
    assert c.cmd_ok                                           # every torque finite, 7 long
    # the injected bad targets (0.2 m jumps) had no effect: nothing moved beyond the ramp
    assert np.all(pos[:, 0] < p0[0] + 2e-3)
    # hold after the trip: the arm stays where it was ~timeout after the last setpoint
    held = pos[t > t_stop + 0.6]
    spread = np.linalg.norm(held - held[0], axis=1).max()
    print(f'stale setpoints: held pose moved {spread * 1e3:.3f} mm over the last 1.2 s; '
          f'y at stop {pos[np.argmin(np.abs(t - t_stop)), 1] - p0[1]:.4f} m')
    assert spread < 1e-3
    assert held[0, 1] - p0[1] > 0.015                       # it held where it was, not p0


# ---------------------------------------------------------------------------------------
# whiteboard

def _drawing_gains():
    p = load_params(DRAWING_YAML, 'controller')
    return p['force_feedback.kp'], p['force_feedback.ki']


@pytest.fixture(scope='module')
def board_rig():
    rig = Rig('whiteboard', params_file=DRAWING_YAML,
              controller_params={'force_feedback.kp': [0.0] * 6, 'force_feedback.ki': [0.0] * 6,
                                 'watchdog_timeout': 1.0})
    yield rig
    print(rig.ctl.log_text()[-1500:])
    rig.close()


def _press_and_draw(c, p_start, q0, direction, fd=5.0, approach=3.0, move=4.0):
    """Press F_d along +x at p_start (x is force-controlled), then move 0.2 m in y-z."""
    k6 = [600.0] * 3 + [15.0] * 3
    wrench = np.array([fd, 0, 0, 0, 0, 0])

    def ref(t):
        s = min(max((t - approach) / move, 0.0), 1.0)
        s = 0.5 - 0.5 * math.cos(math.pi * s)
        pos = p_start + direction * 0.2 * s + np.array([0.0, 0.0, -0.04 * math.sin(math.pi * s)])
        return pos, q0, wrench, k6
    t0 = c.drive(ref)
    c.wait_sim(approach + move + 0.2)
    return t0


def test_whiteboard_force_tracking_with_and_without_feedback(board_rig):
    c = board_rig.client
    log = board_rig.ctl.log_text()
    assert 'tool=pen task=drawing S=[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]' in log   # from the task registry
    c.record_wrench()
    assert wait_until(lambda: c.stats is not None, 15.0), 'no /lfd/controller/stats'
    p0, q0 = c.current_pose()
    assert p0[0] < scenes.BOARD_X
    results = {}
    for name, direction in (('feed-forward only', np.array([0.0, 1.0, 0.0])),
                            ('PI feedback', np.array([0.0, -1.0, 0.0]))):
        if name == 'PI feedback':
            kp, ki = _drawing_gains()
            assert all(c.set_parameters('controller', {'force_feedback.kp': kp,
                                                       'force_feedback.ki': ki}))
        p_start, _ = c.current_pose()
        p_start[0] = p0[0]
        trips = c.stats['watchdog_trips']
        t0 = _press_and_draw(c, p_start, q0, direction)
        c.wait_sim(0.05)
        assert c.stats['watchdog_trips'] == trips, \
            'setpoint stream interrupted for > 1 s of simulated time (machine overloaded?)'
        t, w = c.wrenches_since(t0)
        steady = (t - t0 > 3.2) & (t - t0 < 6.8)            # sliding, away from start/stop
        f = w[steady, 0]
        tt = t[steady]
        # 100 ms means of the measured force along x (windows with too few samples skipped)
        edges = np.arange(tt[0], tt[-1], 0.1)
        windows = [f[(tt >= a) & (tt < a + 0.1)] for a in edges[:-1]]
        # (the windows judged are those the client received: best effort at 1 kHz, how many
        # a busy client gets is the machine's matter; ten of the 36 at least)
        means = np.array([x.mean() for x in windows if x.size >= 50])
        assert means.size >= 10, ('too few F/T samples received', means.size, len(windows))
        static = w[(t - t0 > 2.5) & (t - t0 < 3.0), 0]
        dev = np.abs(means - 5.0)
        results[name] = (np.percentile(dev, 95), abs(f.mean() - 5.0),
                         np.sqrt(np.mean((f - 5.0) ** 2)), static.mean(), dev.max())
        print(f'whiteboard, {name}: pressed at rest F_x {static.mean():.3f} N; while drawing '
              f'mean F_x {f.mean():.3f} N, |100 ms mean - 5 N| p95 {results[name][0]:.3f} N '
              f'max {dev.max():.3f} N, raw RMS error {results[name][2]:.3f} N (desired 5 N; '
              f'the raw signal chatters, see test_controller_mujoco)')
    fb, ff = results['PI feedback'], results['feed-forward only']
    assert ff[3] > 1.0                                      # pushing on the board (sign)
    assert abs(fb[3] - 5.0) < 0.2                           # at rest: the desired force
    assert fb[1] < 0.1                                      # steady state: mean within 0.1 N
    assert fb[0] <= 0.5                                     # 95 % of 100 ms means in +-0.5 N
    assert fb[1] < ff[1] and fb[0] < ff[0]
    assert c.cmd_ok


# ---------------------------------------------------------------------------------------
# constraint frame

def test_selection_in_a_rotated_constraint_frame():
    """S = diag(1, 0, 0, 0, 0, 0) with D_f on the force axis, on the empty scene; the same
    commands -- a desired force F along u = (cos 45, sin 45, 0), the pose setpoint moving
    3 cm along v = (-sin 45, cos 45, 0) -- with the constraint frame as today (base axes),
    then rotated 45 deg about z by lfd/constraint_frame. Base axes: x is force-controlled,
    so the arm is pushed along base x by F's x component and ignores the pose's x part,
    while base y follows the pose's y part. Rotated: x_c = u is force-controlled, so the
    arm is pushed along u by the whole F and follows the pose along v = y_c exactly."""
    c45 = math.cos(math.pi / 4)
    u, v = np.array([c45, c45, 0.0]), np.array([-c45, c45, 0.0])
    q45 = Q.quat_from_rotvec([0.0, 0.0, math.pi / 4])           # R_c: base from frame
    force, k6 = 4.0, [600.0] * 3 + [15.0] * 3
    rig = Rig('empty', controller_params={'selection': [1, 0, 0, 0, 0, 0],
                                          'force_damping': [80.0] + [0.0] * 5})
    try:
        c = rig.client
        p0, q0 = c.current_pose()
        assert wait_until(lambda: c.pub_frame.get_subscription_count() > 0, 30.0)

        def phase():
            """Push with F along u while the pose setpoint moves 3 cm along v (smooth, 0.6 s),
            from the measured pose; returns the displacement [m] after 0.9 s."""
            c.drive(constant(c.current_pose()[0], q0, np.zeros(6), k6))  # at rest, F = 0
            c.wait_sim(0.25)
            p_start, _ = c.current_pose()

            def ref(t):
                s = 0.5 - 0.5 * math.cos(math.pi * min(max(t / 0.6, 0.0), 1.0))
                return p_start + 0.03 * s * v, q0, np.r_[force * u, 0, 0, 0], k6
            t0 = c.drive(ref)
            c.wait_sim(0.9)
            t, pos, quat = c.poses_since(t0)
            return pos[-1] - p_start, Q.rotation_angle(quat, q0).max()

        c.drive(constant(p0, q0, np.zeros(6), k6))
        c.wait_sim(0.1)
        d_base, rot_base = phase()                        # the frame as today
        c.frame = q45                                     # now rotated, by the topic
        d_rot, rot_rot = phase()
        st = c.stats
        # malformed frames are rejected and counted, the node lives on
        bad = QuaternionStamped()
        bad.header.frame_id = 'base'
        fill_stamp(bad.header.stamp, c.t_sim + 0.2)
        bad.quaternion.w = float('nan')
        c.pub_frame.publish(bad)
        bad.quaternion.w, bad.header.frame_id = 1.0, 'tool'
        c.pub_frame.publish(bad)
        c.frame = None                                    # the stream stops: held
        c.wait_sim(0.6)
        # the timeout comes a watchdog period (0.5 s) after the newest frame's place, which
        # the client stamped ahead of its view of the clock: wait for the stats that count
        # it and the two rejections (0 timeouts in the first stats after 0.6 s in one
        # loaded run)
        assert wait_until(lambda: c.stats.get('frame_timeouts', 0) >= 1
                          and c.stats.get('rejected_frame', 0) >= 2, 30.0), \
            {k: c.stats.get(k) for k in ('frame_timeouts', 'rejected_frame')}
        held = dict(c.stats)
        ok = c.set_parameters('controller', {'constraint_frame': [0.0, 0.0, 0.0, 1.0]})
        c.wait_sim(0.1)
        w1 = c.stats['wall_time_s']
        assert wait_until(lambda: c.stats['wall_time_s'] > w1, 15.0)
        reset = dict(c.stats)
        assert c.cmd_ok and rig.ctl.alive()
    finally:
        print(rig.ctl.log_text()[-1500:])
        rig.close()
    print(f'base axes: moved {np.round(d_base * 1e3, 2)} mm (x {d_base[0] * 1e3:.2f}, '
          f'y {d_base[1] * 1e3:.2f}); rotated 45 deg: along u {d_rot @ u * 1e3:.2f} mm, '
          f'along v {d_rot @ v * 1e3:.2f} mm, z {d_rot[2] * 1e3:.2f} mm; max rotation '
          f'{np.degrees(max(rot_base, rot_rot)):.2f} deg; frames {held["setpoints_frame"]}, '
          f'rejected {held["rejected_frame"]}, timeouts {held["frame_timeouts"]}, late '
          f'{st["late_frames"]}, tank scaled {st["tank_scaled_ticks"]}; frame held '
          f'{held["constraint_frame"]}, after the parameter {reset["constraint_frame"]}')
    # base axes (today): pushed along base x, the pose followed along base y only
    assert d_base[0] > 0.01                       # F_x = 2.8 N against D_f = 80 Ns/m
    assert abs(d_base[1] - 0.03 * c45) < 3e-3     # y follows the pose (21 mm)
    assert abs(d_base[2]) < 2e-3
    # rotated: pushed along u by all of F, the pose followed along v
    assert d_rot @ u > 0.01
    assert abs(d_rot @ v - 0.03) < 3e-3
    assert abs(d_rot[2]) < 2e-3
    # ... and the push along the force axis grows with the force on it (F vs F cos 45)
    assert d_rot @ u > 1.1 * d_base[0]
    assert max(rot_base, rot_rot) < math.radians(5.0)     # it does not tumble (~3 deg)
    # the frame came by the topic (how many of the client's best-effort frames a loaded
    # machine delivers is its matter: 7 in one loaded run; the motion above shows they
    # were applied). From ``held``, the first stats message after the malformed frames:
    # ``st``, the newest when the motion ended, can predate every frame (0 in one loaded
    # run, with the frame applied)
    assert held['setpoints_frame'] > 0
    assert held['rejected_frame'] == 2 and held['frame_timeouts'] == 1
    np.testing.assert_allclose(held['constraint_frame'], Q.xyzw_from_wxyz(q45), atol=1e-9)
    assert ok == [True]
    np.testing.assert_allclose(reset['constraint_frame'], [0, 0, 0, 1], atol=1e-12)
    assert held['nonfinite_ticks'] == 0
