"""lfd_controller's safety layer near a person (issue 20): the parameters and the wiring of
:mod:`lfd_ros.core.control.safety` into the node (docs/safety.md).

* wrench and stiffness setpoints are clamped when they arrive (counted);
* each tick the rendered reference is speed-limited and its error to the measured pose
  clipped, into the arrays the law reads (:attr:`ControllerSafety.pos`, ``quat``); the
  joint-limit term is added to the law's torque (then clipped to the torque limits);
* one commander: a slow timer counts the publishers of each setpoint topic; a topic with
  more than ``max_setpoint_publishers`` is refused (the publishers named in a warning);
* the collision reflex of the arm (``reflex``, diagnostic_msgs/DiagnosticStatus, latched):
  while ERROR the reference holds the measured pose, no force integration; on OK it
  resumes from the measured pose.
"""
import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus

from lfd_ros.core.control.safety import (CommanderGuard, JointLimitTerm, ReflexHold,
                                         SpeedLimiter, clamp_stiffness, clamp_wrench,
                                         clip_norm, clip_pose_error)
from lfd_ros.core.limits import JOINT_VELOCITY_LIMITS, Q_LOWER, Q_UPPER
from lfd_ros.ros import qos
from lfd_ros.ros.parameters import ParamSpec

__all__ = ['SAFETY_PARAMS', 'ControllerSafety']

SAFETY_PARAMS = {
    'limits.enabled': ParamSpec(True, 'the safety limits (limits.*, the stiffness clamp '
                                'stiffness_max_*): false = all off (a comparison run)'),
    'limits.max_pose_error': ParamSpec(
        0.1, 'the translation error the spring acts on is clipped to this norm [m] '
        '(direction kept; crisp_controllers error_clip)', 0.0, 10.0),
    'limits.max_orientation_error': ParamSpec(
        0.5, 'the rotation error the spring acts on is clipped to this angle [rad]',
        0.0, 4.0),
    'limits.max_speed': ParamSpec(
        0.3, 'the rendered reference moves at most this fast [m/s] (a far setpoint is '
        'approached); 0 = no limit', 0.0, 10.0),
    'limits.max_angular_speed': ParamSpec(
        1.0, 'the rendered reference rotates at most this fast [rad/s]; 0 = no limit',
        0.0, 100.0),
    'limits.max_acceleration': ParamSpec(
        13.0, "the reference's feed-forward acceleration is clipped to this norm [m/s^2] "
        "(libfranka's Cartesian limit); 0 = no limit", 0.0, 1e3),
    'limits.max_angular_acceleration': ParamSpec(
        25.0, "the same for its angular acceleration [rad/s^2] (libfranka's)", 0.0, 1e4),
    'limits.max_force': ParamSpec(
        60.0, 'desired force setpoints are clipped to this norm [N] (counted)', 0.0, 1e4),
    'limits.max_torque': ParamSpec(
        10.0, 'desired torque setpoints are clipped to this norm [Nm] (counted)', 0.0, 1e3),
    'limits.joint_band': ParamSpec(
        0.1, 'joint position limit repulsion acts within this distance of a limit [rad] '
        '(0 = none)', 0.0, 1.0),
    'limits.joint_repulsion': ParamSpec(
        5.0, 'repulsion torque at a joint position limit [Nm]', 0.0, 87.0),
    'limits.joint_velocity_fraction': ParamSpec(
        0.8, 'joint velocities are braked before this fraction of the joint velocity '
        'limits (damping from 75 % of it)', 0.1, 1.0),
    'limits.joint_velocity_damping': ParamSpec(
        20.0, 'gain of that braking [Nm s/rad] for joints 1-4, scaled by the torque '
        'limit for 5-7 (0 = none)', 0.0, 1000.0),
    'max_setpoint_publishers': ParamSpec(
        1, 'setpoints are applied only while each setpoint topic has at most this many '
        'publishers (0 = any number)', 0, 100),
    'commander_check_period': ParamSpec(
        0.5, 'how often the setpoint topics\' publishers are counted [s] (wall clock)',
        0.05, 10.0),
    'reflex_topic': ParamSpec(
        'reflex', "the arm's collision reflex (diagnostic_msgs/DiagnosticStatus, latched; "
        "'' = not subscribed)"),
}

_KEYS = (('pose', 'desired_pose_topic'), ('wrench', 'desired_wrench_topic'),
         ('stiffness', 'stiffness_topic'), ('frame', 'constraint_frame_topic'))


class ControllerSafety:
    """The safety layer of a :class:`lfd_ros.nodes.controller.ControllerNode` ``node``
    (its parameter getter ``g``)."""

    def __init__(self, node, g):
        self.node = node
        on = self.enabled = bool(g('limits.enabled'))
        inf = math.inf
        self.max_error = ((g('limits.max_pose_error'), g('limits.max_orientation_error'))
                          if on else (inf, inf))
        self.max_wrench = (g('limits.max_force'), g('limits.max_torque')) if on else (inf, inf)
        self.k_max = node.k_max if on else (inf, inf)
        self.limiter = SpeedLimiter(g('limits.max_speed') if on else 0.0,
                                    g('limits.max_angular_speed') if on else 0.0)
        self.max_accel = ((g('limits.max_acceleration'), g('limits.max_angular_acceleration'))
                          if on else (0.0, 0.0))
        self.joints = JointLimitTerm(
            Q_LOWER, Q_UPPER, JOINT_VELOCITY_LIMITS, g('limits.joint_band') if on else 0.0,
            g('limits.joint_repulsion'), g('limits.joint_velocity_fraction'),
            g('limits.joint_velocity_damping') if on else 0.0,
            torque_limits=node.law.torque_limits)
        self.guard = CommanderGuard(g('max_setpoint_publishers'))
        self.reflex = ReflexHold()
        self.pos = np.zeros(3)                       # the desired pose the law reads
        self.quat = np.array([1.0, 0.0, 0.0, 0.0])
        self._tau = np.zeros(len(Q_LOWER))
        self.counts = dict.fromkeys(
            ('clamped_wrench', 'clamped_stiffness', 'clipped_pose_ticks',
             'speed_limited_ticks', 'joint_limit_ticks', 'refused_setpoints',
             'commander_refusals', 'reflexes', 'reflex_ticks'), 0)
        self.topics = {key: g(param) for key, param in _KEYS}
        node.create_timer(g('commander_check_period'), self.check_publishers)
        if g('reflex_topic'):
            node.create_subscription(DiagnosticStatus, g('reflex_topic'), self.on_reflex,
                                     qos.LATCHED)

    # -- setpoints ------------------------------------------------------------------------
    def accepts(self, key):
        """Apply a setpoint of topic ``key`` now? (not while refused or in a reflex)"""
        if self.guard.accepts(key) and not self.reflex.holding:
            return True
        self.counts['refused_setpoints'] += 1
        return False

    def wrench(self, w):
        w, clamped = clamp_wrench(w, *self.max_wrench)
        self.counts['clamped_wrench'] += clamped
        return w

    def stiffness(self, k):
        k, clamped = clamp_stiffness(k, *self.k_max)
        self.counts['clamped_stiffness'] += clamped
        return k

    def check_publishers(self):
        """The slow timer: count each setpoint topic's publishers (named in a warning)."""
        nd = self.node
        seen = {}
        for key, topic in self.topics.items():
            try:
                infos = nd.get_publishers_info_by_topic(topic)
            except Exception:  # noqa: BLE001 - shutting down
                return
            seen[key] = [f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos]
        before = self.guard.n_refusals
        for text in self.guard.update(seen):
            nd.get_logger().warn(f'one commander: {text}')
        self.counts['commander_refusals'] += self.guard.n_refusals - before

    # -- the reflex -----------------------------------------------------------------------
    def on_reflex(self, msg):
        # DiagnosticStatus.level is a byte (b'\x02' = ERROR); WARN / STALE do not hold
        error = msg.level == DiagnosticStatus.ERROR
        if self.node.rt is not None:         # the C tick holds the pose itself
            self.node.rt.command('reflex', [float(error)])
        if self.reflex.on_status(error, msg.message):
            self.counts['reflexes'] += bool(error)
            log = self.node.get_logger()
            if error:
                log.warn(f'collision reflex: {msg.message!r}: holding the measured pose')
            else:
                log.info('collision reflex recovered: resuming from the measured pose')

    # -- the tick -------------------------------------------------------------------------
    def hold(self, m):
        """The reference holds the measured pose (start, watchdog, clock jump, reflex)."""
        self.limiter.reset(m.tcp_position, m.tcp_quaternion)

    def reflex_hold(self, m):
        """Before the reference is sampled: True if the tick holds the measured pose
        because of the reflex (or resumes from it after one)."""
        if self.reflex.holding:
            self.counts['reflex_ticks'] += 1
        elif not self.reflex.take_release():
            return False
        self.node.ref.hold(m.tcp_position, m.tcp_quaternion)
        self.hold(m)
        return True

    def reference(self, m, pos_d, quat_d, twist, accel, dt):
        """The rendered reference into :attr:`pos`, :attr:`quat` (speed-limited, its
        error clipped); ``twist`` / ``accel`` (or None) follow the limited reference."""
        lim = self.limiter
        p, q = lim.step(pos_d, quat_d, dt)
        lt, lr = lim.limited
        limited = lt or lr
        if twist is not None:
            for part, s in ((lt, slice(0, 3)), (lr, slice(3, 6))):
                if part:
                    twist[s] = lim.velocity[s]
                    accel[s] = 0.0
            # the feed-forward of a reference within the speed limit can still be far above
            # it (the spline into a setpoint jump starts slowly, with a huge acceleration)
            (vt, vr), (at, ar) = (lim.max_speed, lim.max_angular_speed), self.max_accel
            limited |= clip_norm(twist[:3], vt) | clip_norm(twist[3:], vr)
            limited |= clip_norm(accel[:3], at) | clip_norm(accel[3:], ar)
        if limited:
            self.counts['speed_limited_ticks'] += 1
        ct, cr = clip_pose_error(m.tcp_position, m.tcp_quaternion, p, q, *self.max_error,
                                 self.pos, self.quat)
        self.counts['clipped_pose_ticks'] += ct or cr

    def torque(self, q, dq, tau, torque_limits):
        """The law's torque plus the joint-limit term (clipped to the torque limits)."""
        jt = self.joints.torque(q, dq)
        if not self.joints.enabled or not self.joints.n_active:
            return tau
        self.counts['joint_limit_ticks'] += 1
        np.add(tau, jt, out=self._tau)
        return np.clip(self._tau, -torque_limits, torque_limits, out=self._tau)
