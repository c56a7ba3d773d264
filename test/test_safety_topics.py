"""Topic-level tests of lfd_controller's safety layer (docs/safety.md): the real lfd_sim
(lockstep, empty scene) and lfd_controller processes, the setpoints from an in-test rclpy
client (test_controller_topics.SetpointClient).

* setpoint jumps: a desired pose 0.5 m and pi/2 rad away, a 1e4 N/m stiffness and a
  200 N desired force, with the limits at their defaults and off (printed side by side);
* one commander: a second publisher on lfd/desired_pose is refused by name, the first
  keeps control once it leaves;
* the reflex hold, driven from the test on ``reflex`` (the sim side is another branch).
"""
import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from lfd_ros.core import quaternion as Q
from lfd_ros.core.limits import JOINT_VELOCITY_LIMITS, TORQUE_LIMITS
from lfd_ros.experiment.processes import wait_until
from lfd_ros.ros import qos
from lfd_ros.ros.conversions import fill_pose_msg, fill_stamp

from test_controller_topics import Rig, constant

JUMP = np.array([0.0, 0.4, -0.3])          # 0.5 m
K_JUMP = [1e4] * 3 + [30.0] * 3
W_JUMP = [0.0, 0.0, 200.0, 0.0, 0.0, 0.0]


class Recorder:
    """Joint velocities and commanded torques of a rig (every message)."""

    def __init__(self, node):
        deep = QoSProfile(depth=2000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.dq_max = np.zeros(7)
        self.tau_max = np.zeros(7)
        self.nonfinite = 0
        node.create_subscription(JointState, 'joint_states', self._js, deep)
        node.create_subscription(Float64MultiArray, 'franka/effort_command', self._cmd, deep)

    def _js(self, msg):
        v = np.abs(np.asarray(msg.velocity[:7], float))
        if v.size == 7:
            np.maximum(self.dq_max, v, out=self.dq_max)

    def _cmd(self, msg):
        t = np.asarray(msg.data, float)
        if t.size == 7:
            if not np.all(np.isfinite(t)):
                self.nonfinite += 1
            np.maximum(self.tau_max, np.abs(t), out=self.tau_max)


class ReflexEvents:
    """The ERROR statuses (reflex events) lfd_sim publishes on ``reflex`` (latched)."""

    def __init__(self, node):
        self.errors = []
        self.n = 0                  # every status (lfd_sim publishes OK at its start)
        node.create_subscription(DiagnosticStatus, 'reflex', self._on, qos.LATCHED)

    def _on(self, msg):
        self.n += 1
        if msg.level == DiagnosticStatus.ERROR:
            self.errors.append(msg.message)


def _jump_run(limits):
    # the arm's collision reflex on (libfranka's default thresholds): the limits must keep
    # the jump below it; whether the run without them trips it is reported
    # setpoint_sync_timeout (lfd-experiment's lockstep setting): the pair waits for this
    # test's setpoint client when it falls behind; without it a client starved on a busy
    # machine started the jump 2.5 s of simulated time late (48 mm short at t0 + 4 s)
    rig = Rig('empty', controller_params={'limits.enabled': limits,
                                          'setpoint_sync_timeout': 1.0},
              sim_params={'collision_reflex': True})
    try:
        c = rig.client
        rec = Recorder(c.node)
        reflex = ReflexEvents(c.node)
        p0, q0 = c.current_pose()
        c.drive(constant(p0, q0, stiffness=[600.0] * 3 + [30.0] * 3))
        c.wait_sim(0.3)
        target = p0 + JUMP
        qt = Q.normalize(Q.multiply(Q.quat_from_rotvec([0.0, 0.0, -math.pi / 2]), q0))
        rec.dq_max[:] = 0.0
        rec.tau_max[:] = 0.0
        t0 = c.drive(constant(target, qt, wrench=W_JUMP, stiffness=K_JUMP))
        c.wait_sim(4.0)
        # the poses come on their own best-effort reader, behind /clock on a busy machine:
        # the final error is the one of the pose at t0 + 4 s, not of the last one received
        assert wait_until(lambda: c.poses_since(t0 + 3.99)[0].size > 0, 30.0), \
            f'no pose stamped after t0 + 3.99 s received (newest {c.poses_since(t0)[0][-1:]})'
        t, pos, quat = c.poses_since(t0)
        keep = t <= t0 + 4.0 + 1e-9
        t, pos, quat = t[keep], pos[keep], quat[keep]
        c.wait_sim(0.1)
        assert wait_until(lambda: c.stats is not None, 15.0), 'no controller stats'
        c.wait_sim(2.1)           # a stats message after the jump (stats_period 2 s)
        stats = dict(c.stats)
        ok = np.diff(t) > 1e-4          # (a repeated stamp would divide by ~0)
        speed = (np.linalg.norm(np.diff(pos, axis=0), axis=1)[ok] / np.diff(t)[ok])
        i = int(np.argmax(speed))
        print(f'limits {limits}: peak TCP speed {speed[i]:.3f} m/s at t - t0 = '
              f'{t[1:][ok][i] - t0:.3f} s at {np.round(pos[i], 3).tolist()}; joint speed / limit '
              f'{np.round(rec.dq_max / JOINT_VELOCITY_LIMITS, 2).tolist()}')
        res = {'peak_tcp_speed': float(speed.max()),
               'joint_fraction': rec.dq_max / JOINT_VELOCITY_LIMITS,
               'torque_fraction': rec.tau_max / TORQUE_LIMITS,
               'final_error': float(np.linalg.norm(pos[-1] - target)),
               'final_angle': float(Q.rotation_angle(quat[-1], qt)),
               'nonfinite': rec.nonfinite, 'stats': stats, 'cmd_ok': c.cmd_ok,
               'reflex_events': list(reflex.errors), 'reflex_statuses': reflex.n,
               # (a loaded machine can starve the test's setpoint client: the watchdog
               # then holds the measured pose; logged, throttled)
               'watchdog_warnings': rig.ctl.log_text().count('watchdog: setpoints stale'),
               'sim_reflex_events': (c.sim_stats or {}).get('reflex_events')}
        return res
    finally:
        rig.close()


def test_setpoint_jumps_with_and_without_the_limits():
    on = _jump_run(True)
    off = _jump_run(False)
    rows = [('peak TCP speed [m/s]', 'peak_tcp_speed', '{:.3f}'),
            ('final position error [mm]', 'final_error', '{:.2f}'),
            ('final orientation error [deg]', 'final_angle', '{:.2f}')]
    print(f'\n{"setpoint jump 0.5 m, pi/2, K 1e4, F 200 N":44s} {"limits on":>12s} '
          f'{"limits off":>12s}')
    for label, key, fmt in rows:
        a, b = on[key], off[key]
        if key == 'final_error':
            a, b = a * 1e3, b * 1e3
        if key == 'final_angle':
            a, b = math.degrees(a), math.degrees(b)
        print(f'{label:44s} {fmt.format(a):>12s} {fmt.format(b):>12s}')
    print(f'{"peak joint speed / limit [%]":44s} {100 * on["joint_fraction"].max():12.1f} '
          f'{100 * off["joint_fraction"].max():12.1f}')
    print(f'{"peak torque / limit [%]":44s} {100 * on["torque_fraction"].max():12.1f} '
          f'{100 * off["torque_fraction"].max():12.1f}')
    for key in ('clamped_wrench', 'clamped_stiffness', 'speed_limited_ticks',
                'clipped_pose_ticks', 'joint_limit_ticks', 'saturated_ticks',
                'refused_setpoints', 'commander_refusals', 'reflexes'):
        print(f'{key:44s} {on["stats"].get(key, 0):12d} {off["stats"].get(key, 0):12d}')
    print(f'{"watchdog warnings (controller log)":44s} {on["watchdog_warnings"]:12d} '
          f'{off["watchdog_warnings"]:12d}')
    for name, r in (('on', on), ('off', off)):
        print(f'limits {name}: collision reflex events {len(r["reflex_events"])} '
              f'(sim/stats reflex_events {r["sim_reflex_events"]}) '
              f'{r["reflex_events"][:1]}')
    # the reflex was armed and listened to (its OK status arrived), and never triggered
    assert on['reflex_statuses'] > 0, 'no status on reflex: is the reflex on?'
    assert on['reflex_events'] == [], on['reflex_events']
    assert on['sim_reflex_events'] in (None, 0), on['sim_reflex_events']   # (if yet out)
    assert on['peak_tcp_speed'] <= 0.5
    assert np.all(on['joint_fraction'] <= 0.8), on['joint_fraction']
    assert np.all(on['torque_fraction'] <= 1.0 + 1e-9) and on['nonfinite'] == 0
    assert on['stats']['clamped_wrench'] > 0 and on['stats']['clamped_stiffness'] > 0
    assert on['stats']['speed_limited_ticks'] > 0
    assert on['final_error'] < 2e-3, on['final_error']
    assert on['cmd_ok']
    # the limits matter: without them the same jump is taken much faster
    assert off['peak_tcp_speed'] > 2.0 * on['peak_tcp_speed']
    assert off['stats']['clamped_wrench'] == 0 and off['stats']['clamped_stiffness'] == 0


def _publish_pose(pub, msg, t, pos, quat):
    fill_stamp(msg.header.stamp, t)
    fill_pose_msg(msg, pos, quat)
    pub.publish(msg)


def test_a_second_commander_is_refused_by_name_and_the_first_keeps_control():
    rig = Rig('empty', controller_params={'commander_check_period': 0.1})
    try:
        c = rig.client
        p0, q0 = c.current_pose()
        c.drive(constant(p0, q0))
        c.wait_sim(0.3)
        import rclpy
        other = rclpy.create_node('intruder', context=c.context)
        pub = other.create_publisher(PoseStamped, 'lfd/desired_pose', qos.SETPOINT)
        msg = PoseStamped()
        msg.header.frame_id = 'base'
        try:
            assert wait_until(lambda: (c.stats or {}).get('commander_refusals', 0) > 0, 30.0,
                              ), 'the second publisher was not noticed'
            # while refused: whatever the intruder (and the first) sends is not applied
            for _ in range(50):
                _publish_pose(pub, msg, c.t_sim + 0.05, p0 + [0.1, 0.0, 0.0], q0)
                c.wait_sim(0.01)
            c.wait_sim(0.5)
            p, _ = c.current_pose()
            assert np.linalg.norm(p - p0) < 2e-3, (p - p0, rig.ctl.log_text()[-3000:])
            refused = c.stats.get('refused_setpoint_topics', {})
            assert any('intruder' in n for n in refused.get('pose', [])), refused
            assert 'intruder' in rig.ctl.log_text()
        finally:
            other.destroy_node()
        # the intruder left: the first publisher has control again
        assert wait_until(lambda: not (c.stats or {}).get('refused_setpoint_topics'), 30.0)
        target = p0 + np.array([0.0, 0.05, 0.0])
        c.drive(constant(target, q0))
        c.wait_sim(2.0)
        p, _ = c.current_pose()
        print(f'one commander: refused {c.stats["refused_setpoints"]} setpoints; after the '
              f'intruder left, error to the first commander\'s target '
              f'{np.linalg.norm(p - target) * 1e3:.2f} mm')
        assert np.linalg.norm(p - target) < 2e-3
    finally:
        rig.close()


def test_reflex_holds_the_measured_pose_and_resumes_without_a_jump():
    rig = Rig('empty')
    try:
        c = rig.client
        pub = c.node.create_publisher(DiagnosticStatus, 'reflex', qos.LATCHED)
        p0, q0 = c.current_pose()
        far = p0 + np.array([0.0, 0.2, 0.0])
        c.drive(lambda t: (p0 + min(t / 2.0, 1.0) * (far - p0), q0, None, None))
        c.wait_sim(0.6)
        err = DiagnosticStatus(level=DiagnosticStatus.ERROR, name='reflex',
                               message='test: joint 4 external torque 23.1 Nm > 20 Nm',
                               values=[KeyValue(key='trigger', value='joint_torque')])
        pub.publish(err)
        assert wait_until(lambda: (c.stats or {}).get('reflexes', 0) == 1, 30.0)
        p_hold, _ = c.current_pose()
        c.wait_sim(1.0)                 # the reference runs on; the controller holds
        p_after, _ = c.current_pose()
        drift = np.linalg.norm(p_after - p_hold)
        pub.publish(DiagnosticStatus(level=DiagnosticStatus.OK, name='reflex', message='ok'))
        t_ok = c.t_sim
        c.wait_sim(3.0)
        t, pos, _ = c.poses_since(t_ok)
        speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) / np.diff(t)
        print(f'reflex: drift while held {drift * 1e3:.2f} mm; peak TCP speed after '
              f'recovery {speed.max():.3f} m/s; final error {np.linalg.norm(pos[-1] - far) * 1e3:.2f} mm')
        assert drift < 5e-3
        assert c.stats['reflex_ticks'] > 0
        assert speed.max() <= 0.5          # resumed through the speed limit, no jump
        assert np.linalg.norm(pos[-1] - far) < 2e-3
    finally:
        rig.close()
