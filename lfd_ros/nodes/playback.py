"""lfd_playback: reproduce a learned model online as setpoints for the controller.

    lfd_playback --ros-args -p model_path:=/tmp/watering.npz
    # then: playback/start ... (playback/stop to abort)   (std_srvs/Trigger)

On ``start`` the model file is (re)loaded and a :class:`lfd_ros.core.dmp.DMPStepper` is built
from the start pose (the latest ``/franka/ee_pose`` with ``start_from_current``, else the
learned start), the ``goal`` parameter (7 numbers x, y, z, qx, qy, qz, qw in the base
frame, or empty for the learned goal) and ``duration`` (0: the learned tau). Then, at
``rate`` on the node clock (simulated time with ``use_sim_time`` when the sim publishes
``/clock``), it publishes (relative names, shown for the root namespace)

* ``/lfd/desired_pose`` (geometry_msgs/PoseStamped, frame ``frame_id``),
* ``/lfd/desired_wrench`` (geometry_msgs/WrenchStamped, same stamp; zero when the model
  has no wrench),
* ``/lfd/stiffness`` (std_msgs/Float64MultiArray, 6 values: diagonal K for x, y, z
  [N/m] and rx, ry, rz [Nm/rad]; 36, the 6x6 row major in base axes, for a model learned
  with ``stiffness.model: full``) from sigma by (27) (``stiffness_profile`` K_var), or a
  constant level (K_min, K_max, K_const: the Table 1 comparison).

Setpoint ``k`` is published at ``t_start + k / rate`` on the node clock, stamped
``t_start + lookahead + k / rate`` (when the arm should be there: the controller
renders setpoints by their stamps, and the look-ahead covers the transport delay so that
the setpoints around "now" have always arrived). It is the DMP state after ``k`` steps
of exactly ``1 / rate`` -- the row ``t = k / rate`` of ``lfd-rollout`` for the same
model, start, goal, duration and ``--dt 1/rate`` (``--t-end duration + hold_after``), to
rounding: both run the DMP's one integrator on the same substeps (``max_substep`` 0: its
default, :func:`lfd_ros.core.dmp.default_max_substep`).

When the node clock has advanced by more than one period (a late tick: the node did not
get the CPU), the stepper catches up by as many fixed steps and publishes each setpoint
it passed whose stamp is not yet behind the clock by more than a period (at most
``lookahead * rate + 2`` of them), so the reproduction stays on the clock and the
controller, which renders by stamp, gets the reference a stall interrupted as if it had
not happened (with a stall shorter than the look-ahead, before it needed it). After
``t = tau`` the DMP keeps being integrated for ``hold_after`` s (it converges to the goal;
wrench and sigma stay at their ``t = tau`` values), then the last setpoint stays the final
one and the state is ``done``.

A ``/lfd/goal_pose`` (PoseStamped, frame ``frame_id`` or empty) during the motion moves
the goal smoothly (:meth:`DMPStepper.set_goal`: the DMP goal follows it through a
first-order filter of time constant ``goal_time_constant``). A goal with a NaN/inf field,
a zero quaternion or another frame is rejected (logged, counted); outside a motion a goal
message is ignored (logged) -- set the ``goal`` parameter for the next start.

With ``output: crisp`` the node drives crisp_controllers' CartesianController (a C++
1 kHz impedance loop) instead of lfd_controller, on that controller's topics (parameters
``crisp.*_topic``; relative names, default ``target_pose``, ``target_wrench``,
``target_stiffness`` as crisp subscribes them; QoS reliable, depth 1 like its
subscriptions), and *nothing* on ``lfd/desired_*``:

* ``target_pose`` (PoseStamped): the TCP pose; crisp's ``end_effector_frame`` must be
  lfd_ros's TCP (docs/crisp.md);
* ``target_wrench`` (WrenchStamped): ``S w`` -- the force-controlled components of the
  desired wrench, same sign (both the wrench the robot exerts on the environment), base
  axes or, with ``crisp.frame: end_effector`` (crisp's ``use_local_jacobian: true``), the
  end-effector axes of the desired pose;
* ``target_stiffness`` (Float64MultiArray): K with no spring on the force-controlled
  axes (crisp has no selection matrix and adds the wrench to the impedance), clamped to
  crisp's limits symmetric positive semi-definite
  (:func:`lfd_ros.core.control.crisp.crisp_stiffness`), 6 diagonal values or 36 (row
  major), ``crisp.stiffness_values``.

crisp applies a target when it arrives and ignores the header, so each setpoint is
published when it is meant -- setpoint ``k`` at ``t_start + k / rate``, stamped with its
publication time, no look-ahead -- and after a late tick only the newest one (the ones
passed are history to a controller without stamps). crisp latches its targets: when the
motion ends or is stopped, a zero wrench is published (the last pose stays the target).
``output`` and the topic names are read at start-up; the other ``crisp.*`` parameters
at every start.

Task frame (``surface.pose`` or the ``surface_pose`` topic, geometry_msgs/PoseStamped in
``frame_id``, as a vision system gives it; the newest message wins over the parameter):
the motion, wrench and stiffness learned on the demonstrated surface
(``surface.demonstrated_pose``, default: the identified constraint frame at the contact
centroid) are mapped onto the new one (:mod:`lfd_ros.core.task_frame`): the DMP runs in
the demonstration's coordinates and each setpoint comes out through the map, the
stiffness as its 36 values. Read at each start. ``constraint_frame`` says in which axes
the controller applies S, published with each setpoint on ``lfd/constraint_frame``
(geometry_msgs/QuaternionStamped, base from constraint frame, same stamp): ``surface``
(the map's rotation: the base axes when nothing moved), ``identified`` (the learned frame
of each sample, mapped: S follows a curved surface) or ``base`` (nothing published: S in
the base axes, the thesis).

Also published, latched: the task's selection matrix diagonal S (25) on ``/lfd/selection``
(Float64MultiArray, 6 values, 1 = force-controlled axis, from the model file) whenever a
model is loaded, so the controller can use the model's S; and the playback state
``idle`` / ``running`` / ``held`` / ``done`` on ``/lfd/playback/state`` (std_msgs/String).

Phase stopping (``phase_stop.alpha_err`` > 0; Ijspeert et al. 2013): the DMP's time
advances at ``1 / (1 + alpha_err e^2)`` of the clock, ``e`` the tracking error of the
latest ``franka/ee_pose`` to the setpoint stamped at or before it
(:func:`lfd_ros.core.dmp.tracking_error`: ``e^2 = |dp|^2 + (rot_weight angle)^2``, less
the deadband ``phase_stop.deadband``: ``max(0, e - deadband)``), so
a person who holds the arm back pauses the reference and on release it goes on from
there. The state is ``held`` while that rate is below ``phase_stop.held_below``; the
motion ends when the DMP's time reaches ``tau + hold_after``; ``/lfd/playback/stats``
(std_msgs/String, JSON, latched, at the end of a motion) has the held time [s].

At each start the model's learned mean path (on this start's surface) is published,
latched, on ``/lfd/mean_path`` (nav_msgs/Path), as lfd_learner does after learning. Live
markers for RViz / Foxglove (``markers_rate`` > 0): ``/lfd/live_markers``
(visualization_msgs/MarkerArray, frame ``frame_id``) every ``rate / markers_rate``
setpoints -- the desired pose as axis arrows, the stiffness ellipsoid of its K (axes
K's eigenvectors, radii 5 N / lambda: long where compliant) and the desired force
(:func:`lfd_ros.core.visual.setpoint_shapes`), in base axes, before any crisp conversion.
"""
import collections
import json
import math
import os
import sys
import time

import numpy as np
from geometry_msgs.msg import PoseStamped, QuaternionStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from std_msgs.msg import Float64MultiArray, String
from nav_msgs.msg import Path
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from lfd_ros.core import quaternion as Q
from lfd_ros.core.dmp import tracking_error
from lfd_ros.core.constraint_frame import frames_from_profile
from lfd_ros.core.stiffness import as_matrix6
from lfd_ros.core.visual import setpoint_shapes
from lfd_ros.core.task_frame import TaskFrameMap, demonstrated_surface_pose
from lfd_ros.core.control.crisp import (CRISP_MAX_CROSS, CRISP_MAX_ROTATIONAL,
                                        CRISP_MAX_TRANSLATIONAL, crisp_stiffness, crisp_wrench)
from lfd_ros.ros import qos
from lfd_ros.io.model_file import STIFFNESS_MODES, LfDModel, ModelError
from lfd_ros.ros.conversions import (LatestPose, fill_pose_msg, fill_wrench_msg,
                                     pose_from_msg, pose_from_ros_list)
from lfd_ros.ros.markers import marker_array, path_msg
from lfd_ros.ros.node import run_node
from lfd_ros.ros.parameters import ParamSpec, declare_parameters, read_parameters

__all__ = ['Playback', 'main', 'PARAMS', 'stiffness_profile']

NODE = 'playback'
_NS = 1_000_000_000
#: crisp_controllers subscribes its targets with rclcpp::QoS(1): reliable, depth 1, volatile
CRISP_TARGET = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
#: read at start-up only (they decide which publishers exist)
STARTUP_PARAMS = ('output', 'crisp.target_pose_topic', 'crisp.target_wrench_topic',
                  'crisp.target_stiffness_topic')

PARAMS = {
    'model_path': ParamSpec('~/lfd_models/watering.npz',
                            'model file written by lfd_learner / lfd-learn (~ is expanded); '
                            're-read at every start'),
    'rate': ParamSpec(100.0, 'setpoints per second on the node clock [Hz]; the DMP steps '
                      'exactly 1/rate per setpoint', 100.0, 2000.0),
    'goal': ParamSpec([], 'goal pose x, y, z [m], qx, qy, qz, qw in frame_id; [] = the '
                      'learned goal', type='double_array', size=(0, 7)),
    'duration': ParamSpec(0.0, 'duration tau of the reproduction [s]; 0 = the learned one',
                          0.0, 3600.0),
    'markers_rate': ParamSpec(10.0, 'lfd/live_markers (desired pose, stiffness ellipsoid, '
                              'force) per second of the node clock [Hz]; 0 = none', 0.0,
                              100.0),
    'stiffness_profile': ParamSpec('K_var', 'stiffness over time: K_var from sigma by '
                                   '(27); K_min, K_max, K_const: a constant level (the '
                                   'Table 1 comparison)', choices=STIFFNESS_MODES),
    'stiffness_mode': ParamSpec('', 'deprecated name of stiffness_profile: if set, used '
                                'instead of it, with a warning; empty = not set',
                                choices=('',) + tuple(STIFFNESS_MODES)),
    'start_from_current': ParamSpec(True, 'start at the latest franka/ee_pose (false: at '
                                    'the learned start pose)'),
    'pose_timeout': ParamSpec(0.5, 'largest age [s, wall time] of franka/ee_pose at start '
                              'with start_from_current', 0.0, 3600.0),
    'min_subscribers': ParamSpec(0, 'refuse to start while fewer subscriptions than this '
                                 'are matched to lfd/desired_pose (0 = no check; an '
                                 'orchestrator that has just started the controller sets '
                                 'how many it expects)', 0, 1000),
    'match_settle': ParamSpec(0.5, 'with min_subscribers: the count must have held for '
                              'this long [s, wall time] before a start (this side sees a '
                              'reader before that reader has matched this writer, and a '
                              'volatile reader loses what comes in between)', 0.0, 60.0),
    'hold_after': ParamSpec(2.0, 'time [s] after tau during which the DMP keeps converging '
                            'to the goal and setpoints keep coming; then state "done"',
                            0.0, 3600.0),
    'goal_time_constant': ParamSpec(0.1, 'time constant [s] of the goal filter for goals '
                                    'arriving on lfd/goal_pose', 1e-3, 100.0),
    'max_substep': ParamSpec(0.0, 'largest internal RK4 step of the DMP stepper [s]; '
                             '0 = min(2 ms, tau / (4 (N - 1))), a quarter kernel spacing',
                             0.0, 0.1),
    'phase_stop.alpha_err': ParamSpec(0.0, 'phase stopping (Ijspeert et al. 2013): the '
                                      "DMP's time runs at 1 / (1 + alpha_err e^2) of the "
                                      'clock, e the tracking error of franka/ee_pose to the '
                                      'setpoint due now [1/m^2]; 0 = off', 0.0, 1e9),
    'phase_stop.rot_weight': ParamSpec(0.1, 'phase stopping: weight of the orientation '
                                       'error in e, e^2 = |dp|^2 + (rot_weight angle)^2 '
                                       '[m/rad]', 0.0, 10.0),
    'phase_stop.deadband': ParamSpec(0.005, 'phase stopping: error deadband [m], the '
                                     'steady tracking error of normal reproduction: e is '
                                     'replaced by max(0, e - deadband)', 0.0, 1.0),
    'phase_stop.held_below': ParamSpec(0.5, 'phase stopping: state "held" while the '
                                       "DMP's time rate is below this [-]", 0.0, 1.0),
    'frame_id': ParamSpec('base', 'frame of the setpoints and of accepted goals (the base '
                          'frame)'),
    'lookahead': ParamSpec(0.15, 'setpoints are stamped this far ahead of their publication '
                           '[s]: lfd_controller renders them at their stamps, so this covers '
                           'the transport delay and stalls of this node shorter than it; '
                           'goal changes on lfd/goal_pose act this much later (output lfd '
                           'only)', 0.0, 1.0),
    'surface.pose': ParamSpec([], 'pose of the surface now, x, y, z [m], qx, qy, qz, qw in '
                              'frame_id; [] = as demonstrated (no mapping); a message on '
                              'surface_pose overrides it', type='double_array', size=(0, 7)),
    'surface.demonstrated_pose': ParamSpec(
        [], 'pose of the surface during the demonstrations, same convention; [] = the '
        "model's identified constraint frame at the contact centroid",
        type='double_array', size=(0, 7)),
    'constraint_frame': ParamSpec('surface', 'axes the controller applies S in, published '
                                  'on lfd/constraint_frame: surface (the surface map\'s '
                                  'rotation), identified (the learned frame per sample, '
                                  'mapped), base (none published: base axes, the thesis)',
                                  choices=('surface', 'identified', 'base')),
    'output': ParamSpec('lfd', "lfd: lfd/desired_pose, lfd/desired_wrench, lfd/stiffness "
                        "for lfd_controller, stamped ahead; crisp: crisp_controllers' "
                        'target_pose, target_wrench, target_stiffness, published when '
                        'meant (read at start-up)', choices=('lfd', 'crisp')),
    'crisp.target_pose_topic': ParamSpec(
        'target_pose', 'topic of the crisp target pose (PoseStamped; e.g. '
        '/<controller_name>/target_pose where the controller is set up so)'),
    'crisp.target_wrench_topic': ParamSpec('target_wrench', 'topic of the crisp target '
                                           'wrench (WrenchStamped)'),
    'crisp.target_stiffness_topic': ParamSpec(
        'target_stiffness', "topic of the crisp target stiffness (Float64MultiArray; "
        "crisp's variable_stiffness.topic)"),
    'crisp.frame': ParamSpec('base', "axes of target_wrench and target_stiffness: base "
                             "(crisp's use_local_jacobian false) or end_effector (true: "
                             'the axes of the desired pose)', choices=('base', 'end_effector')),
    'crisp.stiffness_values': ParamSpec(0, 'values per target_stiffness: 6 (diagonal), 36 '
                                        '(row-major 6x6), 0 = 6 in base axes, 36 in '
                                        'end_effector axes', 0, 36),
    'crisp.max_translational_stiffness': ParamSpec(
        CRISP_MAX_TRANSLATIONAL, "clamp of the translational stiffness [N/m] (crisp's "
        'variable_max_stiffness.translational)', 0.0, 5000.0),
    'crisp.max_rotational_stiffness': ParamSpec(
        CRISP_MAX_ROTATIONAL, "clamp of the rotational stiffness [Nm/rad] (crisp's "
        'variable_max_stiffness.rotational)', 0.0, 100.0),
    'crisp.max_cross_stiffness': ParamSpec(
        CRISP_MAX_CROSS, "clamp of the translation-rotation cross terms [N/rad] (crisp's "
        'variable_max_stiffness.cross)', 0.0, 5000.0),
    'crisp.force_axis_stiffness': ParamSpec(
        0.0, 'stiffness on the force-controlled axes of S [N/m, Nm/rad]: 0 = none, as '
        'lfd_controller (crisp adds the wrench to its impedance)', 0.0, 5000.0),
}


def stiffness_profile(params, warn):
    """The stiffness profile of a reproduction: ``stiffness_profile``, or the deprecated
    ``stiffness_mode`` if that is set (``warn`` receives one line saying so)."""
    old = params.get('stiffness_mode', '')
    if old:
        warn(f"parameter stiffness_mode is deprecated, use stiffness_profile (taking "
             f"stiffness_mode {old!r} over stiffness_profile "
             f"{params['stiffness_profile']!r})")
        return old
    return params['stiffness_profile']


class Playback(Node):
    """The ``playback`` node (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(NODE, **kwargs)
        self.p = declare_parameters(self, PARAMS)
        self.output = self.p['output']
        if self.output == 'crisp':      # only these: crisp ignores a topic with 2 publishers
            p = self.p
            self._pub_pose = self.create_publisher(PoseStamped, p['crisp.target_pose_topic'],
                                                   CRISP_TARGET)
            self._pub_wrench = self.create_publisher(
                WrenchStamped, p['crisp.target_wrench_topic'], CRISP_TARGET)
            self._pub_k = self.create_publisher(
                Float64MultiArray, p['crisp.target_stiffness_topic'], CRISP_TARGET)
        else:
            self._pub_pose = self.create_publisher(PoseStamped, 'lfd/desired_pose',
                                                   qos.SETPOINT)
            self._pub_wrench = self.create_publisher(WrenchStamped, 'lfd/desired_wrench',
                                                     qos.SETPOINT)
            self._pub_k = self.create_publisher(Float64MultiArray, 'lfd/stiffness',
                                                qos.SETPOINT)
        self._pub_frame = self.create_publisher(QuaternionStamped, 'lfd/constraint_frame',
                                                qos.SETPOINT)
        self._msg_frame = QuaternionStamped()
        self._surface = None        # (position, quaternion) from the surface_pose topic
        self._n_rejected = {'surface': 0, 'goal': 0}    # pose inputs rejected, per input
        self.create_subscription(PoseStamped, 'surface_pose', self._on_surface, qos.INPUT)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._pub_sel = self.create_publisher(Float64MultiArray, 'lfd/selection', qos.LATCHED)
        self._pub_state = self.create_publisher(String, 'lfd/playback/state', qos.LATCHED)
        self._pub_markers = self.create_publisher(MarkerArray, 'lfd/live_markers', qos.INPUT)
        self._pub_path = self.create_publisher(Path, 'lfd/mean_path', qos.LATCHED)
        self._pub_stats = self.create_publisher(String, 'lfd/playback/stats', qos.LATCHED)
        self._current_stamp_ns = None   # header stamp of the latest franka/ee_pose [ns]
        # serialized (raw): the 1 kHz stream is only kept as the latest pose here, a
        # message object per sample would cost the lockstep pair CPU (docs/performance.md)
        self.create_subscription(PoseStamped, 'franka/ee_pose', self._on_pose, qos.STATE,
                                 raw=True)
        self.create_subscription(PoseStamped, 'lfd/goal_pose', self._on_goal, qos.INPUT)
        self.create_service(Trigger, '~/start', self._on_start)
        self.create_service(Trigger, '~/stop', self._on_stop)
        self._msg_pose, self._msg_wrench = PoseStamped(), WrenchStamped()
        self._msg_k = Float64MultiArray()
        self._current = None        # (position, quaternion, monotonic receive time)
        self._matched_since = None  # monotonic time min_subscribers was first seen matched
        self._pose_in = LatestPose('/franka/ee_pose', self.get_logger())
        self._run = None            # _Run of the motion in progress
        self._timer = None
        self.state = None
        self._set_state('idle')
        path = os.path.expanduser(self.p['model_path'])
        if os.path.isfile(path):
            try:
                self._publish_selection(LfDModel.load(path), path)
            except ModelError as exc:
                self.get_logger().warning(f'model not loaded yet: {exc}')
        self.get_logger().info(f'ready: ~/start plays {path} at {self.p["rate"]:g} Hz on '
                               f'{self._pub_pose.topic_name} (output {self.output})')

    @staticmethod
    def _on_set_parameters(params):
        for p in params:
            if p.name in STARTUP_PARAMS:
                return SetParametersResult(successful=False, reason=(
                    f'{p.name} is read at start-up (restart the node to change it)'))
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ inputs
    def _on_pose(self, data):
        pose = self._pose_in
        if pose(data):
            self._current = (pose.position, pose.quaternion, pose.rx_monotonic)
            self._current_stamp_ns = pose.stamp_ns

    def _pose_input(self, msg, topic, counter):
        """(position, quaternion) of a pose input in the node's frame, or None: rejected
        (logged, counted in ``counter``) if malformed or in another frame."""
        frame = self.p['frame_id']
        try:
            if msg.header.frame_id not in ('', frame):
                raise ValueError(f'frame {msg.header.frame_id!r}, expected {frame!r} '
                                 '(no TF here)')
            return pose_from_msg(msg)
        except ValueError as exc:
            n = self._n_rejected[counter] = self._n_rejected[counter] + 1
            self.get_logger().warning(f'{topic} rejected: {exc} ({n} rejected so far)')
            return None

    def _on_surface(self, msg):
        pose = self._pose_input(msg, 'surface_pose', 'surface')
        if pose is not None:
            self._surface = pose

    def _surface_map(self, model, p):
        """The TaskFrameMap of this start (identity without a new surface pose), and a
        line saying what it does."""
        new = self._surface
        if new is None and len(p['surface.pose']):
            new = pose_from_ros_list(p['surface.pose'], 'surface.pose')
        if new is None:
            return TaskFrameMap.identity(), ''
        if len(p['surface.demonstrated_pose']):
            demo = pose_from_ros_list(p['surface.demonstrated_pose'],
                                      'surface.demonstrated_pose')
            src = 'surface.demonstrated_pose'
        else:
            demo = demonstrated_surface_pose(model)
            src = 'identified'
        m = TaskFrameMap(demo, new)
        return m, (f'; mapped onto the surface at ({new[0][0]:.3f}, {new[0][1]:.3f}, '
                   f'{new[0][2]:.3f}) m, turned {np.degrees(m.angle):.1f} deg from the '
                   f'demonstrated one ({src})')

    def _on_goal(self, msg):
        pose = self._pose_input(msg, '/lfd/goal_pose', 'goal')
        if pose is None:
            return
        pos, quat = pose
        run = self._run
        if run is None or self.state not in ('running', 'held'):
            self.get_logger().info('/lfd/goal_pose ignored: no motion in progress (set the '
                                   'goal parameter for the next start)')
            return
        run.stepper.set_goal(*run.map.inverse_pose(pos, quat))
        self.get_logger().info(
            f'goal changed at t = {run.k / run.rate:.3f} s to x={pos[0]:.4f} y={pos[1]:.4f} '
            f'z={pos[2]:.4f} m, q(wxyz)=({quat[0]:.4f}, {quat[1]:.4f}, {quat[2]:.4f}, '
            f'{quat[3]:.4f})')

    # ------------------------------------------------------------------ services
    def _on_start(self, request, response):
        if self._run is not None and self.state in ('running', 'held'):
            response.success = False
            response.message = (f'already running (t = {self._run.k / self._run.rate:.2f} s '
                                f'of {self._run.tau:.2f} s); call stop first')
            return response
        try:
            response.message = self.start()
            response.success = True
        except (ModelError, ValueError, OSError) as exc:
            response.success = False
            response.message = f'cannot start: {exc}'
            self.get_logger().error(response.message)
        return response

    def _on_stop(self, request, response):
        if self._run is None or self.state not in ('running', 'held'):
            response.success = False
            response.message = f'not running (state {self.state})'
            return response
        run = self._run
        self._end('idle')
        response.success = True
        response.message = f'stopped at t = {run.k / run.rate:.3f} s of {run.tau:.3f} s'
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------ motion
    def start(self):
        """Load the model, build the stepper, publish setpoint 0; returns a summary line."""
        p = self.p = read_parameters(self, PARAMS)
        if (self.get_parameter('use_sim_time').value
                and self.get_clock().now().nanoseconds == 0):
            # simulated time before the first /clock is 0: starting then would stamp the
            # motion at t = 0 and replay it all at once when the clock arrives
            raise ValueError('use_sim_time is set but no /clock received yet (is the '
                             'simulation running and publishing /clock?)')
        matched = self._pub_pose.get_subscription_count()
        if matched < p['min_subscribers']:
            self._matched_since = None
        elif self._matched_since is None:
            self._matched_since = time.monotonic()
        if p['min_subscribers'] > 0 and matched < p['min_subscribers']:
            # setpoints are volatile: a controller still being discovered would miss the
            # start of the motion
            raise ValueError(f'only {matched} subscriber(s) matched on '
                             f'{self._pub_pose.topic_name} '
                             f'(min_subscribers {p["min_subscribers"]}): is the controller '
                             'running and discovered yet?')
        if p['min_subscribers'] > 0 and \
                time.monotonic() - self._matched_since < p['match_settle']:
            raise ValueError(f'{matched} subscriber(s) matched on {self._pub_pose.topic_name} '
                             f'only {time.monotonic() - self._matched_since:.2f} s ago '
                             f'(match_settle {p["match_settle"]:g} s: the newest may not '
                             'have matched this writer yet); try again')
        path = os.path.expanduser(p['model_path'])
        model = LfDModel.load(path)
        goal_p = goal_q = None
        if len(p['goal']):
            goal_p, goal_q = pose_from_ros_list(p['goal'], 'goal')
        start_p = start_q = None
        if p['start_from_current']:
            cur = self._current
            if cur is None:
                raise ValueError('no /franka/ee_pose received yet (is the robot or sim '
                                 'running?); or set start_from_current false')
            age = time.monotonic() - cur[2]
            if age > p['pose_timeout']:
                raise ValueError(f'the latest /franka/ee_pose is {age:.2f} s old (> '
                                 f'pose_timeout {p["pose_timeout"]:g} s)')
            start_p, start_q = cur[0], cur[1]
        tau = p['duration'] if p['duration'] > 0.0 else None
        # 0: the DMP's default substep, the one lfd-rollout uses
        max_substep = p['max_substep'] if p['max_substep'] > 0.0 else None
        surface, surface_msg = self._surface_map(model, p)
        if start_p is not None:           # the DMP runs in the demonstration's coordinates
            start_p, start_q = surface.inverse_pose(start_p, start_q)
        if goal_p is not None:
            goal_p, goal_q = surface.inverse_pose(goal_p, goal_q)
        if self.output == 'crisp' and not surface.is_identity:
            raise ValueError('surface.pose: a mapped reproduction needs output lfd (crisp '
                             'applies its wrench and stiffness in fixed axes, with no S to '
                             'rotate)')
        if p['constraint_frame'] == 'identified' and model.constraint is None:
            raise ValueError(f'{path}: constraint_frame identified, but the model has no '
                             'identified constraint frame')
        stepper = model.dmp.stepper(start_p, start_q, goal_p, goal_q, tau,
                                    goal_time_constant=p['goal_time_constant'],
                                    max_substep=max_substep)
        rate = float(p['rate'])
        crisp = self._crisp_settings(p) if self.output == 'crisp' else None
        profile = stiffness_profile(p, self.get_logger().warning)
        if crisp and crisp['values'] == 6 and model.full_stiffness(profile):
            raise ValueError(f'{path}: a full stiffness model (stiffness.model full) needs '
                             'crisp.stiffness_values 36 (or 0 with crisp.frame '
                             'end_effector)')
        self._publish_selection(model, path)
        self._publish_mean_path(model, surface)
        self._run = _Run(model, stepper, rate, profile,
                         self.get_clock().now().nanoseconds,
                         0 if crisp else int(round(float(p['lookahead']) * _NS)),
                         stepper.tau + float(p['hold_after']), crisp)
        self._run.map = surface
        self._run.alpha_err = float(p['phase_stop.alpha_err'])
        if self._run.alpha_err > 0.0:     # the end is on the DMP's time, not the clock's
            self._run.k_end = sys.maxsize
        self._run.frame_mode = p['constraint_frame']
        if p['markers_rate'] > 0.0:
            self._run.markers_every = max(1, round(rate / p['markers_rate']))
        if p['constraint_frame'] == 'identified':   # until the first contact: its frame
            self._run.frame = model.constraint_frames().quaternion[0]
        self._publish(stepper.output())
        self._set_state('running')
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._timer = self.create_timer(1.0 / rate, self._on_tick)
        msg = (f'playing {path} (task {model.task or "?"}): tau {stepper.tau:.3f} s + hold '
               f'{p["hold_after"]:g} s at {rate:g} Hz, {profile}, start '
               f'{"current pose" if start_p is not None else "learned"}, goal '
               f'{"parameter" if goal_p is not None else "learned"}{surface_msg}; S in '
               f'{p["constraint_frame"]} axes')
        if crisp:
            msg += (f'; crisp targets on {self._pub_pose.topic_name}, '
                    f'{crisp["values"]}-value stiffness in {p["crisp.frame"]} axes')
        self.get_logger().info(msg)
        return msg

    def _on_tick(self):
        run = self._run
        if run is None:
            return
        run.now_ns = self.get_clock().now().nanoseconds
        elapsed = run.now_ns - run.t0_ns
        k_target = min(math.floor(elapsed * run.rate / _NS + 1e-6), run.k_end)
        if k_target <= run.k:
            return
        if k_target > run.k + 1:
            run.late += 1
            self.get_logger().warning(
                f'late by {k_target - run.k - 1} setpoint(s): catching up',
                throttle_duration_sec=1.0)
        # setpoints stamped before the clock minus one period are of no use any more; to
        # crisp (applied on arrival, no stamps) only the newest one is
        k_useful = (k_target if run.crisp else
                    k_target - run.lookahead_ns * run.rate / _NS - 1.0)
        while run.k < k_target:
            if run.alpha_err > 0.0:
                out = self._step_held(run)
            else:
                out = run.stepper.step(run.dt)
            run.k += 1
            if run.k >= k_useful or run.k == k_target:
                self._publish(out)
        if run.alpha_err > 0.0 and run.stepper.t >= run.t_end - 1e-9:
            run.k_end = run.k
        if run.k >= run.k_end:
            self.get_logger().info(f'done: t = {run.k / run.rate:.3f} s, {run.late} late '
                                   'tick(s)')
            self._end('done')

    # -- phase stopping --------------------------------------------------------------
    def _step_held(self, run):
        """One step with phase stopping: the DMP's time advances by ``dt / (1 + alpha_err
        e^2)``, ``e`` the error of the latest measured pose to the setpoint stamped at or
        before its stamp (the one due then: setpoints lead the clock by ``lookahead``).
        Keeps the state "held" while that rate is below ``phase_stop.held_below``."""
        p = self.p
        err = 0.0
        if self._current is not None and run.sent:
            t_meas = self._current_stamp_ns
            ref = run.sent[0]
            for item in run.sent:               # oldest first
                if item[0] > t_meas:
                    break
                ref = item
            err = tracking_error(self._current[0], self._current[1], ref[1], ref[2],
                                 p['phase_stop.rot_weight'])
        out, factor = run.stepper.step_held(run.dt, run.alpha_err, err,
                                            p['phase_stop.deadband'])
        run.max_error = max(run.max_error, err)
        held = factor < p['phase_stop.held_below']
        if held:
            run.held_time += run.dt
        if held and self.state == 'running':
            run.held_events += 1
            self.get_logger().info(f'held: tracking error {err * 1e3:.1f} mm, the DMP '
                                   f'runs at {factor:.3f} of the clock')
            self._set_state('held')
        elif not held and self.state == 'held':
            self.get_logger().info(f'released after {run.held_time:.3f} s held in total')
            self._set_state('running')
        return out

    def _publish_mean_path(self, model, surface):
        """The learned mean path, on this start's surface, latched on lfd/mean_path (what
        lfd_view and RViz draw while the model plays; lfd_learner publishes the same after
        learning)."""
        mean = model.mean
        pos, quat = mean.position, mean.quaternion
        if not surface.is_identity:
            pos, quat = zip(*(surface.pose(p, q) for p, q in zip(pos, quat)))
        self._pub_path.publish(path_msg(mean.t, pos, quat, self.p['frame_id'],
                                        self.get_clock().now()))

    def _publish_stats(self, run):
        self._pub_stats.publish(String(data=json.dumps({
            'alpha_err': run.alpha_err, 'held_time': round(run.held_time, 6),
            'held_events': run.held_events, 'max_tracking_error': run.max_error,
            'dmp_time': run.stepper.t, 'clock_time': run.k / run.rate,
            'late_ticks': run.late})))

    def _end(self, state):
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        if self._run is not None and self._run.crisp:
            # crisp latches its target wrench forever: release it (the pose stays)
            mw = self._msg_wrench
            mw.header.stamp = self.get_clock().now().to_msg()
            fill_wrench_msg(mw, np.zeros(6))
            self._pub_wrench.publish(mw)
        if self._run is not None:
            self._publish_stats(self._run)
        self._run = None
        self._set_state(state)

    def _crisp_settings(self, p):
        """The crisp conversion of this start (raises ValueError naming the parameter)."""
        frame, values = p['crisp.frame'], p['crisp.stiffness_values']
        if values not in (0, 6, 36):
            raise ValueError(f'parameter crisp.stiffness_values: {values}, expected 6, 36 '
                             'or 0 (6 in base axes, 36 in end_effector axes)')
        if values == 0:
            values = 6 if frame == 'base' else 36
        if values == 6 and frame != 'base':
            raise ValueError('parameter crisp.stiffness_values: 6 (diagonal) cannot hold '
                             'the stiffness in end_effector axes (a full 6x6 that turns '
                             'with the arm): use 36 or 0')
        return {'local': frame == 'end_effector', 'values': values,
                'limits': (p['crisp.max_translational_stiffness'],
                           p['crisp.max_rotational_stiffness'],
                           p['crisp.max_cross_stiffness']),
                'force_axis_stiffness': p['crisp.force_axis_stiffness']}

    def _publish(self, out):
        run = self._run
        pos, quat, wrench, sigma = out
        tf = run.map
        if not tf.is_identity:
            pos, quat = tf.pose(pos, quat)
        if run.crisp:       # crisp ignores the header: the publication time (the clock this
            stamp = Time(nanoseconds=run.now_ns).to_msg()    # tick read), for the record
        else:
            stamp_ns = run.t0_ns + run.lookahead_ns + int(round(run.k * _NS / run.rate))
            stamp = Time(nanoseconds=stamp_ns).to_msg()
        frame = self.p['frame_id']
        mp, mw, mk = self._msg_pose, self._msg_wrench, self._msg_k
        mp.header.stamp = mw.header.stamp = stamp
        mp.header.frame_id = mw.header.frame_id = frame
        fill_pose_msg(mp, pos, quat)
        if run.alpha_err > 0.0:     # what was sent when, for the tracking error
            run.sent.append((Time.from_msg(stamp).nanoseconds, np.array(pos), np.array(quat)))
        w = np.zeros(6) if wrench is None else tf.wrench(wrench)
        sg = None if sigma is None else sigma[None, :]
        if run.full:           # the 6x6 of the covariance's principal axes, row major
            cov = run.stepper.covariance()
            k = run.model.stiffness_matrices(sg, run.mode, cov[None, :])[0]
        else:
            k = run.model.stiffness_profile(sg, run.mode)[0]
        if not tf.is_identity:
            k = tf.stiffness(k)
        if run.markers_every and run.k % run.markers_every == 0 and \
                self._pub_markers.get_subscription_count():
            k3 = as_matrix6(k)[:3, :3]
            self._pub_markers.publish(marker_array(
                setpoint_shapes(pos, quat, k3, w[:3]), frame, stamp, clear=False))
        c = run.crisp
        if c:
            rot = Q.matrix_from_quat(quat) if c['local'] else None
            sel = run.model.selection
            w = crisp_wrench(w, sel, rot)
            kc = crisp_stiffness(k, sel, rot, c['force_axis_stiffness'], *c['limits'])
            k = np.diag(kc) if c['values'] == 6 else kc.ravel()
        fill_wrench_msg(mw, w)
        mk.data = [float(v) for v in k.ravel()]
        self._pub_pose.publish(mp)
        self._pub_wrench.publish(mw)
        self._pub_k.publish(mk)
        if run.frame_mode != 'base':
            qf = None
            if run.frame_mode == 'identified':
                prof = run.stepper.profile('constraint')
                if prof[3] >= 0.5:          # in contact: the learned frame; else held
                    run.frame = frames_from_profile(prof).quaternion[0]
                qf = run.frame
            qf = tf.frame(qf)
            mf = self._msg_frame
            mf.header.stamp, mf.header.frame_id = stamp, frame
            o = mf.quaternion
            o.w, o.x, o.y, o.z = (float(v) for v in qf)
            self._pub_frame.publish(mf)

    def _publish_selection(self, model, path):
        self._pub_sel.publish(Float64MultiArray(data=[float(v) for v in model.selection]))
        self.get_logger().info(f'{path}: task {model.task or "?"}, selection S = '
                               f'{[float(v) for v in model.selection]}')

    def _set_state(self, state):
        self.state = state
        self._pub_state.publish(String(data=state))


class _Run:
    """One motion: its stepper and step counter (setpoint k is at t = k / rate)."""

    def __init__(self, model, stepper, rate, mode, t0_ns, lookahead_ns, t_end, crisp=None):
        self.model, self.stepper, self.rate, self.mode = model, stepper, rate, mode
        self.full = model.full_stiffness(mode) and stepper.covariance() is not None
        self.crisp = crisp          # the crisp conversion (Playback._crisp_settings) or None
        self.tau = stepper.tau
        self.dt = 1.0 / rate
        self.t0_ns = t0_ns
        self.now_ns = t0_ns         # the clock at the current tick [ns]
        self.lookahead_ns = lookahead_ns
        self.k = 0
        self.k_end = int(math.floor(t_end * rate + 1e-9))
        self.late = 0
        self.map = TaskFrameMap.identity()   # the surface map of this start
        self.frame_mode = 'base'
        self.frame = None                    # the held identified frame (wxyz)
        self.markers_every = 0               # lfd/live_markers every this many setpoints
        self.t_end = t_end                   # DMP time of the end [s]
        self.alpha_err = 0.0                 # phase stopping [1/m^2] (0: off)
        self.sent = collections.deque(maxlen=256)   # (stamp ns, position, quaternion)
        self.held_time = 0.0                 # clock time with the phase held [s]
        self.held_events = 0
        self.max_error = 0.0                 # largest tracking error seen [m]


def main(args=None):
    # the EventsExecutor: /clock and franka/ee_pose arrive at up to 1 kHz, and on a busy
    # machine the default executor's per-message cost made the 100 Hz timer late
    run_node(Playback, args, name=NODE)


if __name__ == '__main__':
    main()
