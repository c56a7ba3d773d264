"""lfd_controller's C tick thread (tick_backend c) against the Python tick (the reference).

Two ControllerNodes in one process, one per backend, get the same serialized joint states,
F/T readings and setpoints through the same handlers; every command the Python tick
publishes must be published by the C tick, torque for torque. The C tick is driven
directly (its thread is not started; the node's setpoint handlers feed it as in the node).
The script: a moving arm, pose setpoints 20 ms ahead at 100 Hz with stiffness and wrench
setpoints, a far setpoint (the speed limit and the error clip act), setpoints that stop
(the watchdog), a state repeated, a clock jump back, malformed and non-finite states, a
reflex, runtime parameter changes, and in lockstep the deferred ticks.
"""
import os
import shutil

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, QuaternionStamped, WrenchStamped
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from lfd_ros.core.robot_model import JOINT_NAMES, RobotModel
from lfd_ros.experiment.processes import pick_domain_id
from lfd_ros.io.params import config_dir, load_params
from lfd_ros.nodes import controller_rt
from lfd_ros.nodes.controller import ControllerNode
from lfd_ros.ros.conversions import fill_pose_msg, fill_wrench_msg
from lfd_ros.tasks import HOME_Q

needs_c = pytest.mark.skipif(not controller_rt.available(),
                             reason=f'C tick not built: {controller_rt.why_unavailable()}')


def test_the_c_tick_is_built_where_there_is_a_compiler():
    if shutil.which('gcc') is None and shutil.which('cc') is None:
        pytest.skip('no C compiler: the Python tick runs')
    assert controller_rt.available(), controller_rt.why_unavailable()


@pytest.fixture(scope='module')
def context():
    ctx = Context()
    rclpy.init(context=ctx, domain_id=pick_domain_id(os.getpid() + 17))
    yield ctx
    rclpy.shutdown(context=ctx)


def make_node(context, backend, params):
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    overrides.append(Parameter('tick_backend', value=backend))
    node = ControllerNode(context=context, parameter_overrides=overrides)
    return node


def js_bytes(t, q, dq, names=JOINT_NAMES):
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = int(np.floor(t)), int(round((t % 1) * 1e9))
    if m.header.stamp.nanosec >= 1_000_000_000:
        m.header.stamp.sec += 1
        m.header.stamp.nanosec -= 1_000_000_000
    m.name = list(names)
    m.position = [float(v) for v in q]
    m.velocity = [float(v) for v in dq]
    return serialize_message(m)


def stamped(msg, t):
    msg.header.stamp.sec = int(np.floor(t))
    msg.header.stamp.nanosec = min(int(round((t - np.floor(t)) * 1e9)), 999_999_999)
    msg.header.frame_id = 'base'
    return msg


class Pair:
    """The two nodes and what each published."""

    def __init__(self, context, params):
        self.py = make_node(context, 'python', params)
        self.c = make_node(context, 'c', params)
        assert self.c.rt is not None
        self.wall = 100.0
        self.py.sync.clock = lambda: self.wall
        self.out_py, self.out_c = [], []
        self.py._publish = lambda tau, t0: self.out_py.append(np.array(tau, float))

    def _c(self, commands):
        self.out_c.extend(np.array(t) for t in commands)

    def state(self, raw):
        self.py.on_joint_state(raw)
        self._c(self.c.rt.ctl.state(raw, self.wall))

    def ft(self, msg):
        self.py.on_ft(msg)
        self._c(self.c.rt.ctl.ft(serialize_message(msg), self.wall))

    def setpoint(self, handler, msg):
        getattr(self.py, handler)(msg)
        getattr(self.c, handler)(msg)
        if handler == 'on_desired_pose':           # what the C thread does on the wake-up
            self._c(self.c.rt.ctl.resume(self.wall))

    def reflex(self, error):
        msg = DiagnosticStatus(level=DiagnosticStatus.ERROR if error else DiagnosticStatus.OK,
                               message='test')
        for nd in (self.py, self.c):
            nd.safety.on_reflex(msg)

    def set(self, name, value):
        p = [Parameter(name, value=value)]
        for nd in (self.py, self.c):
            assert nd.set_parameters(p)[0].successful

    def compare(self):
        assert len(self.out_py) == len(self.out_c), (len(self.out_py), len(self.out_c))
        assert self.out_py, 'nothing was published'
        diff = max(float(np.max(np.abs(a - b))) for a, b in zip(self.out_py, self.out_c))
        assert diff < 1e-9, diff
        return diff

    def close(self):
        for nd in (self.c, self.py):
            if nd.rt is not None:
                nd.rt.close()
            nd.destroy_node()


def run_script(pair, tool, rng, lockstep=False, steps=3000, send_stamps=False):
    """``send_stamps``: setpoints stamped when sent (crisp's publishers, arrival timing),
    not 20 ms ahead (lfd_playback)."""
    rm = RobotModel(tool)
    q0 = np.asarray(HOME_Q['drawing' if tool == 'pen' else 'watering'], float)
    rm.update(q0, np.zeros(7))
    p0, quat0 = rm.tcp_position.copy(), rm.tcp_quaternion.copy()
    t0 = 5.0
    dt = 0.001
    k = np.diag([800.0, 800.0, 800.0, 30.0, 30.0, 30.0])
    for i in range(steps):
        t = t0 + i * dt
        pair.wall += 0.0004 if not lockstep else 0.0002
        # the arm: a slow wave in every joint, with noise (a recorded state is never smooth)
        q = q0 + 0.05 * np.sin(2.0 * np.pi * 0.5 * (t - t0) + np.arange(7)) \
            + rng.normal(0, 1e-5, 7)
        dq = 0.05 * np.pi * np.cos(2.0 * np.pi * 0.5 * (t - t0) + np.arange(7)) \
            + rng.normal(0, 1e-4, 7)
        if i == 1200:                       # the same state again
            pair.state(js_bytes(t - dt, q, dq))
        if 1300 <= i < 1310:                # other joints beside the arm's, in another order
            order = [6, 2, 0, 5, 1, 4, 3]
            names = ['panda_finger_joint1'] + [JOINT_NAMES[j] for j in order]
            pair.state(js_bytes(t, np.r_[0.04, q[order]], np.r_[0.0, dq[order]], names))
            continue
        if i == 1500:                       # malformed: a joint missing; then non-finite
            pair.state(js_bytes(t, q[:6], dq[:6], JOINT_NAMES[:6]))
            bad = q.copy()
            bad[2] = np.nan
            pair.state(js_bytes(t, bad, dq))
        if i == 2600:                       # a clock jump back (a simulation reset)
            t0 -= 3.0
            t = t0 + i * dt
        if i % 10 == 0 and not 1700 <= i < 2100:      # setpoints stop for 0.4 s
            ts = t if send_stamps else t + 0.02
            pos = p0 + np.array([0.0, 0.1 * np.sin(0.5 * (ts - t0)), 0.0])
            if 800 <= i < 900:
                pos = pos + np.array([0.0, 0.0, 0.3])    # a far setpoint: limited, clipped
            msg = stamped(PoseStamped(), ts)
            fill_pose_msg(msg, pos, quat0)
            pair.setpoint('on_desired_pose', msg)
            if i % 50 == 0:
                ks = Float64MultiArray(data=(k * (1.0 + 0.2 * np.sin(t))).ravel().tolist())
                pair.setpoint('on_stiffness', ks)
            if tool == 'pen' and i % 20 == 0:
                w = stamped(WrenchStamped(), ts)
                fill_wrench_msg(w, [5.0 + np.sin(t), 0, 0, 0, 0, 0])
                pair.setpoint('on_desired_wrench', w)
        if tool == 'pen' and 500 <= i < 1400 and i % 20 == 0:   # a constraint frame stream
            a = 0.2 * np.sin(2.0 * (t - t0))
            f = stamped(QuaternionStamped(), t + 0.02)
            f.quaternion.z, f.quaternion.w = float(np.sin(a / 2)), float(np.cos(a / 2))
            pair.setpoint('on_constraint_frame', f)
        if i == 1000:
            pair.set('watchdog_timeout', 0.2)
        if i == 2350 and tool == 'pen':     # S and its frame changed at run time
            pair.set('selection', [1, 1, 0, 0, 0, 0])
            pair.set('constraint_frame', [0.0, 0.0, float(np.sin(0.1)), float(np.cos(0.1))])
        if i in (2400, 2450):               # the arm's collision reflex, and its release
            pair.reflex(i == 2400)
        if i == 2300 and tool == 'pen':
            pair.set('force_feedback.kp', [1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        if tool == 'pen' and not (lockstep and 400 <= i < 420):   # F/T, one step behind
            f = stamped(WrenchStamped(), t - dt)
            fill_wrench_msg(f, [4.0 + rng.normal(0, 0.2), rng.normal(0, 0.1), 0, 0, 0, 0.01])
            pair.ft(f)
        if not 2200 <= i < 2207:            # seven states lost: dt is clamped
            pair.state(js_bytes(t, q, dq))


PARAMS = {
    'watering': lambda: load_params(os.path.join(config_dir(), 'controller_watering.yaml'),
                                    'controller') | {'task': 'watering'},
    'drawing': lambda: load_params(os.path.join(config_dir(), 'controller_drawing.yaml'),
                                   'controller'),
}


@needs_c
@pytest.mark.parametrize('task,tool,lockstep,timing', [
    ('watering', 'watering_can', False, 'stamp'), ('drawing', 'pen', False, 'stamp'),
    ('drawing', 'pen', True, 'stamp'), ('watering', 'watering_can', True, 'arrival')])
def test_the_c_tick_publishes_the_python_ticks_torques(context, task, tool, lockstep, timing):
    params = PARAMS[task]()
    params.update({'thread_priority': 0, 'lock_memory': False,
                   'interpolation.timing': timing})
    if lockstep:
        params.update(load_params(os.path.join(config_dir(), 'controller_lockstep.yaml'),
                                  'controller'))
    pair = Pair(context, params)
    try:
        run_script(pair, tool, np.random.default_rng(5), lockstep, send_stamps=timing == 'arrival')
        pair.compare()
        # every counter alike, and the script reached the branches it is there for
        controller_rt.refresh(pair.c, pair.c.rt)
        for a, b in ((pair.py.counts, pair.c.counts), (pair.py.ref.counts, pair.c.ref.counts),
                     (pair.py.safety.counts, pair.c.safety.counts),
                     (pair.py.sync.counts, pair.c.sync.counts)):
            assert a == b
        for key in ('repeated_states', 'clock_jumps', 'rejected_joint_state'):
            assert pair.c.counts[key] > 0, key
        for key in ('speed_limited_ticks', 'clipped_pose_ticks', 'reflex_ticks'):
            assert pair.c.safety.counts[key] > 0, key
        assert pair.c.ref.counts['watchdog_trips'] > 0
        if tool == 'pen':
            assert pair.c.ref.counts['setpoints_frame'] > 0
        if lockstep and tool == 'pen':
            assert pair.c.sync.counts['ft_sync_waits'] > 0
            assert pair.c.counts['stale_ft_ticks'] > 0
        if lockstep and timing == 'arrival':
            assert pair.c.sync.counts['setpoint_sync_waits'] > 0
    finally:
        pair.close()
