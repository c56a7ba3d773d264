"""lfd_controller's C tick thread (``tick_backend: c``): the wiring of
:mod:`lfd_ros.ros._rtcontroller` (compiled from lfd_ros/ros/_rtcontroller.c and
lfd_ros/core/control/csrc/) into :class:`lfd_ros.nodes.controller.ControllerNode`.

The C thread takes the joint states and F/T readings itself and publishes the torques;
the node hands it the setpoints (after the safety layer's clamps and the one-commander
check), runtime parameter changes and the reflex state, and reads its counters and tick
times for the stats. The Python tick stays the reference and the fallback: without the
compiled module (no C compiler, or no rcl headers at build time) the node warns and runs
it. docs/realtime.md ("The C tick thread").
"""
import contextlib
import ctypes
import glob
import os

import numpy as np
import rclpy  # noqa: F401 - loads librcl and the middleware the C module links against

from lfd_ros.core.control.law import SC_SLOTS

__all__ = ['available', 'why_unavailable', 'mujoco_handles', 'tcp_pose', 'config_for', 'RtTick',
           'backend', 'guard', 'parameter_set', 'refresh']

try:
    from lfd_ros.ros import _rtcontroller
    _IMPORT_ERROR = None
except ImportError as exc:            # not built: the Python tick runs (with a warning)
    _rtcontroller = None
    _IMPORT_ERROR = str(exc)


def available():
    return _rtcontroller is not None


def why_unavailable():
    return _IMPORT_ERROR


_MJ_FUNCTIONS = ('mj_kinematics', 'mj_comPos', 'mj_crb', 'mj_comVel', 'mj_rne', 'mj_mulM',
                 'mj_jacBody')


def mujoco_handles(urdf, body='tcp'):
    """The controller's own MuJoCo copy of the robot model for the C tick.

    ``urdf``: the text RobotModel was built from (robot_model.build_urdf). Returns
    ``(keep, handles)``: ``keep`` must outlive every use of the addresses; ``handles``
    maps the fields of csrc/mjmodel.h's ``lfd_mjmodel`` to addresses (the model, the data,
    MuJoCo's functions, mjData's qpos / qvel / xpos / xmat) and ``body`` to the TCP body's
    index. Raises ValueError when the model is not the 7-joint arm.
    """
    import mujoco                      # node-side only (the sim's library)
    model = mujoco.MjSpec.from_string(urdf).compile()
    data = mujoco.MjData(model)
    if model.nq != 7 or model.nv != 7:
        raise ValueError(f'C tick model: {model.nq} positions / {model.nv} velocities in the '
                         'URDF, expected the 7 arm joints')
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if bid < 0:
        raise ValueError(f'C tick model: no body {body!r} in the URDF')
    libs = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), 'libmujoco.so*')))
    if not libs:
        raise ValueError('C tick model: libmujoco not found beside the mujoco package')
    lib = ctypes.CDLL(libs[0])        # already loaded by mujoco: the same library
    handles = {'m': model._address, 'd': data._address, 'body': int(bid)}
    for name in _MJ_FUNCTIONS:
        handles[name] = ctypes.cast(getattr(lib, name), ctypes.c_void_p).value
    for name in ('qpos', 'qvel', 'xpos', 'xmat'):
        arr = getattr(data, name)
        if arr.dtype != np.float64 or not arr.flags.c_contiguous:
            raise ValueError(f'C tick model: mjData.{name} is not contiguous float64')
        handles[name] = arr.ctypes.data
    return (model, data, lib), handles


def tcp_pose(urdf, q):
    """The TCP pose (position [m], quaternion (w, x, y, z)) at q [rad] by the C tick's model:
    where the C tick holds the arm it starts on (rounding-apart from Pinocchio's; a test
    that needs the very value the tick holds takes it from here)."""
    import mujoco
    from lfd_ros.core import quaternion as Q
    (model, data, _), h = mujoco_handles(urdf)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    return data.xpos[h['body']].copy(), np.array(Q.from_matrix1(
        data.xmat[h['body']].reshape(3, 3).tolist()))


def _f64(values, shape=None):
    a = np.ascontiguousarray(values, dtype=np.float64)
    return a.reshape(shape) if shape else a


def config_for(node, model_handles):
    """The C tick's configuration from a :class:`ControllerNode` (its parameters, law,
    reference settings and safety layer), as ``_rtcontroller.Controller`` reads it. The
    arrays ``k_initial`` and ``pp`` are the law's own (read by the fallback path), so a
    selection change reaches the C tick."""
    g, law, sf = node._p, node.law, node.safety
    jt = sf.joints
    return {
        'dt_nominal': node.dt_nominal, 'timeout': node.timeout,
        'ft_sync_timeout': g('ft_sync_timeout'),
        'setpoint_sync_timeout': g('setpoint_sync_timeout'),
        'arrival': int(node.ref.arrival), 'arrival_ramp': g('interpolation.arrival_ramp'),
        'max_extrapolation': g('interpolation.max_extrapolation'),
        'max_gap': g('interpolation.max_gap'),
        'stamp_tolerance': g('interpolation.stamp_tolerance'),
        'k_default': _f64(node.k_default).ravel(), 'frame_default': _f64(node.frame_default),
        'use_twist': int(node._use_twist), 'feedforward_cutoff': g('feedforward_filter_cutoff'),
        'posture_initial': int(node.posture == 'initial'),
        'ft_stream': int(bool(np.any(law.s))), 'tank_initial': law.tank.initial,
        'k_initial': law.k_initial, 'pp': law._pp,
        'max_error': sf.max_error[0], 'max_angle': sf.max_error[1],
        'max_speed': sf.limiter.max_speed, 'max_angular_speed': sf.limiter.max_angular_speed,
        'max_accel': sf.max_accel[0], 'max_angular_accel': sf.max_accel[1],
        'q_lower': _f64(jt.q_lower), 'q_upper': _f64(jt.q_upper), 'v_max': _f64(jt.v_max),
        'joint_band': jt.band, 'joint_repulsion': jt.max_torque,
        'joint_velocity_fraction': jt.fraction, 'joint_damping': jt.gain,
        'joint_onset': jt.onset,
        'torque_limits': _f64(law.torque_limits),
        'joint_names': list(node.joint_names), 'model': model_handles,
    }



def _type_support(msg_type):
    cls = msg_type.__class__
    if cls._TYPE_SUPPORT is None:
        cls.__import_type_support__()
    return cls._TYPE_SUPPORT


def command_template(msg_type, serialize, n=7):
    """(serialized Float64MultiArray with n values, byte offset of its first value)."""
    sentinel = [1234.5 + i for i in range(n)]
    raw = serialize(msg_type(data=sentinel))
    offset = raw.find(np.asarray(sentinel, '<f8').tobytes())
    if offset < 0:
        raise ValueError('command template: data not found in the serialized message')
    return raw, offset


class RtTick:
    """The C tick thread of a node: its handle (``ctl``), what it must keep alive, and the
    node-side helpers (setpoints in, counters out)."""

    KINDS = {'pose': 0, 'wrench': 1, 'stiffness': 2, 'frame': 3}

    def __init__(self, node, io=True):
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from rclpy.serialization import serialize_message
        self.node = node
        self._keep, handles = mujoco_handles(node.model.urdf)
        if node.law._ws is None:
            raise ValueError('the compiled law is not bound')
        node.law.sync_state_slots()
        self.config = config_for(node, handles)
        g = node._p
        io_cfg = None
        if io:
            tmpl, offset = command_template(Float64MultiArray, serialize_message)
            io_cfg = {
                'owner': node.handle, 'node': node.handle.pointer,
                'context': node.context.handle.pointer,
                'joint_state': (g('joint_state_topic'), _type_support(JointState), False, 1),
                'ft': ('ft_sensor/wrench', _type_support(WrenchStamped), False, 8),
                'command': (g('command_topic'), _type_support(Float64MultiArray),
                            g('command_reliability') == 'reliable', 1, tmpl, offset)}
        self.ctl = _rtcontroller.Controller(self.config, node.law._ws.table(), io_cfg)
        self._law_ws = node.law._ws       # the table's arrays live as long as this

    def push(self, key, stamp, values, wall):
        """A setpoint (a pose as (position, quaternion)); the track's status."""
        return self.ctl.push(self.KINDS[key], stamp, _f64(np.hstack(values)).ravel(), wall)

    def command(self, name, values=()):
        self.ctl.command(name, _f64(values))

    def locked(self):
        return _Locked(self.ctl)

    def close(self):
        self.ctl.close()


class _Locked:
    def __init__(self, ctl):
        self.ctl = ctl

    def __enter__(self):
        self.ctl.lock()

    def __exit__(self, *exc):
        self.ctl.unlock()


_JS_ERRORS = {1: 'not a JointState of this encoding', 2: 'a configured joint is missing',
              3: 'position / velocity not one value per name', 4: 'non-finite value'}
_TICK_COUNTS = ('rejected_joint_state', 'rejected_ft', 'saturated_ticks', 'nonfinite_ticks',
                'tank_scaled_ticks', 'clock_jumps', 'repeated_states', 'stale_ft_ticks')
_SYNC_COUNTS = ('ft_sync_waits', 'ft_sync_timeouts', 'setpoint_sync_waits',
                'setpoint_sync_timeouts')
_SAFETY_COUNTS = ('speed_limited_ticks', 'clipped_pose_ticks', 'joint_limit_ticks',
                  'reflex_ticks')


def refresh(node, rt):
    """The C tick's counters, clock and tick times into the node's dicts and TickStats (what
    ControllerStats reports), and its events into the node's log."""
    counts, durations, ends = rt.ctl.stats()
    for keys, target in ((_TICK_COUNTS, node.counts), (_SYNC_COUNTS, node.sync.counts),
                         (_SAFETY_COUNTS, node.safety.counts),
                         (tuple(node.ref.counts), node.ref.counts)):
        for k in keys:
            target[k] = counts[k]
    for d, e in zip(durations, ends):
        node.stats.add(d, e)
    node.t_now = counts['t_now']
    node.law.tank.energy = float(node.law._sc[SC_SLOTS.index('tank')])
    log, ev = node.get_logger(), counts['events']
    pos = np.round(counts['tcp_position'], 4).tolist()
    if ev & 1:
        log.info(f'first joint state: holding pose {pos}')
    if ev & 32:
        log.info(f'setpoints active at t = {node.t_now:.3f} s')
    if ev & 2:
        log.warn(f'clock jumped back to t = {node.t_now:.3f} s: setpoints dropped, holding '
                 'the measured pose')
    if ev & 4:
        log.warn(f'watchdog: setpoints stale ({counts["watchdog_past"]:.3f} s past the newest '
                 f'one, > {node.timeout} s); holding the measured pose {pos}')
    if ev & 8:
        log.error('non-finite torque: fell back to gravity compensation')
    if ev & 16:
        log.warn(f'rejected joint state on {node.joint_state_topic}: '
                 f'{_JS_ERRORS.get(counts["last_js_error"], "?")} '
                 f'({counts["rejected_joint_state"]} so far)')


def backend(node, choice):
    """The node's C tick (:class:`RtTick`), or None for the Python tick: ``choice`` is the
    ``tick_backend`` parameter (c: refuse to start without it; auto: warn and fall back)."""
    if choice == 'python':
        return None
    why = why_unavailable() if not available() else (
        None if node._bound else 'the compiled law lfd_ros.core.control._fastlaw is not built')
    if why is None:
        try:
            rt = RtTick(node)
        except ValueError as exc:
            why = str(exc)
        else:   # its counters and events (the log lines) at 10 Hz, not only with the stats
            node.create_timer(0.1, lambda: refresh(node, rt))
            return rt
    if choice == 'c':
        raise ValueError(f'controller: tick_backend c: {why} (reinstall lfd_ros with a C '
                         'compiler; tick_backend python runs the Python tick)')
    node.get_logger().warn(f'tick_backend auto: the C tick thread is not available ({why}); '
                           'running the Python tick')
    return None


def guard(rt):
    """A context in which the node may change the law's arrays: the C tick waits."""
    return contextlib.nullcontext() if rt is None else rt.locked()


def parameter_set(node, name):
    """After a runtime parameter changed the node (:func:`controller_params.set_parameters`,
    under :func:`guard`): what the C tick keeps itself."""
    rt = node.rt
    if rt is None:
        return
    if name == 'selection':
        rt.command('filter_reset')
        rt.command('ft_stream', [float(node.sync.ft_stream)])
    elif name == 'watchdog_timeout':
        rt.command('timeout', [node.timeout])
    elif name == 'constraint_frame':
        rt.command('frame_default', node.frame_default)
