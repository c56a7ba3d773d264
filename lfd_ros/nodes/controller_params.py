"""The parameters of lfd_controller (node ``controller``): the schema and what is built from it.

:mod:`lfd_ros.nodes.controller` declares these; ``config/controller.yaml`` is generated
from them (``python -m lfd_ros.ros.parameters``); the control law's own settings come from
:class:`lfd_ros.core.control.config.LawConfig`.
"""
import numpy as np

from lfd_ros.core.config import param_specs
from lfd_ros.core.control.config import LawConfig
from lfd_ros.core.control.law import HybridForceImpedanceLaw, selection_matrix
from lfd_ros.ros.parameters import ParamSpec
from lfd_ros.nodes.controller_safety import SAFETY_PARAMS

__all__ = ['NODE', 'PARAMS', 'PARAMS_SOURCE', 'RUNTIME_PARAMS', 'JOINT_NAMES',
           'task_tool_selection', 'nullspace_posture', 'build_law', 'set_parameters']

NODE = 'controller'
# the simulated arm's joints, robot_model.JOINT_NAMES (robot_model imports Pinocchio, which
# this module imports only inside the node; test/test_crisp.py checks the two agree)
JOINT_NAMES = tuple(f'panda_joint{i}' for i in range(1, 8))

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
        3000.0, 'stiffness setpoints are clamped to this largest translational eigenvalue '
        '[N/m] (eigenvectors kept, counted; limits.enabled)', 0.0, 1e5),
    'stiffness_max_rotational': ParamSpec(
        300.0, 'stiffness setpoints are clamped to this largest rotational eigenvalue '
        '[Nm/rad] (counted; limits.enabled)', 0.0, 1e4),
    # the safety layer near a person (lfd_ros.nodes.controller_safety, docs/safety.md)
    **SAFETY_PARAMS,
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
    'joint_names': ParamSpec(list(JOINT_NAMES), 'joints read by name from the joint '
                             "states, in the robot model's order (the torques are "
                             "published in this order); franka_ros2: fr3_joint1..7",
                             size=len(JOINT_NAMES)),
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
    'tick_backend': ParamSpec(
        'python', 'what runs the 1 kHz tick: c = a C thread on rcl (lfd_ros/ros/'
        '_rtcontroller.c: takes the joint states and F/T readings, publishes the torques, no '
        'Python on the way), python = the rclpy tick (the reference), auto = c where it is '
        'built (else python, with a warning)', choices=('auto', 'c', 'python')),
    # real-time settings of the tick thread, named as ros2_control's controller manager
    # names them (a refused one gives a warning and the node runs on; README "Real-time")
    'thread_priority': ParamSpec(50, 'SCHED_FIFO priority of the thread that runs the tick '
                                 '(and of the middleware threads that deliver its '
                                 'messages); 0 = normal scheduling', 0, 99),
    'cpu_affinity': ParamSpec([], 'CPUs of the tick thread; [] = any', 0,
                              type='integer_array'),
    'lock_memory': ParamSpec(True, 'lock the pages the process touches in RAM (mlockall '
                             'MCL_ONFAULT: no page faults in the tick once warm)'),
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
PARAMS_SOURCE = ('lfd_ros.nodes.controller_params.PARAMS; the control law\'s from '
                 'lfd_ros.core.control.config.LawConfig')
#: Parameters that may be changed while the node runs (the others need a restart).
RUNTIME_PARAMS = ('selection', 'force_feedback.kp', 'force_feedback.ki', 'watchdog_timeout',
                  'constraint_frame')


# -- what the node builds from its parameters -------------------------------------------
def task_tool_selection(task, tool, selection):
    """The tool and S flags (6,) from the parameters ``task``, ``tool``, ``selection``:
    those given, else the registered task's, else 'none' and all 0."""
    selection = list(selection)
    if task:
        from lfd_ros.tasks import get_task
        try:
            entry = get_task(task)
        except ValueError as exc:
            raise ValueError(f'controller: parameter task: {exc}') from None
        tool = tool or entry.tool
        selection = selection or list(entry.selection)
    return tool or 'none', selection or [0] * 6


def nullspace_posture(posture, task, n_joints):
    """The null-space posture [rad] (n,): the task's home for 'home'; zeros for 'initial'
    (the node replaces them with the first joint state)."""
    if posture == 'home':
        from lfd_ros.tasks import home_q
        return home_q(task or 'empty')
    if posture != 'initial':
        raise ValueError("controller: nullspace_posture must be 'initial' or 'home'")
    return np.zeros(n_joints)


def build_law(config, selection=(0, 0, 0, 0, 0, 0), q_nullspace=None, constraint_frame=None):
    """The law of lfd_controller for a :class:`LawConfig`: the robot model's joint count
    and friction (:mod:`lfd_ros.core.robot_model`), ``q_nullspace`` the posture,
    ``constraint_frame`` (w, x, y, z) the frame of S (None: base axes)."""
    from lfd_ros.core import robot_model as rm   # Pinocchio: imported only when built
    return HybridForceImpedanceLaw(
        config, n_joints=len(rm.JOINT_NAMES), selection=selection_matrix(selection),
        q_nullspace=q_nullspace, friction_coulomb=rm.JOINT_FRICTION,
        friction_viscous=rm.JOINT_DAMPING, constraint_frame=constraint_frame)


def _set_parameter(node, name, value):
    """One runtime parameter into the node's law and reference (ValueError: refused)."""
    if name == 'selection':
        node.law.set_selection(value)
        node._ensure_ft_subscription()
    elif name in ('force_feedback.kp', 'force_feedback.ki'):
        v = np.asarray(value, float)
        if v.size != 6 or not np.all(np.isfinite(v)) or np.any(v < 0):
            raise ValueError('needs 6 non-negative values')
        pi = node.law.force_pi
        (pi.kp if name.endswith('kp') else pi.ki)[:] = v
        pi.reset()
    elif name == 'watchdog_timeout':
        node.timeout = float(value)
        node.ref.set_timeout(node.timeout)
    elif name == 'constraint_frame':
        # takes effect at once, as selection does: the frame stream is dropped
        node.frame_default = node._frame_param(list(value))
        node.ref.reset_frame(node.frame_default)


def set_parameters(node, params):
    """lfd_controller's parameter callback: the RUNTIME_PARAMS change at once (between two
    ticks of the C tick thread, which waits meanwhile); the others are refused."""
    from rcl_interfaces.msg import SetParametersResult
    from lfd_ros.nodes import controller_rt
    for p in params:
        if p.name not in RUNTIME_PARAMS:
            return SetParametersResult(successful=False, reason=(
                f'{p.name} is read at start-up; runtime changes: {", ".join(RUNTIME_PARAMS)}'))
        try:
            with controller_rt.guard(node.rt):
                _set_parameter(node, p.name, p.value)
                controller_rt.parameter_set(node, p.name)
            node.params[p.name] = p.value
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=f'{p.name}: {exc}')
    return SetParametersResult(successful=True)
