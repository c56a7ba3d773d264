"""lfd_controller: the 1 kHz hybrid force / variable-impedance torque controller node.

Wires :mod:`lfd_ros.core.control` to topics: once per ``/joint_states`` message (in
lockstep this advances the loop) it updates the robot model (Pinocchio), samples the
reference (:class:`~lfd_ros.core.control.reference.Reference`), applies the safety layer
(:mod:`lfd_ros.nodes.controller_safety`), runs the law and publishes the torques; lockstep
waits: :class:`~lfd_ros.core.control.lockstep.LockstepSync`. Design: docs/controller.md,
docs/safety.md; parameters: :mod:`lfd_ros.nodes.controller_params`. Relative names.

Subscribes ``joint_states`` (read by name: ``joint_names``), ``ft_sensor/wrench`` (the
wrench the tool exerts on the environment; only while S has a force axis),
``lfd/desired_pose``, ``lfd/desired_wrench``, ``lfd/stiffness`` (6 or 36 values),
``lfd/constraint_frame`` (R_c, base-from-constraint frame, in which S acts); setpoints in
base axes, frame_id 'base' or ''; malformed ones are counted and dropped. Publishes
``franka/effort_command`` (7 torques [Nm], ``joint_names`` order) and
``lfd/controller/stats`` (JSON, latched). Topics: the ``*_topic`` parameters. Time base:
the ``/joint_states`` stamps (simulated or robot time) [s].
"""
import time

import numpy as np
from rclpy.node import Node
from geometry_msgs.msg import PoseStamped, QuaternionStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from rclpy.serialization import serialize_message

from lfd_ros.ros import qos
from lfd_ros.ros.cdr import MessageWriter
from lfd_ros.ros.joint_input import JointStateInput, stamp_of
from lfd_ros.core.control.config import LawConfig
from lfd_ros.core.control.law import LowPassFilter, stiffness_matrix
from lfd_ros.core.control.lockstep import LockstepSync
from lfd_ros.core.control.reference import Reference
from lfd_ros.core.control.setpoints import LatestBefore
from lfd_ros.core.timing import TickStats
from lfd_ros.nodes import controller_rt
from lfd_ros.nodes.controller_stats import ControllerStats
from lfd_ros.nodes.controller_safety import ControllerSafety
from lfd_ros.nodes.controller_params import (NODE, PARAMS, PARAMS_SOURCE, RUNTIME_PARAMS,
                                             build_law, nullspace_posture, set_parameters,
                                             task_tool_selection)
from lfd_ros.ros.realtime import RealtimeSettings, enter_realtime
from lfd_ros.ros.conversions import (float_array_from_msg, pose_from_msg,
                                     quaternion_from_msg, quaternion_from_ros_list,
                                     stamp_to_sec, wrench_from_msg)
from lfd_ros.ros.node import run_node, spin_until
from lfd_ros.ros.parameters import declare_parameters

__all__ = ['ControllerNode', 'main', 'PARAMS', 'RUNTIME_PARAMS', 'PARAMS_SOURCE']


class ControllerNode(Node):
    """The ``controller`` node (executable ``lfd_controller``)."""

    def __init__(self, **kwargs):
        super().__init__(NODE, **kwargs)
        self.params = declare_parameters(self, PARAMS)
        g = self._p
        # -- task: tool and selection matrix ------------------------------------------
        task = self.task = g('task')
        self.tool, selection = task_tool_selection(task, g('tool'), g('selection'))
        from lfd_ros.core import robot_model as rm   # Pinocchio: node-side only
        self.rm = rm
        self.model = rm.RobotModel(self.tool)
        self.joint_names = list(g('joint_names'))
        if len(set(self.joint_names)) != len(rm.JOINT_NAMES):
            raise ValueError(f'controller: parameter joint_names: {self.joint_names}: '
                             f'expected {len(rm.JOINT_NAMES)} distinct names')
        n = len(self.joint_names)
        self.dt_nominal = g('period')
        self.k_max = (g('stiffness_max_translational'), g('stiffness_max_rotational'))
        self.posture = g('nullspace_posture')
        self.law_config = LawConfig.from_params(self.params)
        self.frame_default = self._frame_param(g('constraint_frame'))
        self.law = build_law(self.law_config, selection,
                             nullspace_posture(self.posture, task, n), self.frame_default)
        self.k_default = self.law.k_initial.copy()
        self.timeout = g('watchdog_timeout')
        self.ref = Reference(self.k_default, self.law.frame,
                             arrival=g('interpolation.timing') == 'arrival',
                             arrival_ramp=g('interpolation.arrival_ramp'),
                             max_extrapolation=g('interpolation.max_extrapolation'),
                             max_gap=g('interpolation.max_gap'),
                             stamp_tolerance=g('interpolation.stamp_tolerance'),
                             timeout=self.timeout, frame_default=self.frame_default)
        self._twist = np.zeros(6)
        self._accel = np.zeros(6)
        self._accel_filter = LowPassFilter(6, g('feedforward_filter_cutoff'))
        self._use_twist = (self.law.reference_velocity_damping
                           or self.law.acceleration_feedforward
                           or self.law.fric_sign in ('reference', 'blend'))
        # -- state --------------------------------------------------------------------
        self.t_now = None            # controller clock [s] (latest joint-state stamp)
        self.joints = JointStateInput(self.joint_names, g('joint_state_topic'))
        self.q, self.dq = self.joints.q, self.joints.dq
        self.wrench_meas = np.zeros(6)
        # the F/T sample of a tick is chosen by stamp (the previous step's in lockstep),
        # not by which of the two topics' messages happened to arrive first
        self.ft = LatestBefore(6, min_age=0.5 * self.dt_nominal,
                               stamp_tolerance=g('interpolation.stamp_tolerance'))
        self.sync = LockstepSync(self._tick, self.dt_nominal, g('ft_sync_timeout'),
                                 g('setpoint_sync_timeout'), self.ft, self.ref.pose_watch,
                                 arrival=self.ref.arrival)
        self._last_warn = {}
        self.safety = sf = ControllerSafety(self, g)   # limits, one commander, reflex hold
        m, r = self.model, self.ref
        self._bound = self.law.bind(
            self.q, self.dq, m.jacobian, m.mass_matrix, m.nonlinear, m.gravity, m.tcp_position,
            m.tcp_quaternion, sf.pos, sf.quat, r.wrench.value, r.k.value,
            self.wrench_meas, self._twist, self._accel_filter.y)
        self.counts = dict.fromkeys(
            ('rejected_pose', 'rejected_wrench', 'rejected_stiffness', 'rejected_ft',
             'rejected_joint_state', 'rejected_frame', 'saturated_ticks', 'nonfinite_ticks',
             'tank_scaled_ticks', 'clock_jumps', 'repeated_states', 'stale_ft_ticks'), 0)
        self.stats = TickStats(g('stats_capacity'), self.dt_nominal)
        self.rt_settings = RealtimeSettings.from_params(self.params)
        self.rt_grant = None
        self.reporter = ControllerStats(self)
        # the C tick thread (takes the states, publishes the torques), or None: the Python tick
        self.rt = controller_rt.backend(self, g('tick_backend'))
        # -- ROS I/O ------------------------------------------------------------------
        self.pub_stats = self.create_publisher(String, 'lfd/controller/stats', qos.LATCHED)
        self.joint_state_topic = self.resolve_topic_name(g('joint_state_topic'))
        self.joints.topic = self.joint_state_topic        # named in its errors
        if self.rt is None:
            # the serialized command, refilled per tick (lfd_ros.ros.cdr)
            self._cmd_writer = MessageWriter.float64_array(Float64MultiArray, n,
                                                           serialize_message)
            self.pub_cmd = self.create_publisher(
                Float64MultiArray, g('command_topic'),
                qos.COMMAND if g('command_reliability') == 'reliable' else qos.COMMAND_LATEST)
            # raw: the tick reads the serialized state itself (lfd_ros.ros.cdr: rclpy's
            # message conversion would cost a sizeable part of the tick)
            self.create_subscription(JointState, g('joint_state_topic'), self.on_joint_state,
                                     qos.STATE, raw=True)
        # the F/T wrench is only needed on force-controlled axes: without any, the 1 kHz
        # subscription (half of the node's callbacks) is not created
        self._ft_sub = None
        self._ensure_ft_subscription()
        # SETPOINT (reliable) also matches crisp-style reliable depth-1 publishers
        self.create_subscription(PoseStamped, g('desired_pose_topic'), self.on_desired_pose,
                                 qos.SETPOINT)
        self.create_subscription(WrenchStamped, g('desired_wrench_topic'),
                                 self.on_desired_wrench, qos.SETPOINT)
        self.create_subscription(Float64MultiArray, g('stiffness_topic'), self.on_stiffness,
                                 qos.SETPOINT)
        self.create_subscription(QuaternionStamped, g('constraint_frame_topic'),
                                 self.on_constraint_frame, qos.SETPOINT)
        self.create_timer(g('stats_period'), self.report)
        self.add_on_set_parameters_callback(lambda params: set_parameters(self, params))
        self.get_logger().info(
            f'controller: tool={self.tool} task={task or "-"} S={self.law.s.tolist()} '
            f'constraint frame (w, x, y, z)={np.round(self.law.frame, 6).tolist()} '
            f'force kp={self.law.force_pi.kp.tolist()} ki={self.law.force_pi.ki.tolist()} '
            f'watchdog={self.timeout}s timing={g("interpolation.timing")} joints '
            f'{self.joint_names[0]}..{self.joint_names[-1]} on {self.joint_state_topic}, '
            f'commands on {self.resolve_topic_name(g("command_topic"))}, tick '
            f'{"C thread" if self.rt else "Python"}')

    # -- parameters ---------------------------------------------------------------------
    def _p(self, name):
        return self.params[name]

    build_law = staticmethod(build_law)

    def _frame_param(self, values):
        """The ``constraint_frame`` parameter (x, y, z, w, or [] = identity) as (w, x, y, z)."""
        if len(values) == 0:
            return np.array([1.0, 0.0, 0.0, 0.0])
        try:
            return quaternion_from_ros_list(values, 'parameter constraint_frame',
                                            warn=self.get_logger().warn)
        except ValueError as exc:
            raise ValueError(f'controller: {exc}') from None

    def _ensure_ft_subscription(self):
        if self._ft_sub is None and np.any(self.law.s):
            self._ft_sub = True if self.rt else self.create_subscription(   # (C: its own)
                WrenchStamped, 'ft_sensor/wrench', self.on_ft, qos.STAMPED_SAMPLES)
            self.sync.ft_stream = True

    # -- inputs ---------------------------------------------------------------------------
    def _reject(self, key, exc):
        """Count and log a rejected message (at most one line per second and kind)."""
        self.counts[key] += 1
        now = time.monotonic()
        if now - self._last_warn.get(key, -1e9) >= 1.0:
            self._last_warn[key] = now
            self.get_logger().warn(f'{key.replace("_", " ")}: {exc} '
                                   f'({self.counts[key]} so far)')

    def _started(self):
        """Setpoints are taken: after the first robot state (nothing to refer to before)."""
        return self.t_now is not None if self.rt is None else self.rt.ctl.started

    def _setpoint(self, msg, parse, rejected):
        """``parse(msg)`` of a setpoint (base axes), or None: before the first robot state,
        or malformed (counted under ``rejected``, logged, dropped)."""
        if not self._started():
            return None
        try:
            fid = msg.header.frame_id
            if fid not in ('', 'base'):
                raise ValueError(f"frame_id {fid!r}, expected 'base'")
            return parse(msg)
        except ValueError as exc:
            self._reject(rejected, exc)
            return None

    def _push(self, key, stamp, value):
        """An accepted setpoint (stamp [s]) into the C tick's reference or the Python one
        (a pose: (position, quaternion))."""
        if self.rt is not None:            # (the C tick logs the start of the setpoints)
            self.rt.push(key, stamp, value, time.monotonic())
        elif key == 'pose':
            if self.ref.push_pose(stamp, value[0], value[1], self.t_now):
                self.get_logger().info(f'setpoints active at t = {self.t_now:.3f} s')
            self.sync.on_pose_setpoint(stamp)
        elif key == 'wrench':
            self.ref.push_wrench(stamp, value, self.t_now)
        elif key == 'frame':
            self.ref.push_frame(stamp, value, self.t_now)
        else:
            self.ref.push_stiffness(value, self.t_now)

    def on_desired_pose(self, msg):
        pose = self._setpoint(msg, pose_from_msg, 'rejected_pose')
        if pose is not None and self.safety.accepts('pose'):
            self._push('pose', stamp_to_sec(msg.header.stamp), pose)

    def on_desired_wrench(self, msg):
        w = self._setpoint(msg, wrench_from_msg, 'rejected_wrench')
        if w is not None and self.safety.accepts('wrench'):
            self._push('wrench', stamp_to_sec(msg.header.stamp), self.safety.wrench(w))

    def on_constraint_frame(self, msg):
        quat = self._setpoint(msg, quaternion_from_msg, 'rejected_frame')
        if quat is not None and self.safety.accepts('frame'):
            self._push('frame', stamp_to_sec(msg.header.stamp), quat)

    def on_stiffness(self, msg):
        if not self._started() or not self.safety.accepts('stiffness'):
            return
        try:   # above stiffness_max_*: clamped (by eigenvalue), not rejected
            k = stiffness_matrix(float_array_from_msg(msg, (6, 36)))
        except ValueError as exc:
            self._reject('rejected_stiffness', exc)
            return
        self._push('stiffness', 0.0, self.safety.stiffness(k))

    def on_ft(self, msg):
        try:
            w = wrench_from_msg(msg)
        except ValueError as exc:
            self._reject('rejected_ft', exc)
            return
        self.ft.push(stamp_to_sec(msg.header.stamp), w)
        self.sync.resume('ft')

    # -- the 1 kHz tick ---------------------------------------------------------------
    def on_joint_state(self, msg):
        """A joint state: the tick (:meth:`_tick`), unless the lockstep sync
        (``ft_sync_timeout``, ``setpoint_sync_timeout``) defers it until the F/T reading
        of the previous step or the next setpoint comes."""
        self.sync.on_state(msg, stamp_of(msg))

    def _tick(self, msg):
        """The tick: one torque command per /joint_states message (serialized bytes from
        the raw subscription, or a JointState)."""
        t0 = time.perf_counter()
        try:
            t = self.joints.read(msg)
        except ValueError as exc:
            self._reject('rejected_joint_state', exc)
            if self.sync.started:                     # keep lockstep going: hold the torque
                self._publish(self.law.tau_prev, t0)  # (before the first valid state there
            return                                    # is none; the sim holds by itself)
        if t <= 0.0 and self.t_now is not None:   # unstamped states (a simulation's very
            t = time.monotonic()                  # first state is stamped 0: kept)
        if t == self.t_now and self.sync.started:  # the same state again (the lockstep sim
            self.counts['repeated_states'] += 1   # re-sends it when no command came): the
            self._publish(self.law.tau_prev, t0)  # same command, the law's state untouched
            return
        jumped = self.t_now is not None and t < self.t_now - 0.5 * self.timeout
        if jumped:                                 # a simulation reset: drop the setpoints
            self.t_now = None                      # (the torque rate limit stays in force)
            self.ref.reset_frame(self.frame_default)
            self.sync.clock_jumped()
        dt = self.dt_nominal if self.t_now is None else t - self.t_now
        dt = min(max(dt, 0.2 * self.dt_nominal), 5.0 * self.dt_nominal)
        self.t_now = t
        m, law, sf = self.model, self.law, self.safety
        m.update(self.q, self.dq)
        if not self.sync.started:
            self._start(m)
        elif jumped:
            self.counts['clock_jumps'] += 1
            self._hold_measured(m)
            self.get_logger().warn(f'clock jumped back to t = {t:.3f} s: setpoints dropped, '
                                   'holding the measured pose')
        if self.safety.reflex_hold(m):             # the arm's reflex: hold the measured pose
            law.force_pi.reset()
        stale = self.ref.expire(t, m.tcp_position, m.tcp_quaternion)
        if stale is not None:                      # the watchdog: the measured pose is held
            self.safety.hold(m)
            self._accel_filter.reset()
            law.force_pi.reset()
            self.get_logger().warn(f'watchdog: setpoints stale: t = {t:.3f} s is {stale:.3f} s '
                                   f'past the newest one (> {self.timeout} s); holding the '
                                   f'measured pose {np.round(m.tcp_position, 4).tolist()}')
        wm = self.ft.get(t)
        if wm is not None:
            self.wrench_meas[:] = wm
            if self.ft.last_stamp is not None and \
                    self.ft.last_stamp < t - 1.5 * self.dt_nominal:
                self.counts['stale_ft_ticks'] += 1      # older than the previous step's
        use_twist = self._use_twist
        pos_d, quat_d, wrench_d, k_d = self.ref.sample(
            t, self._twist if use_twist else None, self._accel if use_twist else None)
        self.safety.reference(m, pos_d, quat_d, self._twist if use_twist else None,
                              self._accel, dt)    # speed limit, error clip -> safety.pos
        twist_d = accel_d = None
        if use_twist:
            twist_d, accel_d = self._twist, self._accel_filter.update(self._accel, dt)
        if self._bound:     # the same arrays, bound once (lfd_ros.core.control._fastlaw.Workspace)
            tau = law.compute_bound(dt, use_twist, use_twist)
        else:
            tau = law.compute(self.q, self.dq, m.jacobian, m.mass_matrix, m.nonlinear,
                              m.gravity, m.tcp_position, m.tcp_quaternion, sf.pos, sf.quat,
                              wrench_d, k_d, self.wrench_meas, dt, twist_d, accel_d)
        last = law.last
        if last.saturated:
            self.counts['saturated_ticks'] += 1
        if last.nonfinite:
            self.counts['nonfinite_ticks'] += 1
            self.get_logger().error('non-finite torque: fell back to gravity compensation',
                                    throttle_duration_sec=1.0)
        if last.tank_fraction < 1.0 or last.frame_scale < 1.0:
            self.counts['tank_scaled_ticks'] += 1
        self._publish(sf.torque(self.q, self.dq, tau, law.torque_limits), t0)

    def _publish(self, tau, t0):
        self.pub_cmd.publish(self._cmd_writer.write(tau))
        t1 = time.perf_counter()
        self.stats.add(t1 - t0, t1)

    def _start(self, m):
        """First joint state: hold the measured pose, start the rate limiter at gravity."""
        self.sync.started = True
        self._hold_measured(m)
        if self.posture == 'initial':
            self.law.q_null[:] = self.q
        self.law.reset(tau_init=m.gravity)
        self.get_logger().info(f'first joint state: holding pose {np.round(m.tcp_position, 4)}')

    def _hold_measured(self, m):
        """Drop the pose / wrench setpoints: hold the measured pose, zero wrench."""
        self.ref.hold(m.tcp_position, m.tcp_quaternion)
        self.safety.hold(m)
        self._accel_filter.reset()

    # -- the tick thread ----------------------------------------------------------------
    def run(self, executor, should_stop):
        """Spin on this thread, which runs the tick (or starts the C tick thread): real-time
        settings first, to the thread that ticks."""
        if self.rt is not None:
            self.rt.ctl.start()
        self.rt_grant = enter_realtime(self, executor, self.rt_settings,
                                       'lfd_controller tick thread',
                                       tid=self.rt.ctl.tid if self.rt else 0)
        log = self.get_logger()
        log.info(f'control law backend: {self.law.backend}'
                 f'{", C tick thread on rcl" if self.rt else ""}')
        if self.law.backend != 'c':
            log.warn('control law: the compiled backend lfd_ros.core.control._fastlaw is not built '
                     '(reinstall lfd_ros with a C compiler); the numpy law is many times '
                     'slower per tick')
        spin_until(executor, should_stop)

    def on_exit(self):   # at shutdown (lfd_ros.ros.node): the final statistics
        self.report(final=True)
        if self.rt is not None:          # its rcl entities go before the node
            self.rt.close()

    # -- statistics (lfd_ros.nodes.controller_stats) -----------------------------------
    def stats_dict(self, since_mark=False):
        return self.reporter.as_dict(since_mark)

    def report(self, final=False):
        self.reporter.report(final)


def main(args=None):
    run_node(ControllerNode, args, name=NODE)


if __name__ == '__main__':
    main()
