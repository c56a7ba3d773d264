"""lfd_controller: the 1 kHz hybrid force / variable-impedance torque controller node.

Thin node around :mod:`lfd_ros.core.control.law`: it turns messages into arrays, runs the
robot model (Pinocchio, :mod:`lfd_ros.core.robot_model`, the same model the simulation is
built from) and the law once per ``/joint_states`` message (event-driven: in the
simulation's lockstep mode this is what advances the loop), and publishes the torques.

Topics and services are relative names, resolved in the node's namespace (shown here for
the root namespace: ``--ros-args -r __ns:=/arm1`` moves them all under ``/arm1``).

Subscribes
    ``/joint_states`` (sensor_msgs/JointState, read by joint *name*: the ``joint_names``,
    default ``robot_model.JOINT_NAMES``; a state without one of them is rejected;
    topic ``joint_state_topic``),
    ``/ft_sensor/wrench`` (measured wrench the tool exerts on the environment; only
    while S has a force-controlled axis),
    ``/lfd/desired_pose``, ``/lfd/desired_wrench``, ``/lfd/stiffness`` (topics
    ``desired_pose_topic``, ``desired_wrench_topic``, ``stiffness_topic``: a params file
    cannot remap, so a profile sets these, e.g. to crisp's ``target_pose``,
    ``target_wrench``, ``target_stiffness``),
    ``/lfd/constraint_frame`` (geometry_msgs/QuaternionStamped, frame_id 'base' or '':
    the rotation base-from-constraint-frame R_c in which the selection matrix S acts,
    ``S_base = R6 S R6^T``, R6 = blockdiag(R_c, R_c); topic ``constraint_frame_topic``;
    without it the parameter ``constraint_frame``, default identity = base axes). Pose,
    wrench and stiffness setpoints stay in base axes whatever the frame.
Publishes
    ``/franka/effort_command`` (std_msgs/Float64MultiArray, 7 torques [Nm], in
    ``joint_names`` order; topic ``command_topic``), ``/lfd/controller/stats``
    (std_msgs/String, JSON, latched; timing and counters, also logged every
    ``stats_period`` s and at exit).

Time base: the stamp of the latest ``/joint_states`` (simulated time in the sim, robot
time on a real arm); setpoint arrival times, the interpolation and the watchdog use it.

Reference handling: pose and wrench setpoints are rendered *by their header stamps* on
that time base (:class:`lfd_ros.core.control.setpoints.SetpointTrack`): linear / slerp between the two
setpoints around the current time, the last segment extrapolated for at most
``interpolation.max_extrapolation`` s past the newest stamp, then held. What the arm is
asked to do is then a function of the stamps, not of the arrival times (a lockstep run is
repeatable whatever the load); ``lfd_playback`` stamps its setpoints ``lookahead`` s
ahead so that the setpoints around "now" have arrived. Unstamped setpoints (stamp 0) and
stamps more than ``interpolation.stamp_tolerance`` s off the controller clock are placed
at their arrival time (counted). ``/lfd/stiffness`` has no header: each one is placed at
the stamp of the newest pose setpoint (the one published just before it). Pose setpoints
that arrive after their stamp are counted (``late_setpoints``: the publisher's
look-ahead is too short for the transport). Constraint frames are rendered by stamp like
the pose (slerp between stamps, extrapolated and held alike; late ones counted in
``late_frames``); when their stream runs out (``watchdog_timeout`` past the newest) the
frame rendered then is held (``frame_timeouts``), on a clock jump the ``constraint_frame``
parameter's. The F/T wrench of a tick is the newest one
stamped at least half a period before it (the previous step's in lockstep), so that it
does not depend on which topic's message arrived first. The reference twist and
acceleration of the tracking form of (24) (``reference_velocity_damping``,
``acceleration_feedforward``) are the derivatives of the rendered pose (the
acceleration low-pass filtered at ``feedforward_filter_cutoff``), zero while holding.
If the clock passes the newest pose setpoint -- its stamp, or its arrival if that is
later -- by more than ``watchdog_timeout`` s, the controller latches the *measured* pose
at that moment and holds it with zero desired wrench (on the force-controlled axes the
arm then exerts no force: damping only) until setpoints resume; likewise the desired
wrench drops to zero when its stream runs out. Keyed on the stamps, a publisher stall
shorter than its look-ahead plus the timeout is bridged (``lfd_playback`` re-sends what
it missed when it catches up), where a watchdog keyed on the arrival times would let go
of the pen on the whiteboard whenever a loaded machine delays the playback node (README,
drawing task). A clock that jumps back (a simulation reset) drops all setpoints and holds
the measured pose. Malformed setpoints are logged, counted and dropped; they never reach
the law.

The current constraint frame (x, y, z, w) is in the statistics (``constraint_frame``).

With ``interpolation.timing: arrival`` the header stamps are ignored, as
crisp_controllers ignores them (for a publisher that does not stamp ahead: ``lfd_playback``
with ``output: crisp``): each setpoint -- pose, wrench, stiffness alike -- is placed at
its arrival on the controller clock plus ``interpolation.arrival_ramp``, so the
reference ramps from what it rendered when the setpoint arrived to the setpoint over
that time (0: a step on arrival, as crisp; one publisher period: a linear interpolation
delayed by one period, which keeps a reference velocity for the tracking terms), with no
extrapolation past the newest. Setpoints arriving in pairs or bursts are spread one ramp
apart (at most two ramps after their arrival: a small jitter buffer, so a publisher that
got the CPU late does not turn the ramp into steps). The watchdog then runs on the
arrival times.
"""
import json
import math
import struct
import time

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from geometry_msgs.msg import PoseStamped, QuaternionStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from rclpy.serialization import deserialize_message, serialize_message

from lfd_ros.ros import qos
from lfd_ros.ros.cdr import JointStateReader, LayoutMismatch, MessageWriter
from lfd_ros.core.config import param_specs
from lfd_ros.core.control.config import LawConfig
from lfd_ros.core.control.law import (HybridForceImpedanceLaw, LowPassFilter, selection_matrix,
                                      stiffness_matrix)
from lfd_ros.core.control.setpoints import DROPPED, RESTAMPED, LatestBefore, SetpointTrack
from lfd_ros.core.timing import TickStats
from lfd_ros.ros.realtime import RealtimeSettings, collect_young, enter_realtime
from lfd_ros.ros.conversions import (float_array_from_msg, pose_from_msg,
                                     quaternion_from_msg, quaternion_from_ros_list,
                                     stamp_to_sec, wrench_from_msg)
from lfd_ros.ros.node import run_node, spin_until
from lfd_ros.ros.parameters import ParamSpec, declare_parameters

__all__ = ['ControllerNode', 'main', 'PARAMS', 'RUNTIME_PARAMS']

NODE = 'controller'
# the simulated arm's joints, robot_model.JOINT_NAMES (robot_model imports Pinocchio, which
# this module imports only inside the node; test/test_crisp.py checks the two agree)
_JOINT_NAMES = tuple(f'panda_joint{i}' for i in range(1, 8))

PARAMS = {
    'task': ParamSpec('', "registered task (lfd_ros.tasks): its tool and selection matrix S "
                      "are used unless tool / selection are given; '' = none"),
    'tool': ParamSpec('', "tool on the flange (robot_model.TOOLS: none, pen, watering_can); "
                      "'' = the task's (or none)"),
    'selection': ParamSpec([], 'S flags (x, y, z, rx, ry, rz), 1 = force-controlled axis; '
                           "[] = the task's (or all 0)", 0, 1, type='integer_array',
                           size=(0, 6)),
    'constraint_frame': ParamSpec(
        [], 'constraint frame of S: rotation base-from-constraint-frame R_c as a quaternion '
        '(x, y, z, w); S selects axes of this frame (S_base = R6 S R6^T); pose, wrench and '
        "stiffness setpoints stay in base axes; [] = identity (base axes); the frame "
        'topic, while it streams, overrides it', -1.0, 1.0, type='double_array',
        size=(0, 4)),
    'period': ParamSpec(0.001, 'nominal control period [s]: the law runs once per '
                        '/joint_states message; this is only the reference of the jitter / '
                        'missed-cycle statistics', 1e-4, 0.01),
    # the control law's settings (LawConfig: field defaults and descriptions)
    **param_specs(LawConfig),
    'stiffness_max_translational': ParamSpec(
        3000.0, 'stiffness setpoints with a larger translational diagonal entry are '
        'rejected [N/m]', 0.0, 1e5),
    'stiffness_max_rotational': ParamSpec(
        300.0, 'stiffness setpoints with a larger rotational diagonal entry are rejected '
        '[Nm/rad]', 0.0, 1e4),
    'nullspace_posture': ParamSpec(
        'initial', "posture of the null-space term: 'initial' (the first joint state) or "
        "'home' (lfd_ros.tasks.HOME_Q of the task)", choices=('initial', 'home')),
    'feedforward_filter_cutoff': ParamSpec(
        10.0, 'low-pass cut-off of the reference acceleration estimate A_d [Hz] '
        '(0 = none)', 0.0, 1000.0),
    'watchdog_timeout': ParamSpec(
        0.1, 'the clock this far past the newest pose setpoint (its stamp, or its arrival '
        'if later) -> hold the measured pose with zero desired wrench [s]', 0.005, 10.0),
    'interpolation.timing': ParamSpec(
        'stamp', 'stamp: render setpoints at their header stamps; arrival: at their '
        'arrival (+ arrival_ramp), headers ignored, as crisp_controllers does',
        choices=('stamp', 'arrival')),
    'interpolation.arrival_ramp': ParamSpec(
        0.01, 'arrival timing: a setpoint is reached this long after it arrives, on a '
        "ramp from the reference then [s] (0 = a step; best: the publisher's period)",
        0.0, 1.0),
    'interpolation.max_extrapolation': ParamSpec(
        0.02, 'setpoints are rendered by stamp (linear / slerp); past the newest stamp, '
        'extrapolate at most this long, then hold [s]', 0.0, 1.0),
    'interpolation.max_gap': ParamSpec(
        0.1, 'setpoints further apart than this are a step, not a ramp [s]', 1e-3, 10.0),
    'interpolation.stamp_tolerance': ParamSpec(
        1.0, 'stamps further than this from the controller clock are replaced by the '
        'arrival time [s]', 1e-3, 1e6),
    'joint_names': ParamSpec(list(_JOINT_NAMES), 'joints read by name from the joint '
                             "states, in the robot model's order (the torques are "
                             "published in this order); franka_ros2: fr3_joint1..7",
                             size=len(_JOINT_NAMES)),
    'joint_state_topic': ParamSpec('joint_states', 'joint states (sensor_msgs/JointState) '
                                   'that drive the tick; franka_ros2: franka/joint_states'),
    'command_topic': ParamSpec('franka/effort_command', 'joint torques '
                               '(std_msgs/Float64MultiArray; franka_ros2: a '
                               "JointGroupEffortController's <controller_name>/commands)"),
    'command_reliability': ParamSpec('reliable', 'QoS reliability of the command: '
                                     "reliable (what a ros2_control controller's and the "
                                     "lockstep sim's subscriptions need) or best_effort (the "
                                     'realtime sim takes the newest command anyway; a '
                                     'cheaper write on the 1 kHz path)',
                                     choices=('reliable', 'best_effort')),
    'desired_pose_topic': ParamSpec('lfd/desired_pose', 'pose setpoints '
                                    '(geometry_msgs/PoseStamped)'),
    'desired_wrench_topic': ParamSpec('lfd/desired_wrench', 'wrench setpoints '
                                      '(geometry_msgs/WrenchStamped)'),
    'stiffness_topic': ParamSpec('lfd/stiffness', 'stiffness setpoints '
                                 '(std_msgs/Float64MultiArray, 6 or 36 values)'),
    'constraint_frame_topic': ParamSpec(
        'lfd/constraint_frame', 'constraint frame setpoints (geometry_msgs/QuaternionStamped: '
        'R_c, base-from-constraint frame, stamped like the pose setpoints)'),
    'stats_period': ParamSpec(5.0, 'log and publish statistics (lfd/controller/stats) '
                              'every ... [s] (wall time)', 0.1, 3600.0),
    'stats_capacity': ParamSpec(600000, 'ticks kept for the timing statistics',
                                1000, 10_000_000),
    'stats_file': ParamSpec('', "write the final statistics as JSON to this path at exit "
                            "('' = no)"),
    # real-time settings of the tick thread, named as ros2_control's controller manager
    # names them (a refused one gives a warning and the node runs on; README "Real-time")
    'thread_priority': ParamSpec(50, 'SCHED_FIFO priority of the thread that runs the tick '
                                 '(and of the middleware threads that deliver its '
                                 'messages); 0 = normal scheduling', 0, 99),
    'cpu_affinity': ParamSpec([], 'CPUs of the tick thread; [] = any', 0,
                              type='integer_array'),
    'lock_memory': ParamSpec(True, 'mlockall the process (no page faults in the tick)'),
    'ft_sync_timeout': ParamSpec(
        0.0, 'lockstep with an asynchronous F/T path (lfd_robot_adapter between the sim and '
        'the controller): a tick whose F/T stream runs one reading behind waits for the '
        'reading of the previous step, at most this long [s, wall time]; 0 = never waits '
        '(realtime, a real arm)', 0.0, 1.0),
    'setpoint_sync_timeout': ParamSpec(
        0.0, 'lockstep: a tick whose time is past the newest stamped pose setpoint (the '
        'playback fell behind the simulated clock, which runs as fast as the pair can step) '
        'waits for the next setpoint, at most this long [s, wall time]; after a timeout it '
        'waits again only once a new setpoint came (an ended stream is not waited for); '
        '0 = never waits (realtime, a real arm); with interpolation.timing arrival the '
        'stamps of a publisher that stamps its send time (crisp) say when a setpoint is due',
        0.0, 1.0),
    'overrun_warning_fraction': ParamSpec(
        0.01, 'warn (once per stats_period) when more than this fraction of the periods '
        'of the last stats_period were missed (> 1.5 period)', 0.0, 1.0),
}
PARAMS_SOURCE = ('lfd_ros.nodes.controller.PARAMS; the control law\'s from '
                 'lfd_ros.core.control.config.LawConfig')
#: Parameters that may be changed while the node runs (the others need a restart).
RUNTIME_PARAMS = ('selection', 'force_feedback.kp', 'force_feedback.ki', 'watchdog_timeout',
                  'constraint_frame')


def _stamp_of(msg):
    """[s] of a JointState's header stamp: serialized bytes (the stamp right after the
    CDR encapsulation header) or a message."""
    if isinstance(msg, bytes):
        sec, nsec = struct.unpack_from('<iI', msg, 4)
        return sec + 1e-9 * nsec
    return stamp_to_sec(msg.header.stamp)


class ControllerNode(Node):
    """The ``controller`` node (executable ``lfd_controller``)."""

    def __init__(self, **kwargs):
        super().__init__(NODE, **kwargs)
        self.p = declare_parameters(self, PARAMS)
        g = self._p
        # -- task: tool and selection matrix ------------------------------------------
        task = g('task')
        tool, selection = g('tool'), list(g('selection'))
        if task:
            from lfd_ros.tasks import get_task
            try:
                entry = get_task(task)
            except ValueError as exc:
                raise ValueError(f'controller: parameter task: {exc}') from None
            tool = tool or entry.tool
            selection = selection or list(entry.selection)
        selection = selection or [0] * 6
        self.task = task
        self.tool = tool or 'none'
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
        self.law_config = LawConfig.from_params(self.p)
        self.frame_default = self._frame_param(g('constraint_frame'))
        self.law = self.build_law(self.law_config, selection, self._home_posture(),
                                  self.frame_default)
        self.k_default = self.law.k_initial.copy()
        self.timeout = g('watchdog_timeout')
        self.arrival = g('interpolation.timing') == 'arrival'
        self.arrival_ramp = g('interpolation.arrival_ramp')
        self._arrival_last = {}      # arrival timing: place of the newest setpoint per stream
        # arrival timing: no extrapolation (arrival intervals jitter: a short one would be
        # a steep segment to extrapolate)
        ip = dict(max_extrapolation=0.0 if self.arrival else
                  g('interpolation.max_extrapolation'),
                  max_gap=g('interpolation.max_gap'),
                  stamp_tolerance=g('interpolation.stamp_tolerance'))
        self.ref_pos = SetpointTrack((3,), **ip)
        self.ref_quat = SetpointTrack((4,), quaternion=True, **ip)
        self.ref_wrench = SetpointTrack((6,), **ip)
        # stiffness is held, never extrapolated (an extrapolated K could leave the PSD cone)
        self.ref_k = SetpointTrack((6, 6), **dict(ip, max_extrapolation=0.0))
        # the constraint frame (w, x, y, z): rendered like the pose, written into law.frame
        self.ref_frame = SetpointTrack((4,), quaternion=True, **ip)
        self.ref_wrench.reset(np.zeros(6))
        self.ref_k.reset(self.k_default)
        self.ref_frame.reset(self.frame_default)
        self._twist = np.zeros(6)
        self._accel = np.zeros(6)
        self._accel_filter = LowPassFilter(6, g('feedforward_filter_cutoff'))
        self._use_twist = (self.law.reference_velocity_damping
                           or self.law.acceleration_feedforward
                           or self.law.fric_sign in ('reference', 'blend'))
        # -- state --------------------------------------------------------------------
        self.t_now = None            # controller clock [s] (latest joint-state stamp)
        self.t_pose = None           # the pose reference is known until then (newest stamp
        self.t_wrench = None         # or arrival, if later); the same for the wrench
        self.t_frame = None          # and for the constraint frame
        self.pose_active = False
        self.wrench_active = False
        self.frame_active = False
        self.started = False
        self.q = np.zeros(n)
        self.dq = np.zeros(n)
        self.wrench_meas = np.zeros(6)
        # the F/T sample of a tick is chosen by stamp (the previous step's in lockstep),
        # not by which of the two topics' messages happened to arrive first
        self.ft = LatestBefore(6, min_age=0.5 * self.dt_nominal,
                               stamp_tolerance=g('interpolation.stamp_tolerance'))
        self._last_warn = {}
        m = self.model
        self._bound = self.law.bind(
            self.q, self.dq, m.jacobian, m.mass_matrix, m.nonlinear, m.gravity, m.tcp_position,
            m.tcp_quaternion, self.ref_pos.value, self.ref_quat.value, self.ref_wrench.value,
            self.ref_k.value, self.wrench_meas, self._twist, self._accel_filter.y)
        self.counts = {'rejected_pose': 0, 'rejected_wrench': 0, 'rejected_stiffness': 0,
                       'rejected_ft': 0, 'rejected_joint_state': 0, 'watchdog_trips': 0,
                       'wrench_timeouts': 0, 'saturated_ticks': 0, 'nonfinite_ticks': 0,
                       'tank_scaled_ticks': 0, 'setpoints_pose': 0,
                       'restamped_setpoints': 0, 'dropped_setpoints': 0, 'clock_jumps': 0,
                       'repeated_states': 0, 'late_setpoints': 0, 'stale_ft_ticks': 0,
                       'ft_sync_waits': 0, 'ft_sync_timeouts': 0,
                       'setpoint_sync_waits': 0, 'setpoint_sync_timeouts': 0,
                       'rejected_frame': 0, 'setpoints_frame': 0, 'late_frames': 0,
                       'frame_timeouts': 0}
        self._ft_sync = g('ft_sync_timeout')
        self._sp_sync = g('setpoint_sync_timeout')
        self._sp_sync_idle = False   # a setpoint wait timed out: none until a new setpoint
        # arrival timing: the newest pose setpoint's header stamp and the stamps' smallest
        # spacing [s] (a stream stamped at its send time: the publisher's period, whatever
        # a late send skipped); a tick waits once it is past the next setpoint's time,
        # _sp_gap spacings after the newest stamp (+ two ticks: the sim has published its
        # clock for that time, which the publisher needs to send it); doubled on each
        # timeout (a clock that does not pass through the publisher's times)
        self._sp_stamp = self._sp_spacing = None
        self._sp_gap = 1.0
        # (joint state, its stamp [s], wall time, 'ft' | 'setpoint'): a tick waiting for the
        # previous step's F/T reading or for the next setpoint
        self._deferred = None
        self.stats = TickStats(g('stats_capacity'), self.dt_nominal)
        self.rt_settings = RealtimeSettings.from_params(self.p)
        self.rt_grant = None
        self._rate_mark = (time.monotonic(), None)   # (wall, clock) at the last report
        self._t_start_wall = time.monotonic()
        # -- ROS I/O ------------------------------------------------------------------
        # the serialized command, refilled per tick (lfd_ros.ros.cdr)
        self._cmd_writer = MessageWriter.float64_array(Float64MultiArray, n, serialize_message)
        self._js_reader = JointStateReader(self.joint_names)
        self.pub_cmd = self.create_publisher(
            Float64MultiArray, g('command_topic'),
            qos.COMMAND if g('command_reliability') == 'reliable' else qos.COMMAND_LATEST)
        self.pub_stats = self.create_publisher(String, 'lfd/controller/stats', qos.LATCHED)
        # raw: the tick reads the serialized state itself (lfd_ros.ros.cdr: rclpy's message
        # conversion would cost a sizeable part of the tick)
        self._js_sub = self.create_subscription(JointState, g('joint_state_topic'),
                                                self.on_joint_state, qos.STATE, raw=True)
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
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f'controller: tool={self.tool} task={task or "-"} S={self.law.s.tolist()} '
            f'constraint frame (w, x, y, z)={np.round(self.law.frame, 6).tolist()} '
            f'force kp={self.law.force_pi.kp.tolist()} ki={self.law.force_pi.ki.tolist()} '
            f'watchdog={self.timeout}s timing={g("interpolation.timing")} joints '
            f'{self.joint_names[0]}..{self.joint_names[-1]} on {self._js_sub.topic_name}, '
            f'commands on {self.pub_cmd.topic_name}')

    # -- parameters ---------------------------------------------------------------------
    def _p(self, name):
        return self.p[name]

    @staticmethod
    def build_law(config, selection=(0, 0, 0, 0, 0, 0), q_nullspace=None,
                  constraint_frame=None):
        """The law of this node for a :class:`LawConfig`: the robot model's joint count
        and friction (:mod:`lfd_ros.core.robot_model`), ``q_nullspace`` the posture,
        ``constraint_frame`` (w, x, y, z) the frame of S (None: base axes)."""
        from lfd_ros.core import robot_model as rm
        return HybridForceImpedanceLaw(
            config, n_joints=len(rm.JOINT_NAMES), selection=selection_matrix(selection),
            q_nullspace=q_nullspace, friction_coulomb=rm.JOINT_FRICTION,
            friction_viscous=rm.JOINT_DAMPING, constraint_frame=constraint_frame)

    def _frame_param(self, values):
        """The ``constraint_frame`` parameter (x, y, z, w, or [] = identity) as (w, x, y, z)."""
        if len(values) == 0:
            return np.array([1.0, 0.0, 0.0, 0.0])
        try:
            return quaternion_from_ros_list(values, 'parameter constraint_frame',
                                            warn=self.get_logger().warn)
        except ValueError as exc:
            raise ValueError(f'controller: {exc}') from None

    def _reset_frame(self, quat):
        """Drop the constraint-frame setpoints and hold ``quat`` (w, x, y, z)."""
        self.ref_frame.reset(quat)
        self.law.frame[:] = self.ref_frame.held
        self.frame_active = False

    def _home_posture(self):
        if self.posture == 'home':
            from lfd_ros.tasks import home_q
            return home_q(self.task or 'empty')
        if self.posture != 'initial':
            raise ValueError("controller: nullspace_posture must be 'initial' or 'home'")
        return np.zeros(len(self.joint_names))   # replaced at the first joint state

    def _ensure_ft_subscription(self):
        if self._ft_sub is None and np.any(self.law.s):
            self._ft_sub = self.create_subscription(WrenchStamped, 'ft_sensor/wrench',
                                                    self.on_ft, qos.STAMPED_SAMPLES)

    def _on_set_parameters(self, params):
        for p in params:
            if p.name not in RUNTIME_PARAMS:
                return SetParametersResult(successful=False, reason=(
                    f'{p.name} is read at start-up; runtime changes: {", ".join(RUNTIME_PARAMS)}'))
            try:
                if p.name == 'selection':
                    self.law.set_selection(p.value)
                    self._ensure_ft_subscription()
                elif p.name in ('force_feedback.kp', 'force_feedback.ki'):
                    v = np.asarray(p.value, float)
                    if v.size != 6 or not np.all(np.isfinite(v)) or np.any(v < 0):
                        raise ValueError('needs 6 non-negative values')
                    pi = self.law.force_pi
                    (pi.kp if p.name.endswith('kp') else pi.ki)[:] = v
                    pi.reset()
                elif p.name == 'watchdog_timeout':
                    self.timeout = float(p.value)
                elif p.name == 'constraint_frame':
                    # takes effect at once, as selection does: the frame stream is dropped
                    self.frame_default = self._frame_param(list(p.value))
                    self._reset_frame(self.frame_default)
                self.p[p.name] = p.value
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=f'{p.name}: {exc}')
        return SetParametersResult(successful=True)

    # -- inputs ---------------------------------------------------------------------------
    def _reject(self, key, exc):
        """Count and log a rejected message (at most one line per second and kind)."""
        self.counts[key] += 1
        now = time.monotonic()
        if now - self._last_warn.get(key, -1e9) >= 1.0:
            self._last_warn[key] = now
            self.get_logger().warn(f'{key.replace("_", " ")}: {exc} '
                                   f'({self.counts[key]} so far)')

    @staticmethod
    def _check_frame(msg):
        fid = msg.header.frame_id
        if fid not in ('', 'base'):
            raise ValueError(f"frame_id {fid!r}, expected 'base'")

    def _setpoint(self, msg, parse, rejected):
        """``parse(msg)`` of a setpoint (base axes), or None: before the first robot state
        (nothing to refer to), or malformed (counted under ``rejected``, logged, dropped)."""
        if self.t_now is None:
            return None
        try:
            self._check_frame(msg)
            return parse(msg)
        except ValueError as exc:
            self._reject(rejected, exc)
            return None

    def _place(self, msg, stream, values, late=None):
        """Push a setpoint's ``values`` ((track, value) pairs) at its place: with arrival
        timing its arrival (:meth:`_arrival_stamp` of ``stream``), else its header stamp
        (restamped and dropped ones counted, and under ``late`` one that arrived after
        its stamp: the publisher's look-ahead is too short for the transport)."""
        t = self.t_now
        if self.arrival:
            stamp = self._arrival_stamp(stream)
            for track, value in values:
                track.push(stamp, value, t)
            return
        stamp = stamp_to_sec(msg.header.stamp)
        status = [track.push(stamp, value, t) for track, value in values][0]
        self._count_stamp(status)
        if late is not None and status != RESTAMPED and stamp < t:
            self.counts[late] += 1

    def on_desired_pose(self, msg):
        pose = self._setpoint(msg, pose_from_msg, 'rejected_pose')
        if pose is None:
            return
        t = self.t_now
        self._place(msg, 'pose', ((self.ref_pos, pose[0]), (self.ref_quat, pose[1])),
                    'late_setpoints')
        if self.arrival:
            sent = stamp_to_sec(msg.header.stamp)      # only for setpoint_sync_timeout
            if sent > 0.0 and (self._sp_stamp is None or sent > self._sp_stamp):
                if self._sp_stamp is not None:
                    gap = sent - self._sp_stamp
                    self._sp_spacing = gap if self._sp_spacing is None else \
                        min(self._sp_spacing, gap)
                self._sp_stamp = sent
        self.t_pose = max(t, self.ref_pos.newest_stamp)   # the reference is known until then
        self.counts['setpoints_pose'] += 1
        if not self.pose_active:
            self.pose_active = True
            self.get_logger().info(f'setpoints active at t = {t:.3f} s')
        self._sp_sync_idle = False
        self._resume('setpoint')

    def on_desired_wrench(self, msg):
        w = self._setpoint(msg, wrench_from_msg, 'rejected_wrench')
        if w is None:
            return
        self._place(msg, 'wrench', ((self.ref_wrench, w),))
        self.t_wrench = max(self.t_now, self.ref_wrench.newest_stamp)
        self.wrench_active = True

    def on_constraint_frame(self, msg):
        """A constraint frame R_c (base-from-constraint), rendered by stamp as the pose."""
        quat = self._setpoint(msg, quaternion_from_msg, 'rejected_frame')
        if quat is None:
            return
        self._place(msg, 'frame', ((self.ref_frame, quat),), 'late_frames')
        self.t_frame = max(self.t_now, self.ref_frame.newest_stamp)
        self.counts['setpoints_frame'] += 1
        self.frame_active = True

    def on_stiffness(self, msg):
        if self.t_now is None:
            return
        try:
            k = stiffness_matrix(float_array_from_msg(msg, (6, 36)), *self.k_max)
        except ValueError as exc:
            self._reject('rejected_stiffness', exc)
            return
        # no header: placed at the stamp of the newest pose setpoint, the one lfd_playback
        # published just before it (arrival time before any pose); with arrival timing at
        # its own arrival, as the pose that came with it
        if self.arrival:
            self.ref_k.push(self._arrival_stamp('k'), k, self.t_now)
            return
        stamp = self.ref_pos.newest_stamp if self.pose_active else None
        self.ref_k.push(self.t_now if stamp is None else stamp, k, self.t_now)

    def _arrival_stamp(self, key):
        """Arrival timing: where a setpoint of stream ``key`` arriving now is placed: one
        ramp after the later of now and the previous one's place, at most two ramps after
        now. Regular arrivals: ``now + ramp``; arrivals in pairs or bursts (a publisher
        that got the CPU late) are spread one ramp apart instead of collapsing onto one
        time, so the rendered reference keeps moving; the lag stays below two ramps."""
        t, ramp = self.t_now, self.arrival_ramp
        last = self._arrival_last.get(key)
        stamp = t + ramp if last is None or last > t + 2.0 * ramp else \
            min(max(t, last) + ramp, t + 2.0 * ramp)
        self._arrival_last[key] = stamp
        return stamp

    def _count_stamp(self, status):
        if status == RESTAMPED:
            self.counts['restamped_setpoints'] += 1
        elif status == DROPPED:
            self.counts['dropped_setpoints'] += 1

    def on_ft(self, msg):
        try:
            w = wrench_from_msg(msg)
        except ValueError as exc:
            self._reject('rejected_ft', exc)
            return
        self.ft.push(stamp_to_sec(msg.header.stamp), w)
        self._resume('ft')

    # -- lockstep synchronisation: a tick waits for what the previous step published ------
    def _wait_reason(self, t):
        """'ft', 'setpoint' or None: what a tick at ``t`` [s] waits for."""
        if not self.started:
            return None
        if self._ft_sync > 0.0 and self._ft_sub is not None:
            # the stream runs, one reading behind: wait (a dead one is not waited for)
            if 1.5 * self.dt_nominal < t - self.ft.newest_stamp() <= 3.5 * self.dt_nominal:
                return 'ft'
        if (self._sp_sync > 0.0 and self.pose_active and not self._sp_sync_idle
                and self._setpoints_behind(t) and t <= self.t_pose + self.timeout):
            return 'setpoint'
        return None

    def _setpoints_behind(self, t):
        """The pose setpoint stream is behind a tick at ``t`` [s]: past the newest stamp
        (stamp timing), or past the time of the next one (arrival timing, ``_sp_gap``
        spacings after the newest stamp; never for an unstamped stream)."""
        if not self.arrival:
            return self.t_pose < t
        return self._sp_spacing is not None and \
            t > self._sp_stamp + self._sp_gap * self._sp_spacing + 2.0 * self.dt_nominal

    def _defer_or_tick(self, msg, t):
        reason = self._wait_reason(t)
        if reason is None:
            self._tick(msg)
            return
        self.counts[f'{reason}_sync_waits'] += 1
        self._deferred = (msg, t, time.monotonic(), reason)

    def _resume(self, reason):
        """A message that a deferred tick may have waited for came: tick once it is there
        or the wait timed out (then, for a setpoint, no wait until the next one)."""
        if self._deferred is None or self._deferred[3] != reason:
            return
        state, t, since, _ = self._deferred
        limit = self._ft_sync if reason == 'ft' else self._sp_sync
        timed_out = time.monotonic() - since > limit
        ready = (self.ft.newest_stamp() >= t - 1.5 * self.dt_nominal if reason == 'ft'
                 else not self._setpoints_behind(t))
        if timed_out or ready:
            self._deferred = None
            self._timed_out(reason, timed_out)
            self._defer_or_tick(state, t)

    def _timed_out(self, reason, timed_out=True):
        if timed_out:
            self.counts[f'{reason}_sync_timeouts'] += 1
            if reason == 'setpoint':
                self._sp_sync_idle = True
                if self.arrival and self._sp_gap < 48.0:
                    self._sp_gap *= 2.0

    # -- the 1 kHz tick ---------------------------------------------------------------
    def _read_joints(self, msg):
        """q, dq (and the stamp [s]) of a JointState: serialized bytes (the 1 kHz path,
        :class:`lfd_ros.ros.cdr.JointStateReader`) or a message object. Raises ValueError."""
        if isinstance(msg, bytes):
            try:
                sec, nsec, pos, vel = self._js_reader.read(msg)
            except LayoutMismatch:       # first message, or another layout: decode in full
                decoded = deserialize_message(msg, JointState)
                self._check_joint_names(decoded.name)
                self._js_reader.learn(msg, decoded.name)
                sec, nsec, pos, vel = self._js_reader.read(msg)
            stamp = sec + 1e-9 * nsec
        else:
            names = list(msg.name)
            self._check_joint_names(names)
            if len(msg.position) != len(names) or len(msg.velocity) != len(names):
                raise ValueError('joint_states: position/velocity length differs from name')
            try:
                idx = [names.index(j) for j in self.joint_names]
            except ValueError as exc:
                raise ValueError(f'joint_states: missing joint ({exc})') from None
            pos = np.asarray(msg.position, float)[idx]
            vel = np.asarray(msg.velocity, float)[idx]
            stamp = stamp_to_sec(msg.header.stamp)
        self.q[:] = pos
        self.dq[:] = vel
        if not math.isfinite(self.q.sum() + self.dq.sum()):    # NaN or inf in either
            raise ValueError('joint_states: non-finite value')
        return stamp

    def _check_joint_names(self, names):
        missing = [j for j in self.joint_names if j not in names]
        if missing:
            raise ValueError(f'{self._js_sub.topic_name}: joint names {list(names)} do not '
                             f'contain the configured joint_names {self.joint_names} '
                             f'(missing {missing})')

    def on_joint_state(self, msg):
        """A joint state: the tick (:meth:`_tick`), unless ``ft_sync_timeout`` makes it
        wait for the F/T reading of the previous step or ``setpoint_sync_timeout`` for the
        next setpoint (it then runs from :meth:`on_ft` / :meth:`on_desired_pose`, or when
        the next joint state comes -- the lockstep sim re-sends a state it got no command
        for)."""
        if self._deferred is not None:
            state, t, since, reason = self._deferred
            limit = self._ft_sync if reason == 'ft' else self._sp_sync
            if _stamp_of(msg) == t and time.monotonic() - since <= limit:
                return                   # the sim re-sent the state it waits on: wait on
            self._deferred = None
            self._timed_out(reason)
            self._tick(state)
        if self._ft_sync > 0.0 or self._sp_sync > 0.0:
            self._defer_or_tick(msg, _stamp_of(msg))
        else:
            self._tick(msg)

    def _tick(self, msg):
        """The tick: one torque command per /joint_states message (serialized bytes from
        the raw subscription, or a JointState)."""
        t0 = time.perf_counter()
        try:
            t = self._read_joints(msg)
        except ValueError as exc:
            self._reject('rejected_joint_state', exc)
            if self.started:                          # keep lockstep going: hold the torque
                self._publish(self.law.tau_prev, t0)  # (before the first valid state there
            return                                    # is none; the sim holds by itself)
        if t <= 0.0 and self.t_now is not None:   # unstamped states (a simulation's very
            t = time.monotonic()                  # first state is stamped 0: kept)
        if t == self.t_now and self.started:      # the same state again (the lockstep sim
            self.counts['repeated_states'] += 1   # re-sends it when no command came): the
            self._publish(self.law.tau_prev, t0)  # same command, the law's state untouched
            return
        jumped = self.t_now is not None and t < self.t_now - 0.5 * self.timeout
        if jumped:                                 # a simulation reset: drop the setpoints
            self.t_now = None                      # (the torque rate limit stays in force)
            self._reset_frame(self.frame_default)
            self._sp_stamp = self._sp_spacing = None
        dt = self.dt_nominal if self.t_now is None else t - self.t_now
        dt = min(max(dt, 0.2 * self.dt_nominal), 5.0 * self.dt_nominal)
        self.t_now = t
        m = self.model
        m.update(self.q, self.dq)
        if not self.started:
            self._start(m)
        elif jumped:
            self.counts['clock_jumps'] += 1
            self.pose_active = self.wrench_active = False
            self._hold_measured(m)
            self.get_logger().warn(f'clock jumped back to t = {t:.3f} s: setpoints dropped, '
                                   'holding the measured pose')
        # watchdog
        if self.pose_active and t - self.t_pose > self.timeout:
            self._hold(m, f'setpoints stale: t = {t:.3f} s is {t - self.t_pose:.3f} s past the '
                          f'newest one (> {self.timeout} s)')
        if self.wrench_active and t - self.t_wrench > self.timeout:
            self.wrench_active = False
            self.ref_wrench.reset(np.zeros(6))
            self.counts['wrench_timeouts'] += 1
        law = self.law
        if self.frame_active:
            # the frame is a pose-like setpoint: rendered by stamp into the law's frame (read
            # by the bound tick); a stale stream holds the frame rendered now
            law.frame[:] = self.ref_frame.sample(t)
            if t - self.t_frame > self.timeout:
                self.counts['frame_timeouts'] += 1
                self._reset_frame(law.frame)
        wm = self.ft.get(t)
        if wm is not None:
            self.wrench_meas[:] = wm
            if self.ft.last_stamp is not None and \
                    self.ft.last_stamp < t - 1.5 * self.dt_nominal:
                self.counts['stale_ft_ticks'] += 1      # older than the previous step's
        pos_d, quat_d = self.ref_pos.sample(t), self.ref_quat.sample(t)
        wrench_d, k_d = self.ref_wrench.sample(t), self.ref_k.sample(t)
        twist_d = accel_d = None
        if self._use_twist:
            tw, ac = self._twist, self._accel
            tw[:3] = self.ref_pos.velocity
            tw[3:] = self.ref_quat.velocity
            ac[:3] = self.ref_pos.acceleration
            ac[3:] = self.ref_quat.acceleration
            twist_d, accel_d = tw, self._accel_filter.update(ac, dt)
        if self._bound:          # the same arrays, bound once (lfd_ros.core.control._fastlaw.Workspace)
            tau = law.compute_bound(dt, self._use_twist, self._use_twist)
        else:
            tau = law.compute(self.q, self.dq, m.jacobian, m.mass_matrix, m.nonlinear,
                              m.gravity, m.tcp_position, m.tcp_quaternion, pos_d, quat_d,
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
        self._publish(tau, t0)

    def _publish(self, tau, t0):
        self.pub_cmd.publish(self._cmd_writer.write(tau))
        t1 = time.perf_counter()
        self.stats.add(t1 - t0, t1)

    def _start(self, m):
        """First joint state: hold the measured pose, start the rate limiter at gravity."""
        self.started = True
        self._hold_measured(m)
        self.pose_active = self.wrench_active = False
        if self.posture == 'initial':
            self.law.q_null[:] = self.q
        self.law.reset(tau_init=m.gravity)
        self.get_logger().info(f'first joint state: holding pose {np.round(m.tcp_position, 4)}')

    def _hold(self, m, why):
        self.pose_active = False
        self.counts['watchdog_trips'] += 1
        self._hold_measured(m)
        self.wrench_active = False
        self.law.force_pi.reset()
        self.get_logger().warn(f'watchdog: {why}; holding the measured pose '
                               f'{np.round(m.tcp_position, 4).tolist()}')

    def _hold_measured(self, m):
        """Drop the pose / wrench setpoints: hold the measured pose, zero wrench."""
        self.ref_pos.reset(m.tcp_position)
        self.ref_quat.reset(m.tcp_quaternion)
        self.ref_wrench.reset(np.zeros(6))
        self._accel_filter.reset()

    # -- the tick thread ----------------------------------------------------------------
    def run(self, executor, should_stop):
        """Spin on this thread, which runs the tick: real-time settings first."""
        self.rt_grant = enter_realtime(self, executor, self.rt_settings,
                                       'lfd_controller tick thread')
        log = self.get_logger()
        log.info(f'control law backend: {self.law.backend}')
        if self.law.backend != 'c':
            log.warn('control law: the compiled backend lfd_ros.core.control._fastlaw is not built '
                     '(reinstall lfd_ros with a C compiler); the numpy law is many times '
                     'slower per tick')
        spin_until(executor, should_stop)

    def on_exit(self):
        """At shutdown (lfd_ros.ros.node): the final statistics."""
        self.report(final=True)

    # -- statistics ---------------------------------------------------------------------
    def stats_dict(self, since_mark=False):
        d = {'node': self.get_name(), 'wall_time_s': time.monotonic() - self._t_start_wall,
             'tank_energy_J': self.law.tank.energy, 'overruns': self.stats.missed,
             'law_backend': self.law.backend,
             'constraint_frame': [round(float(v), 9) for v in self.law.frame[[1, 2, 3, 0]]],
             'realtime': self.rt_grant.as_dict() if self.rt_grant else None}
        d.update(self.stats.summary(since_mark))
        d.update(self.counts)
        return d

    def report(self, final=False):
        d = self.stats_dict(since_mark=not final)
        txt = json.dumps(d)
        frac = d.get('missed_fraction', 0.0)
        limit = self._p('overrun_warning_fraction')
        # overruns mean something only when the robot's clock runs at wall-clock speed (a
        # lockstep simulation runs as fast as the pair computes)
        wall, stamp = time.monotonic(), self.t_now
        prev_wall, prev_stamp = self._rate_mark
        self._rate_mark = (wall, stamp)
        realtime = (stamp is not None and prev_stamp is not None and wall > prev_wall
                    and abs((stamp - prev_stamp) / (wall - prev_wall) - 1.0) < 0.1)
        if not final and realtime and frac > limit and math.isfinite(frac):
            self.get_logger().warn(
                f'overruns: {100 * frac:.1f} % of the control periods of the last '
                f'{self._p("stats_period"):g} s were missed (> {limit * 100:g} %); '
                f'tick thread {self.rt_grant.summary() if self.rt_grant else "not started"}')
        collect_young()          # the cyclic GC is off (quiet_python): collect here
        fmt = ' '.join(f'{k}={v:.3f}' if isinstance(v, float) else f'{k}={v}'
                       for k, v in d.items() if k != 'node')
        self.get_logger().info(('final stats: ' if final else 'stats: ') + fmt)
        if final:
            d_all = self.stats_dict(since_mark=False)
            txt = json.dumps(d_all)
            path = self._p('stats_file')
            if path:
                with open(path, 'w', encoding='utf-8') as f:
                    f.write(txt)
        self.stats.mark()
        try:
            self.pub_stats.publish(String(data=txt))
        except Exception:  # noqa: BLE001 - context may already be shut down at exit
            pass


def main(args=None):
    run_node(ControllerNode, args, name=NODE)


if __name__ == '__main__':
    main()
