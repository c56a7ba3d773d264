"""lfd_sim: the simulated Franka + F/T sensor as a ROS 2 node (stands in for franka_ros2 + Bota).

Topics (relative names, remappable)
-----------------------------------
Subscribes
    ``franka/effort_command`` (std_msgs/Float64MultiArray, 7 joint torques [Nm] in
    ``robot_model.JOINT_NAMES`` order; wrong length / non-finite: rejected, logged,
    counted; torques clipped at the limits); teach mode only: the person's hand's intent
    ``hand/pose`` (PoseStamped), ``hand/twist`` (TwistStamped), ``hand/press``
    (WrenchStamped: press force [N] x unit direction; zero = none) and ``hand/engaged``
    (std_msgs/Bool, latched), rendered by stamp into the hand's spring-damper that runs
    here (sim_bridge.sim.hand; docs/simulation.md), and ``sim/hand_wrench``
    (geometry_msgs/WrenchStamped: an external push [N, Nm] at the TCP point in ``base``
    axes; both act on ``panda_link7`` above the F/T sensor).
Publishes
    ``joint_states`` (sensor_msgs/JointState: position, velocity, effort = all motor
    torque applied, by joint name), ``franka/ee_pose`` (geometry_msgs/PoseStamped, TCP in
    ``frame_id``, quaternion kept in one hemisphere from sample to sample),
    ``ft_sensor/wrench`` (geometry_msgs/WrenchStamped: wrench the tool exerts on the
    environment at the TCP, axes of ``frame_id`` = Psi_F; ``ft_output`` compensated or
    both), ``ft_raw_topic`` (WrenchStamped, ``ft_output`` raw or both: what a Bota
    driver publishes -- the wrench on the sensor in the sensor frame ``ft_raw_frame_id``,
    torque about its measurement origin, the tool's weight and ``ft_raw_offset`` in it;
    ``lfd_robot_adapter`` turns it into ``ft_sensor/wrench``), ``/clock`` (simulated time,
    when ``publish_clock``), ``sim/stats`` (std_msgs/String, JSON counters).
Services
    ``sim/reset`` (std_srvs/Trigger: back to the initial configuration at rest; the
    simulated time keeps running), ``sim/render`` (std_srvs/Trigger: PNG of the scene
    from ``camera`` to ``render_path``; the message is the path or the reason it failed).

Timing
------
``realtime``: the node's own thread (the one that spins its executor) is the stepping
loop: at each absolute deadline of 1/timestep on the wall clock it takes the newest
command and hand wrench straight from their subscriptions (best effort, depth 1: a
zero-order hold of the newest; no executor hand-over), steps, publishes, and every few
steps serves the executor (services, parameters, timers). After a scheduling hiccup of
up to 0.25 s it catches up, beyond that the time is dropped and counted as an
``overrun``. ``thread_priority`` / ``cpu_affinity`` / ``lock_memory`` make it a real-time
loop (SCHED_FIFO, pinned, memory locked; lfd_ros.ros.realtime), ``busy_wait`` spins to each
deadline instead of sleeping. A command older than ``command_timeout`` (or none yet)
engages the *hold* (gravity compensation + joint spring-damper at the configuration
where it started), like the arm's reflex; it is logged, counted (``stale_events``) and
released by the next fresh command.

``lockstep``: the physics advances one step per valid command received, and the state
of the new step is published right away: command k, computed by the controller from the
state it received, moves the simulation from step k to k+1. The command carries no
stamp; pairing is by order (the controller must answer each ``joint_states`` message with
exactly one command). If no valid command arrives within ``lockstep_timeout`` of wall
time (a best-effort state message lost, a controller starting late), the current state
is re-published (``republished``). Stamps are simulated time, so a lockstep run is
deterministic for a seed. In teach mode with the hand engaged the sim steps as far as
the hand's intent reaches (while the state's stamp is before the newest stamp all three
intent streams have; commands are added as a zero-order hold); a ``sim/hand_wrench``
also triggers one step.

``teach_mode`` (either timing mode, switchable at run time): the sim compensates the
gravity of arm, sensor and tool itself, the hand wrench acts on link7 (in realtime the
hand lets go when its intent is older than ``hand_intent_timeout``, a ``sim/hand_wrench``
is dropped after ``hand_wrench_timeout``), effort commands add to it, and no hold is
ever engaged.

Within one step all messages carry the same stamp and go out in the order /clock,
wrench, ee_pose, joint_states (the last one is the "tick" a controller reacts to). The
wrench is the sensor reading of the step that led to this state (1 ms older). Wrench,
pose and /clock are published only while somebody subscribes (checked every 100 steps).
"""
import json
import time

import mujoco
import numpy as np
import rclpy
from geometry_msgs.msg import PointStamped, PoseStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.serialization import serialize_message
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from geometry_msgs.msg import TwistStamped
from std_msgs.msg import Bool, Float64MultiArray, String
from std_srvs.srv import Trigger
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from lfd_ros.ros import qos
from lfd_ros.ros.cdr import MessageWriter, read_float64_array
from lfd_ros.ros.realtime import RealtimeSettings, enter_realtime
from lfd_ros.core.checks import finite_array
from lfd_ros.core.robot_model import JOINT_NAMES, Q_LOWER, Q_UPPER, TOOLS
from lfd_ros.ros.conversions import pose_from_msg, wrench_from_msg
from lfd_ros.ros.node import run_node, spin_until
from lfd_ros.ros.parameters import ParamSpec, declare_parameters
from lfd_ros.tasks import scene_names
from sim_bridge.sim.reflex import (FORCE_THRESHOLDS, TORQUE_THRESHOLDS, CollisionReflex,
                                   ExternalLoadEstimator)
from sim_bridge.sim.hand import SimulatedHand
from sim_bridge.sim.simulation import Simulation
from sim_bridge.sim.hand_law import HandGains

__all__ = ['SimNode', 'NODE', 'PARAMS', 'main']

NS = 1_000_000_000

NODE = 'lfd_sim'

PARAMS = {
    'scene': ParamSpec('empty', 'a registered scene (lfd_ros.tasks): empty, whiteboard, '
                       'watering, ...', choices=scene_names()),
    'tool': ParamSpec('', "tool on the flange (none, pen, watering_can); '' = the scene's "
                      '(its registry entry)', choices=('',) + tuple(TOOLS)),
    'mode': ParamSpec('realtime', 'realtime (the 1 kHz wall clock) or lockstep (one step '
                      'per command)', choices=('realtime', 'lockstep')),
    'initial_q': ParamSpec([], "initial joint angles, 7 values [rad]; [] = the scene's "
                           'home_q; run-time settable: used by the next sim/reset',
                           type='double_array', size=(0, 7)),
    'timestep': ParamSpec(0.001, 'physics time step [s]', 1e-4, 0.01),
    'joint_damping_scale': ParamSpec(1.0, 'scale of the joint viscous damping '
                                     '(robot_model.JOINT_DAMPING, Gaz et al. 2019) [-]',
                                     0.0, 100.0),
    'joint_friction_scale': ParamSpec(1.0, 'scale of the joint Coulomb friction '
                                      '(robot_model.JOINT_FRICTION, Gaz et al. 2019) [-]',
                                      0.0, 100.0),
    'ft_noise_force': ParamSpec(0.03, 'F/T force noise std [N]', 0.0, 10.0),
    'ft_noise_torque': ParamSpec(0.0015, 'F/T torque noise std [Nm]', 0.0, 1.0),
    'ft_bias': ParamSpec([0.0] * 6, 'offset of the compensated F/T output ft_sensor/wrench, 6 '
                       'values [N, Nm]', size=6),
    'ft_filter_cutoff': ParamSpec(60.0, "the F/T sensor's internal low-pass, 2 x first "
                                  'order [Hz]; 0 = raw', 0.0, 1000.0),
    'ft_output': ParamSpec('compensated', "F/T stream: compensated (ft_sensor/wrench, "
                           "lfd_ros's convention), raw (ft_raw_topic, as the Bota driver "
                           "publishes it) or both", choices=('compensated', 'raw', 'both')),
    'ft_raw_topic': ParamSpec('bus0/ft_sensor0/ft_sensor_readings/wrench',
                              'topic of the raw F/T stream (ft_output raw / both)'),
    'ft_raw_frame_id': ParamSpec('ft_sensor0', 'frame_id of the raw F/T stream (the '
                                 "sensor frame: URDF frame 'tool', flange axes)"),
    'ft_raw_offset': ParamSpec([0.8, -0.5, 1.5, 0.02, -0.015, 0.01],
                               'offset of the raw reading (an un-tared sensor), sensor '
                               'frame, 6 values [N, Nm]', size=6),
    'ft_inertia_compensation': ParamSpec(True, 'remove the tool\'s inertial wrench too '
                                         '(else its gravity only)'),
    'joint_position_noise': ParamSpec(0.0, 'std of the published joint angles [rad]',
                                      0.0, 0.1),
    'joint_velocity_noise': ParamSpec(0.0, 'std of the published joint velocities [rad/s]',
                                      0.0, 1.0),
    'seed': ParamSpec(0, 'noise seed (a lockstep run is deterministic per seed) [-]',
                      0, 2 ** 31 - 1),
    'joint_states_rate': ParamSpec(1000.0, 'joint_states rate [Hz], a divisor of the physics '
                                   'rate; 0 = off', 0.0, 10000.0),
    'ee_pose_rate': ParamSpec(1000.0, 'franka/ee_pose rate [Hz], 0 = off', 0.0, 10000.0),
    'wrench_rate': ParamSpec(1000.0, 'ft_sensor/wrench rate [Hz], 0 = off', 0.0, 10000.0),
    'clock_rate': ParamSpec(1000.0, '/clock rate [Hz] when publish_clock', 0.0, 10000.0),
    'publish_clock': ParamSpec(True, 'publish /clock and stamp with simulated time (else '
                               'wall time)'),
    'command_timeout': ParamSpec(0.01, 'realtime: a command older than this engages the '
                                 'hold (the reflex) [s]', 1e-4, 10.0),
    'lockstep_timeout': ParamSpec(0.1, 'lockstep: wall time before the state is '
                                  're-published [s]', 1e-3, 10.0),
    'teach_mode': ParamSpec(False, "gravity compensation + the person's hand (hand/* "
                            'intent, sim/hand_wrench push; run-time settable)'),
    'hand_wrench_timeout': ParamSpec(0.2, 'realtime teach mode: a hand wrench older than '
                                     'this is dropped [s]', 1e-3, 10.0),
    'frame_id': ParamSpec('base', 'frame of ee_pose and of the wrench axes'),
    'stats_period': ParamSpec(1.0, 'period of sim/stats and of the log line [s]',
                              0.05, 3600.0),
    'camera': ParamSpec('overview', 'sim/render camera (mujoco_model.CAMERAS: overview, '
                        'side, back, front, closeup)'),
    'render_width': ParamSpec(640, 'sim/render width [px]', 16, 1920),
    'render_height': ParamSpec(480, 'sim/render height [px]', 16, 1080),
    'render_path': ParamSpec('/tmp/lfd_sim.png', 'PNG file written by sim/render'),
    'hold_stiffness': ParamSpec([400.0, 400.0, 400.0, 400.0, 100.0, 60.0, 30.0],
                                'joint stiffness of the hold, 7 values [Nm/rad]', 0.0,
                                size=7),
    'hold_damping': ParamSpec([40.0, 40.0, 30.0, 30.0, 8.0, 5.0, 2.0],
                              'joint damping of the hold, 7 values [Nm s/rad]', 0.0, size=7),
    # realtime mode only: real-time settings of the stepping loop (names as in ros2_control)
    'thread_priority': ParamSpec(50, 'realtime mode: SCHED_FIFO priority of the stepping '
                                 'loop (and of the middleware threads that deliver its '
                                 'commands); 0 = normal scheduling', 0, 99),
    'cpu_affinity': ParamSpec([], 'realtime mode: CPUs of the stepping loop; [] = any', 0,
                              type='integer_array'),
    'lock_memory': ParamSpec(True, 'realtime mode: lock the pages the process touches in '
                             'RAM (mlockall MCL_ONFAULT: no page faults in the loop once '
                             'warm)'),
    'busy_wait': ParamSpec(False, 'realtime mode: spin to each step deadline instead of '
                           'sleeping (the core never idles: no wake-up latency, warm caches; '
                           'costs that core, and on a core shared with the controller the '
                           'loop needs a lower thread_priority than it)'),
    # the arm's collision reflex (sim_bridge.sim.reflex; libfranka's setDefaultBehavior)
    'collision_reflex': ParamSpec(False, 'estimate the external joint torques and TCP '
                                  'wrench from the model and stop the arm (brake + hold) '
                                  'when one exceeds its threshold, as the Franka does; '
                                  'event on reflex, cleared by reflex/recover'),
    'reflex.torque_thresholds': ParamSpec(list(TORQUE_THRESHOLDS), 'collision thresholds '
                                          'on the external joint torques, 7 values [Nm] '
                                          '(libfranka setDefaultBehavior)', 0.0, size=7),
    'reflex.force_thresholds': ParamSpec(list(FORCE_THRESHOLDS), 'collision thresholds on '
                                         'the external TCP wrench, x, y, z [N], rx, ry, rz '
                                         '[Nm] (libfranka setDefaultBehavior)', 0.0, size=6),
    'push.hold_stiffness': ParamSpec(3000.0, 'push/hold: stiffness of the hand that holds '
                                     'a body at a point [N/m]', 0.0, 1e5),
    'push.hold_damping': ParamSpec(100.0, 'push/hold: its damping [N s/m]', 0.0, 1e4),
    'reflex.filter_cutoff': ParamSpec(100.0, 'first-order low-pass of the external load '
                                      'estimate [Hz]; 0 = none', 0.0, 1000.0),
    'reflex.brake_stiffness': ParamSpec([40000.0, 40000.0, 40000.0, 40000.0, 8000.0,
                                         8000.0, 3000.0], 'joint spring that holds the arm where '
                                        'the reflex engaged, 7 values [Nm/rad]', 0.0, size=7),
    'reflex.brake_damping': ParamSpec([1500.0] * 4 + [300.0] * 3, 'joint damping the reflex adds to stop '
                                      'the arm, 7 values [Nm s/rad]', 0.0, size=7),
}
_HAND = HandGains()
#: the person's hand (teach mode): its impedance, and the stream of its intent
PARAMS.update({
    'hand_intent_timeout': ParamSpec(0.2, 'realtime teach mode: the hand lets go when its '
                                     'newest intent (hand/pose, hand/twist, hand/press) is '
                                     'older than this [s]', 1e-3, 10.0),
    'hand.k_pos': ParamSpec(_HAND.k_pos, 'hand stiffness [N/m] (a person\'s arm: a few '
                            'hundred to ~1000 N/m)', 0.0, 1e5),
    'hand.d_pos': ParamSpec(_HAND.d_pos, 'hand damping [N s/m]', 0.0, 1e4),
    'hand.k_rot': ParamSpec(_HAND.k_rot, 'hand rotational stiffness [Nm/rad]', 0.0, 1e4),
    'hand.d_rot': ParamSpec(_HAND.d_rot, 'hand rotational damping [Nm s/rad]', 0.0, 1e3),
    'hand.ki_pos': ParamSpec(_HAND.ki_pos, 'integral gain on the position error (slow '
                             'visual correction of offsets) [N/(m s)]', 0.0, 1e6),
    'hand.position_integral_limit': ParamSpec(_HAND.position_integral_limit,
                                              'clamp of the position integral [N]', 0.0, 1e3),
    'hand.force_ki': ParamSpec(_HAND.force_ki, 'integral gain on the felt press-force error '
                               '[1/s]', 0.0, 1e4),
    'hand.force_filter_time': ParamSpec(_HAND.force_filter_time, 'time constant of the felt '
                                        'contact force [s]', 0.0, 10.0),
    'hand.force_integral_limit': ParamSpec(_HAND.force_integral_limit,
                                           'clamp of the force integral [N]', 0.0, 1e3),
    'hand.contact_threshold': ParamSpec(_HAND.contact_threshold, 'felt force that counts as '
                                        'contact (the force integral runs) [N]', 0.0, 100.0),
    'hand.max_force': ParamSpec(_HAND.max_force, 'per-component clip of the hand force [N]',
                                0.0, 1e4),
    'hand.max_torque': ParamSpec(_HAND.max_torque, 'per-component clip of the hand torque '
                                 '[Nm]', 0.0, 1e3),
})
_RUNTIME = {'teach_mode', 'initial_q'}
#: realtime: the executor (services, parameters, timers) is served every this many steps
_SERVE_EVERY = 5
#: realtime: a loop that lags up to this much behind its wall-clock deadlines catches up
#: (steps back to back); beyond it, the lost time is dropped and counted as an overrun.
_MAX_LAG_NS = 250_000_000


def _taker(subscription):
    """``take()`` -> the newest message of ``subscription`` or None, without an executor.

    rclpy has no public take; this is what its executors do (``Subscription.handle``).
    """
    handle, msg_type, raw = subscription.handle, subscription.msg_type, subscription.raw

    def take():
        msg = None
        with handle:
            while True:                     # depth 1, but drain to be sure of the newest
                info = handle.take_message(msg_type, raw)
                if info is None:
                    return msg
                msg = info[0]
    return take


def _drainer(subscription):
    """``drain()`` -> take every queued message of ``subscription`` and pass each to its
    callback, without an executor (a stream of samples: all of them count)."""
    handle, msg_type, raw = subscription.handle, subscription.msg_type, subscription.raw
    callback = subscription.callback

    def drain():
        while True:
            with handle:
                info = handle.take_message(msg_type, raw)
            if info is None:
                return
            callback(info[0])
    return drain


class SimNode(Node):
    """MuJoCo simulation node; see the module docstring for its interface."""

    def __init__(self, **kwargs):
        super().__init__(NODE, **kwargs)
        p = declare_parameters(self, PARAMS)
        self.p = p
        # MuJoCo's warnings into this node's log (not into ./MUJOCO_LOG.TXT)
        mujoco.set_mju_user_warning(lambda text: self.get_logger().warn(f'MuJoCo: {text}'))
        scene = p['scene']
        q0 = None
        if p['initial_q']:
            q0 = finite_array('parameter initial_q', p['initial_q'], 7)
            if np.any(q0 < Q_LOWER) or np.any(q0 > Q_UPPER):
                raise ValueError(f'parameter initial_q: outside the joint limits: {q0}')
        self.sim = Simulation(
            scene, p['tool'] or None, q0=q0, timestep=p['timestep'],
            damping_scale=p['joint_damping_scale'], friction_scale=p['joint_friction_scale'],
            ft_noise=(p['ft_noise_force'], p['ft_noise_torque']),
            ft_bias=finite_array('parameter ft_bias', p['ft_bias'], 6),
            ft_inertia_compensation=p['ft_inertia_compensation'],
            ft_filter_cutoff=p['ft_filter_cutoff'], seed=p['seed'],
            ft_raw=p['ft_output'] != 'compensated',
            ft_raw_offset=finite_array('parameter ft_raw_offset', p['ft_raw_offset'], 6),
            hold_stiffness=finite_array('parameter hold_stiffness', p['hold_stiffness'], 7),
            hold_damping=finite_array('parameter hold_damping', p['hold_damping'], 7))
        self.sim.set_teach_mode(p['teach_mode'])
        self.lockstep = p['mode'] == 'lockstep'
        self.dt = float(p['timestep'])
        self.dt_ns = int(round(self.dt * NS))
        rate = 1.0 / self.dt
        self.div = {k: (max(1, int(round(rate / p[k + '_rate']))) if p[k + '_rate'] > 0 else 0)
                    for k in ('joint_states', 'ee_pose', 'wrench', 'clock')}
        self.div['raw_wrench'] = self.div['wrench'] if p['ft_output'] != 'compensated' else 0
        if p['ft_output'] == 'raw':
            self.div['wrench'] = 0
        if not p['publish_clock']:
            self.div['clock'] = 0
        self.sim_time_stamps = bool(p['publish_clock'])
        self.noise_rng = np.random.default_rng(p['seed'] + 1)
        self.step_count = 0
        self.counters = {'rejected_commands': 0, 'rejected_hand_wrenches': 0,
                         'stale_events': 0, 'republished': 0, 'overruns': 0}
        # latest inputs (zero-order hold) and their wall-clock arrival [ns, monotonic]
        self.command = np.zeros(7)
        self.command_time = None
        self.hand_time = None
        self._quat_prev = np.array([1.0, 0.0, 0.0, 0.0])
        self._quat = np.zeros(4)
        self._last_publish_wall = time.monotonic()
        self._stats_prev = (time.monotonic(), 0)
        self._renderer = None
        self._render_data = None
        self._make_messages()
        self._make_interfaces()
        self._make_reflex()
        self._make_hand()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.rt_settings = RealtimeSettings.from_params(p)
        self._timeout_ns = int(p['command_timeout'] * NS)
        self._hand_timeout_ns = int(p['hand_wrench_timeout'] * NS)
        self.rt_grant = None
        self._publish_state()
        if self.lockstep:
            period = 0.5 * p['lockstep_timeout']
            self.create_timer(period, self._lockstep_watchdog)
        self.get_logger().info(
            f"lfd_sim: scene={scene} tool={self.sim.tool} mode={p['mode']} "
            f"dt={self.dt * 1e3:g} ms teach_mode={self.sim.teach_mode} "
            f"clock={'sim' if self.sim_time_stamps else 'wall'}")

    # -- set-up ------------------------------------------------------------------
    def _make_messages(self):
        """Serialized state messages refilled in place each step (lfd_ros.ros.cdr: rclpy's
        message conversion would be a sizeable part of a step's cost)."""
        fid = self.p['frame_id']
        js = JointState()
        js.name = list(JOINT_NAMES)
        js.position, js.velocity, js.effort = [0.0] * 7, [0.0] * 7, [0.0] * 7

        def elem(field, i):
            return None, lambda m, v: getattr(m, field).__setitem__(i, v)

        self.w_js = MessageWriter(js, [elem(f, i) for f in ('position', 'velocity', 'effort')
                                       for i in range(7)], serialize_message,
                                  stamp=lambda m: m.header.stamp)
        self.w_pose = MessageWriter.pose_stamped(PoseStamped, fid, serialize_message)
        self.w_wrench = MessageWriter.wrench_stamped(WrenchStamped, fid, serialize_message)
        self.w_raw = MessageWriter.wrench_stamped(WrenchStamped, self.p['ft_raw_frame_id'],
                                                  serialize_message)
        self.w_clock = MessageWriter(Clock(), [], serialize_message, stamp=lambda m: m.clock)
        self._js_values = np.zeros(21)
        self._pose_values = np.zeros(7)
        self._div_active = dict(self.div)
        self._diverged_seen = 0
        self._listeners_checked = -10 ** 9

    def _make_interfaces(self):
        self.pub_js = self.create_publisher(JointState, 'joint_states', qos.STATE)
        # only the streams this configuration publishes have a publisher (so that another
        # node, lfd_robot_adapter say, can be the only one on franka/ee_pose)
        div = self.div
        self.pub_pose = (self.create_publisher(PoseStamped, 'franka/ee_pose', qos.STATE)
                         if div['ee_pose'] else None)
        self.pub_wrench = (self.create_publisher(WrenchStamped, 'ft_sensor/wrench', qos.STATE)
                           if div['wrench'] else None)
        self.pub_raw = (self.create_publisher(WrenchStamped, self.p['ft_raw_topic'], qos.STATE)
                        if div['raw_wrench'] else None)
        self.pub_clock = self.create_publisher(Clock, '/clock', qos.CLOCK)
        self.pub_stats = self.create_publisher(String, 'sim/stats', qos.LATCHED)
        # lockstep: every command (reliable) triggers a step, through the executor.
        # realtime: the stepping loop takes the newest command and hand wrench itself at
        # each step (best effort, depth 1: the newest wins, as a zero-order hold) from a
        # node that is in no executor, so no callback hand-over costs a step anything
        if self.lockstep:
            self.create_subscription(Float64MultiArray, 'franka/effort_command',
                                     self._on_command, qos.COMMAND, raw=True)
            self.create_subscription(WrenchStamped, 'sim/hand_wrench', self._on_hand_wrench,
                                     qos.INPUT)
            self._loop_node = None
        else:
            self._loop_node = rclpy.create_node('_lfd_sim_loop',
                                                namespace=self.get_namespace(),
                                                context=self.context)
            self._sub_cmd = self._loop_node.create_subscription(
                Float64MultiArray, 'franka/effort_command', self._on_command, qos.STATE,
                raw=True)
            self._sub_hand = self._loop_node.create_subscription(
                WrenchStamped, 'sim/hand_wrench', self._on_hand_wrench, qos.STATE)
        self.create_service(Trigger, 'sim/reset', self._on_reset)
        self.create_service(Trigger, 'sim/render', self._on_render)
        self.create_timer(self.p['stats_period'], self._publish_stats)

    def _on_set_parameters(self, params):
        for param in params:
            if param.name not in _RUNTIME:
                return SetParametersResult(successful=False, reason=(
                    f'{param.name} is read at start-up only; restart lfd_sim to change it'))
            if param.name == 'initial_q':
                try:
                    q0 = finite_array('parameter initial_q', param.value, 7)
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                if np.any(q0 < Q_LOWER) or np.any(q0 > Q_UPPER):
                    return SetParametersResult(successful=False, reason=(
                        f'initial_q outside the joint limits: {q0.tolist()}'))
        for param in params:
            if param.name == 'initial_q':
                # takes effect at the next sim/reset (the arm is not moved now)
                self.sim.q_initial = finite_array('parameter initial_q', param.value, 7)
                self.get_logger().info(f'initial_q = {np.round(self.sim.q_initial, 4).tolist()}'
                                       ' (used by the next sim/reset)')
            if param.name == 'teach_mode':
                self.sim.set_teach_mode(bool(param.value))
                self.sim.set_hold(False)
                self.get_logger().info(f'teach_mode = {bool(param.value)}')
        return SetParametersResult(successful=True)

    # -- inputs ------------------------------------------------------------------
    def _on_command(self, raw):
        try:
            tau = read_float64_array(raw)
            if tau.size != 7:
                raise ValueError(f'data: {tau.size} values, expected 7')
            if not np.isfinite(tau).all():
                raise ValueError('data: non-finite value')
        except (ValueError, TypeError) as exc:
            self.counters['rejected_commands'] += 1
            self.get_logger().warn(f'effort_command rejected ({exc}); '
                                   f"{self.counters['rejected_commands']} so far",
                                   throttle_duration_sec=1.0)
            return
        if self.lockstep and not self.sim.teach_mode:
            self._advance(tau)
            return
        self.command[:] = tau
        self.command_time = time.monotonic_ns()

    def _on_hand_wrench(self, msg):
        try:
            wrench = wrench_from_msg(msg)
        except (ValueError, TypeError) as exc:
            self.counters['rejected_hand_wrenches'] += 1
            self.get_logger().warn(f'hand_wrench rejected ({exc})', throttle_duration_sec=1.0)
            return
        if not self.sim.teach_mode:
            self.get_logger().warn('sim/hand_wrench ignored: teach_mode is off',
                                   throttle_duration_sec=5.0)
            return
        self.sim.set_hand_wrench(wrench)
        self.hand_time = time.monotonic_ns()
        if self.lockstep:
            self._advance(self.command)

    # -- stepping ----------------------------------------------------------------
    def _advance(self, tau):
        """One physics step with ``tau`` and the publication of the new state."""
        self.sim.step(tau)
        self.step_count += 1
        if self.reflex is not None:
            self._reflex_check()
        self._publish_state()

    def _lockstep_watchdog(self):
        if time.monotonic() - self._last_publish_wall > self.p['lockstep_timeout']:
            self.counters['republished'] += 1
            self._check_listeners()
            self._publish_state(clock_now=True)

    def run(self, executor, should_stop):
        """Spin: in lockstep as any node; in realtime the stepping loop itself, on this
        (the executor's) thread: at each absolute deadline take the newest command and
        hand wrench, step, publish; the executor (services, parameters, timers) is served
        every ``_SERVE_EVERY`` steps. One thread: the loop never waits for another thread
        to hand over the GIL or a lock, and a step costs no executor wake-up."""
        if self.lockstep:
            spin_until(executor, should_stop)
            return
        self.rt_grant = enter_realtime(self, executor, self.rt_settings, 'realtime loop')
        dt_ns, busy = self.dt_ns, self.p['busy_wait']
        take_cmd, take_hand = _taker(self._sub_cmd), _taker(self._sub_hand)
        deadline = time.monotonic_ns()
        k = 0
        while not should_stop():
            k += 1
            if k % _SERVE_EVERY == 0:
                if not self.context.ok():
                    break
                executor.spin_once(timeout_sec=0.0)
                for drain in self._hand_drains:   # the hand's intent (stamped, streamed
                    drain()                       # ahead: every few steps is enough)
            remaining = deadline - time.monotonic_ns()
            if remaining > 0:
                if busy:                      # keep the core awake to the deadline
                    while time.monotonic_ns() < deadline:
                        pass
                else:
                    time.sleep(remaining * 1e-9)
            elif remaining < -_MAX_LAG_NS:    # too far behind: give up catching up
                self.counters['overruns'] += 1
                deadline = time.monotonic_ns()
            deadline += dt_ns
            raw = take_cmd()
            if raw is not None:
                self._on_command(raw)
            hand = take_hand()
            if hand is not None:
                self._on_hand_wrench(hand)
            self._realtime_step(time.monotonic_ns())

    def _realtime_step(self, now):
        """One realtime step: zero-order hold of a fresh command, or the hold."""
        sim = self.sim
        fresh = (self.command_time is not None
                 and now - self.command_time <= self._timeout_ns)
        if sim.teach_mode:
            if self.hand_engaged:
                self._hand_realtime()
            elif self.hand_time is not None and now - self.hand_time > self._hand_timeout_ns:
                sim.set_hand_wrench(np.zeros(6))
        elif not fresh and not sim.holding:
            sim.set_hold(True)
            if self.command_time is not None:
                self.counters['stale_events'] += 1
                self.get_logger().warn(
                    f"effort_command stale (> {self.p['command_timeout'] * 1e3:g} ms): "
                    f"holding (event {self.counters['stale_events']})")
        elif fresh and sim.holding:
            sim.set_hold(False)
            self.get_logger().info('effort_command fresh again: hold released')
        sim.step(self.command if fresh else None)
        self.step_count += 1
        if self.reflex is not None:
            self._reflex_check()
        self._publish_state()

    # -- the person's hand (teach mode) -----------------------------------------------
    # The hand's spring-damper runs here at the physics rate (sim_bridge.sim.hand); only
    # its intent arrives, as stamped streams rendered by stamp. In lockstep the physics
    # steps as far as every stream has intent (strictly before the newest stamp, so a
    # stream that pauses stops the sim at exactly that stamp), in realtime the hand holds
    # the last intent and lets go when it is older than hand_intent_timeout.
    def _make_hand(self):
        p = self.p
        self.hand = SimulatedHand(HandGains(**{k[5:]: p[k] for k in PARAMS
                                               if k.startswith('hand.')}))
        self.hand_engaged = False
        self._hand_newest_ns = [-1, -1, -1]            # pose, twist, press
        self._hand_intent_timeout_ns = int(p['hand_intent_timeout'] * NS)
        self._hand_quat = np.zeros(4)
        self._hand_quat_prev = np.array([1.0, 0.0, 0.0, 0.0])
        self._hand_let_go = False
        self.counters.update(rejected_hand_intent=0, hand_steps=0, hand_stale_events=0)
        node = self if self.lockstep else self._loop_node
        subs = [node.create_subscription(PoseStamped, 'hand/pose', self._on_hand_pose,
                                         qos.SETPOINT),
                node.create_subscription(TwistStamped, 'hand/twist', self._on_hand_twist,
                                         qos.SETPOINT),
                node.create_subscription(WrenchStamped, 'hand/press', self._on_hand_press,
                                         qos.SETPOINT)]
        self.create_subscription(Bool, 'hand/engaged', self._on_hand_engaged, qos.LATCHED)
        # realtime: the stepping loop takes every intent sample itself (not only the newest)
        self._hand_drains = [] if self.lockstep else [_drainer(s) for s in subs]

    def _hand_stamp_ns(self):
        """Stamp of the current state (the clock of the intent stamps) [ns]."""
        if self.sim_time_stamps:
            return self.step_count * self.dt_ns
        return self.get_clock().now().nanoseconds

    def _hand_reject(self, topic, exc):
        self.counters['rejected_hand_intent'] += 1
        self.get_logger().warn(f'{topic} rejected ({exc}); '
                               f"{self.counters['rejected_hand_intent']} so far",
                               throttle_duration_sec=1.0)

    def _hand_push(self, key, msg, values, push):
        st = msg.header.stamp
        t_ns = st.sec * NS + st.nanosec
        push(t_ns * 1e-9, *values, self._hand_stamp_ns() * 1e-9)
        if t_ns > self._hand_newest_ns[key]:
            self._hand_newest_ns[key] = t_ns
        if self.lockstep:
            self._hand_advance()

    def _on_hand_pose(self, msg):
        try:
            pos, quat = pose_from_msg(msg)
        except (ValueError, TypeError) as exc:
            return self._hand_reject('hand/pose', exc)
        self._hand_push(0, msg, (pos, quat), self.hand.intent.push_pose)

    def _on_hand_twist(self, msg):
        t = msg.twist
        v = np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y,
                      t.angular.z])
        if not np.isfinite(v).all():
            return self._hand_reject('hand/twist', 'twist: non-finite value')
        self._hand_push(1, msg, (v,), self.hand.intent.push_twist)

    def _on_hand_press(self, msg):
        try:
            w = wrench_from_msg(msg)
        except (ValueError, TypeError) as exc:
            return self._hand_reject('hand/press', exc)
        self._hand_push(2, msg, (w[:3],), self.hand.intent.push_press)

    def _on_hand_engaged(self, msg):
        on = bool(msg.data)
        if on and not self.hand_engaged:
            self.hand.reset()                  # a new grip: no integrals, no velocity yet
            self._hand_let_go = False
        if not on and self.hand_engaged:
            self.hand.intent.clear()
            self._hand_newest_ns[:] = [-1, -1, -1]
            self.sim.set_hand_wrench(np.zeros(6))
        self.hand_engaged = on
        self.get_logger().info(f'hand/engaged = {on}')
        if self.lockstep:
            self._hand_advance()

    def _hand_apply(self, t_ns):
        """Hand wrench for the current state (stamp t_ns) into the simulation."""
        sim = self.sim
        quat = sim.tcp_quaternion(self._hand_quat)
        if quat @ self._hand_quat_prev < 0.0:
            quat *= -1.0
        self._hand_quat_prev[:] = quat
        pos = sim.tcp_position()
        t = t_ns * 1e-9
        self.hand.observe(t, pos, quat)
        sim.set_hand_wrench(self.hand.wrench(t, pos, quat, sim.wrench))
        self.counters['hand_steps'] += 1

    def _hand_advance(self):
        """Lockstep: step while the intent covers the current state (stamp < newest)."""
        if not (self.hand_engaged and self.sim.teach_mode):
            return
        newest = min(self._hand_newest_ns)
        t_ns = self._hand_stamp_ns()
        while t_ns < newest:
            self._hand_apply(t_ns)
            self._advance(self.command)
            t_ns = self._hand_stamp_ns()

    def _hand_realtime(self):
        """Realtime: apply the hand from the newest intent, or let go if it is stale."""
        t_ns = self._hand_stamp_ns()
        newest = min(self._hand_newest_ns)
        if newest >= 0 and t_ns - newest <= self._hand_intent_timeout_ns:
            self._hand_let_go = False
            self._hand_apply(t_ns)
        elif not self._hand_let_go:
            self._hand_let_go = True
            self.sim.set_hand_wrench(np.zeros(6))
            self.counters['hand_stale_events'] += 1
            self.get_logger().warn(
                f"hand intent stale (> {self.p['hand_intent_timeout'] * 1e3:g} ms): the "
                'hand lets go')

    # -- outputs -----------------------------------------------------------------
    def _publish_state(self, clock_now=False):
        """The state's streams at their rates; ``clock_now`` (the lockstep watchdog's
        re-publication): /clock too, whatever its rate -- a node that missed the newest
        best-effort /clock (a busy machine drops some) would otherwise wait for a step
        that waits for it (the other streams stay on their grids)."""
        k = self.step_count
        sim = self.sim
        if self.sim_time_stamps:
            t_ns = k * self.dt_ns
        else:
            t_ns = self.get_clock().now().nanoseconds
        if k >= self._listeners_checked + 100:   # who listens, refreshed every 100 steps
            self._check_listeners()
        div = self._div_active
        if div['clock'] and (k % div['clock'] == 0 or clock_now):
            self.pub_clock.publish(self.w_clock.write((), t_ns))
        if div['wrench'] and k % div['wrench'] == 0:
            self.pub_wrench.publish(self.w_wrench.write(sim.wrench, t_ns))
        if div['raw_wrench'] and k % div['raw_wrench'] == 0:
            self.pub_raw.publish(self.w_raw.write(sim.sensor.raw, t_ns))
        if div['ee_pose'] and k % div['ee_pose'] == 0:
            quat = sim.tcp_quaternion(self._quat)
            if quat @ self._quat_prev < 0.0:
                quat *= -1.0
            self._quat_prev[:] = quat
            v = self._pose_values
            v[:3] = sim.tcp_position()
            v[3:6] = quat[1:]                    # ROS order x, y, z, w
            v[6] = quat[0]
            self.pub_pose.publish(self.w_pose.write(v, t_ns))
        if div['joint_states'] and k % div['joint_states'] == 0:
            v = self._js_values
            q, dq = v[:7], v[7:14]
            q[:] = sim.q
            dq[:] = sim.dq
            if self.p['joint_position_noise'] > 0.0:
                q += self.p['joint_position_noise'] * self.noise_rng.standard_normal(7)
            if self.p['joint_velocity_noise'] > 0.0:
                dq += self.p['joint_velocity_noise'] * self.noise_rng.standard_normal(7)
            v[14:] = sim.tau_motor
            self.pub_js.publish(self.w_js.write(v, t_ns))
        if sim.n_diverged != self._diverged_seen:
            self._diverged_seen = sim.n_diverged
            self.get_logger().error(f'simulation diverged (NaN / huge acceleration): reset to '
                                    f'the initial configuration ({sim.n_diverged} so far)')
        self._last_publish_wall = time.monotonic()

    def _check_listeners(self):
        """Publish only topics somebody subscribes to (a new subscriber is served within
        100 steps, or at once by the lockstep watchdog); joint_states always goes out."""
        self._listeners_checked = self.step_count
        for key, pub in (('wrench', self.pub_wrench), ('ee_pose', self.pub_pose),
                         ('clock', self.pub_clock), ('raw_wrench', self.pub_raw)):
            if pub is None:
                continue
            self._div_active[key] = self.div[key] if pub.get_subscription_count() else 0

    def stats(self):
        """Counters and rates as a dict (also published on sim/stats)."""
        now = time.monotonic()
        t_prev, k_prev = self._stats_prev
        rate = (self.step_count - k_prev) / max(now - t_prev, 1e-9)
        self._stats_prev = (now, self.step_count)
        return dict(self.counters, steps=self.step_count, sim_time=self.sim.time,
                    step_rate_hz=round(rate, 1), realtime_factor=round(rate * self.dt, 4),
                    mode=self.p['mode'], holding=self.sim.holding,
                    teach_mode=self.sim.teach_mode, clipped_commands=self.sim.n_clipped,
                    diverged=self.sim.n_diverged, reflex_active=self.sim.braking,
                    reflex_events=self.reflex.count if self.reflex else 0,
                    realtime=self.rt_grant.as_dict() if self.rt_grant else None)

    def _publish_stats(self):
        s = self.stats()
        self.pub_stats.publish(String(data=json.dumps(s)))
        self.get_logger().debug(json.dumps(s))

    # -- external push and collision reflex -------------------------------------------
    def _make_reflex(self):
        """The push input, the reflex topic and service (always there; the estimate and
        the reflex only with collision_reflex)."""
        p = self.p
        self.counters['rejected_pushes'] = 0
        self.create_subscription(WrenchStamped, 'push', self._on_push, qos.INPUT)
        self.create_subscription(PointStamped, 'push/hold', self._on_push_hold, qos.INPUT)
        self.pub_reflex = self.create_publisher(DiagnosticStatus, 'reflex', qos.LATCHED)
        self.create_service(Trigger, 'reflex/recover', self._on_recover)
        self.reflex = None
        self.estimator = None
        if p['collision_reflex']:
            self.reflex = CollisionReflex(
                finite_array('parameter reflex.torque_thresholds',
                             p['reflex.torque_thresholds'], 7),
                finite_array('parameter reflex.force_thresholds',
                             p['reflex.force_thresholds'], 6))
            self.estimator = ExternalLoadEstimator(self.dt, p['reflex.filter_cutoff'])
            self.sim.enable_estimator(self.estimator)
            self._brake_damping = finite_array('parameter reflex.brake_damping',
                                               p['reflex.brake_damping'], 7)
            self._brake_stiffness = finite_array('parameter reflex.brake_stiffness',
                                                 p['reflex.brake_stiffness'], 7)
        self._publish_reflex(None)

    def _on_push(self, msg):
        """``push``: a wrench [N, Nm] in base axes at the origin of the body named by
        header.frame_id, held until the next message (zero ends it)."""
        try:
            wrench = wrench_from_msg(msg)
            self.sim.set_push(msg.header.frame_id, wrench)
        except (ValueError, TypeError) as exc:
            self.counters['rejected_pushes'] += 1
            self.get_logger().warn(f'push rejected (header.frame_id / wrench: {exc}); '
                                   f"{self.counters['rejected_pushes']} so far",
                                   throttle_duration_sec=1.0)

    def _on_push_hold(self, msg):
        """``push/hold``: a hand holds the body header.frame_id at the point [m, base]
        (a spring-damper, push.hold_*), until a message with a NaN point lets go."""
        pt = np.array([msg.point.x, msg.point.y, msg.point.z])
        try:
            self.sim.set_push_hold(msg.header.frame_id, None if np.isnan(pt).any() else pt,
                                   self.p['push.hold_stiffness'], self.p['push.hold_damping'])
        except (ValueError, KeyError) as exc:
            self.counters['rejected_pushes'] += 1
            self.get_logger().warn(f'push/hold rejected (header.frame_id: {exc})',
                                   throttle_duration_sec=1.0)

    def _reflex_check(self):
        sim = self.sim
        if sim.teach_mode:              # guiding by hand: pushes are what it is for
            return
        ev = self.reflex.check(self.estimator.tau_ext, self.estimator.wrench, sim.time)
        if ev is None:
            return
        sim.set_brake(True, self._brake_damping, self._brake_stiffness)
        self.get_logger().error(f"collision reflex: {ev['message']} at t = "
                                f"{ev['stamp']:.3f} s: arm braked and held (reflex/recover "
                                'clears it)')
        self._publish_reflex(ev)

    def _publish_reflex(self, event):
        msg = DiagnosticStatus(name='reflex', hardware_id=self.get_fully_qualified_name())
        if event is None:
            msg.level = DiagnosticStatus.OK
            msg.message = 'no reflex' if self.reflex is None or self.reflex.event is None \
                else f"recovered from: {self.reflex.event['message']}"
            msg.values = [KeyValue(key='stamp', value=repr(float(self.sim.time)))]
        else:
            msg.level = DiagnosticStatus.ERROR
            msg.message = event['message']
            msg.values = [KeyValue(key=k, value=str(event[k]) if k == 'trigger'
                                   else repr(event[k]))
                          for k in ('trigger', 'index', 'value', 'threshold', 'stamp')]
        self.pub_reflex.publish(msg)

    def _on_recover(self, request, response):
        if self.reflex is None:
            response.success = True
            response.message = 'collision_reflex is off: nothing to recover'
            return response
        ok, text = self.reflex.recover(self.estimator.tau_ext, self.estimator.wrench)
        if ok and self.sim.braking:
            self.sim.set_brake(False)
            self.get_logger().info(f'reflex/recover: {text}')
            self._publish_reflex(None)
        response.success, response.message = ok, text
        return response

    # -- services ----------------------------------------------------------------
    def _on_reset(self, request, response):
        self.sim.reset()
        self.command[:] = 0.0
        self.command_time = None
        self._publish_state()
        response.success = True
        response.message = f'reset to q = {np.round(self.sim.q, 4).tolist()}'
        return response

    def _on_render(self, request, response):
        from sim_bridge.sim.render import OffscreenRenderer, RenderingUnavailable, write_png
        p = self.p
        try:
            if self._renderer is None:
                self._renderer = OffscreenRenderer(self.sim.model, p['render_width'],
                                                   p['render_height'])
                self._render_data = mujoco.MjData(self.sim.model)
            mujoco.mj_copyData(self._render_data, self.sim.model, self.sim.data)
            image = self._renderer.render(self._render_data, p['camera'])
            write_png(p['render_path'], image)
        except (RenderingUnavailable, ValueError, OSError) as exc:
            response.success = False
            response.message = str(exc)
            self.get_logger().error(f'sim/render failed: {exc}')
            return response
        response.success = True
        response.message = p['render_path']
        return response

    def on_exit(self):
        """At shutdown (lfd_ros.ros.node)."""
        self.stop()

    def stop(self):
        """Free the renderer and the loop's node (the realtime loop ends with the spin)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._loop_node is not None:
            self._loop_node.destroy_node()
            self._loop_node = None


def main(args=None):
    run_node(SimNode, args, name=NODE)


if __name__ == '__main__':
    main()
