"""The C port of the controller's per-tick safety layer and LowPassFilter
(lfd_ros/core/control/csrc/safety.c) against the Python it ports: clip_norm,
clip_pose_error, SpeedLimiter, JointLimitTerm (control/safety.py), ControllerSafety's
reference / torque / hold (nodes/controller_safety.py) and LowPassFilter
(control/components.py). The same seeded sequences go into both; outputs, flags and
counters must agree to 1e-12, and below every threshold the inputs must pass through
bit for bit on both sides.
"""
import ctypes
import math
from ctypes import POINTER, byref, c_double, c_int, c_int64, c_void_p
from types import SimpleNamespace

import numpy as np
import pytest
from cbuild import DOUBLES, build

from lfd_ros.core import quaternion as Q
from lfd_ros.core.control.components import LowPassFilter
from lfd_ros.core.control.safety import JointLimitTerm, clip_norm, clip_pose_error
from lfd_ros.core.limits import JOINT_VELOCITY_LIMITS, Q_LOWER, Q_UPPER, TORQUE_LIMITS
from lfd_ros.nodes.controller_safety import SAFETY_PARAMS, ControllerSafety

NJ = 7
ATOL = 1e-12
D3, D4, D6, DJ = c_double * 3, c_double * 4, c_double * 6, c_double * NJ


class Limiter(ctypes.Structure):
    _fields_ = [('max_speed', c_double), ('max_angular_speed', c_double),
                ('position', D3), ('quaternion', D4), ('velocity', D6),
                ('initialized', c_int), ('limited', c_int * 2)]


class JointTerm(ctypes.Structure):
    _fields_ = [('n', c_int), ('enabled', c_int), ('n_active', c_int),
                ('band', c_double), ('max_torque', c_double), ('gain', c_double),
                ('q_lower', DJ), ('q_upper', DJ), ('v_on', DJ), ('gains', DJ), ('tau', DJ)]


class Params(ctypes.Structure):
    _fields_ = [('max_error', c_double), ('max_angle', c_double),
                ('max_speed', c_double), ('max_angular_speed', c_double),
                ('max_accel', c_double), ('max_angular_accel', c_double),
                ('n', c_int), ('q_lower', DJ), ('q_upper', DJ), ('v_max', DJ),
                ('joint_band', c_double), ('joint_repulsion', c_double),
                ('joint_velocity_fraction', c_double), ('joint_damping', c_double),
                ('joint_onset', c_double), ('torque_limits', DJ)]


class Safety(ctypes.Structure):
    _fields_ = [('limiter', Limiter), ('max_error', c_double), ('max_angle', c_double),
                ('max_accel', c_double), ('max_angular_accel', c_double),
                ('joints', JointTerm), ('pos', D3), ('quat', D4),
                ('speed_limited_ticks', c_int64), ('clipped_pose_ticks', c_int64),
                ('joint_limit_ticks', c_int64)]


class Lowpass(ctypes.Structure):
    _fields_ = [('dim', c_int), ('initialized', c_int), ('cutoff', c_double),
                ('y', c_double * 7)]


@pytest.fixture(scope='module')
def lib():
    lib = build(['safety.c'])
    lib.lfd_clip_norm.argtypes = [DOUBLES, c_int, c_double]
    lib.lfd_clip_pose_error.argtypes = [DOUBLES] * 4 + [c_double, c_double, DOUBLES, DOUBLES]
    lib.lfd_joint_limit_init.argtypes = [POINTER(JointTerm), c_int, DOUBLES, DOUBLES, DOUBLES,
                                         c_double, c_double, c_double, c_double, c_double,
                                         c_void_p]
    lib.lfd_joint_limit_torque.argtypes = [POINTER(JointTerm), DOUBLES, DOUBLES]
    lib.lfd_joint_limit_torque.restype = c_void_p
    lib.lfd_safety_init.argtypes = [POINTER(Safety), POINTER(Params)]
    lib.lfd_safety_hold.argtypes = [POINTER(Safety), DOUBLES, DOUBLES]
    lib.lfd_safety_reference.argtypes = [POINTER(Safety), DOUBLES, DOUBLES, DOUBLES, DOUBLES,
                                         c_void_p, c_void_p, c_double]
    lib.lfd_safety_torque.argtypes = [POINTER(Safety), DOUBLES, DOUBLES, DOUBLES, DOUBLES]
    lib.lfd_lowpass_init.argtypes = [POINTER(Lowpass), c_int, c_double]
    lib.lfd_lowpass_reset.argtypes = [POINTER(Lowpass), c_void_p]
    lib.lfd_lowpass_update.argtypes = [POINTER(Lowpass), DOUBLES, c_double]
    lib.lfd_lowpass_update.restype = c_void_p
    return lib


def arr(c_array):
    return np.array(c_array[:], dtype=float)


def ptr(a):
    """c_void_p argument of an optional float64 array (None: NULL)."""
    if a is None:
        return None
    assert a.dtype == np.float64 and a.flags.c_contiguous
    return a.ctypes.data


def same_bits(a, b):
    return np.asarray(a, float).tobytes() == np.asarray(b, float).tobytes()


def close(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    if not (a.shape == b.shape and np.abs(a - b).max() <= ATOL):   # NaN fails too
        np.testing.assert_allclose(a, b, rtol=0, atol=ATOL)


def test_struct_mirrors(lib):
    for i, t in enumerate((Limiter, JointTerm, Params, Safety, Lowpass)):
        assert lib.lfd_safety_sizeof(i) == ctypes.sizeof(t), t.__name__


def unit_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


# -- clip_norm, clip_pose_error, JointLimitTerm on their own --------------------------------
def test_clip_norm(lib):
    rng = np.random.default_rng(1)
    limits = [0.0, -1.0, math.inf, math.nan, 1e-300, 0.5, 1.0, 2.0, 10.0]
    for i in range(400):
        n = int(rng.integers(1, 8))
        v = rng.normal(size=n) * rng.choice([1e-3, 1.0, 5.0])
        lim = limits[i % len(limits)]
        a, b = v.copy(), v.copy()
        ca = clip_norm(a, lim)
        cb = lib.lfd_clip_norm(b, n, lim)
        assert bool(ca) == bool(cb)
        if ca:
            close(a, b)
        else:
            assert same_bits(a, v) and same_bits(b, v)
    # the boundary (a norm equal to the limit is not clipped) and non-finite vectors
    for v, lim in (([3.0, 4.0, 0.0], 5.0), ([0.0, 0.0, 0.0], 1.0), ([math.nan, 0.0, 1.0], 1.0),
                   ([math.nan, 0.0, 1.0], math.inf), ([math.inf, 0.0, 1.0], 1.0),
                   ([math.inf, 0.0, 1.0], math.inf), ([1.0, 2.0, 3.0], math.nan)):
        a, b = np.array(v), np.array(v)
        with np.errstate(invalid='ignore'):
            ca = clip_norm(a, lim)
        assert bool(ca) == bool(lib.lfd_clip_norm(b, 3, lim)), (v, lim)
        assert same_bits(a, b), (v, lim)


@pytest.mark.parametrize('scale', [0.01, 0.3, 3.0])
def test_clip_pose_error(lib, scale):
    rng = np.random.default_rng(int(scale * 100))
    qs, qds = unit_quats(rng, 300), unit_quats(rng, 300)
    hits = [0, 0]
    for i in range(300):
        p = rng.normal(size=3)
        pd = p + scale * rng.normal(size=3)
        q = qs[i]
        # small rotations for a small scale, any for a large one (and both signs of q_d)
        qd = Q.normalize(Q.multiply(Q.quat_from_rotvec(scale * rng.normal(size=3)), q))
        qd = qd * rng.choice([-1.0, 1.0]) if scale < 1 else qds[i]
        me, ma = rng.choice([0.1, math.inf, 0.0]), rng.choice([0.5, math.inf, 0.0])
        op, oq = np.zeros(3), np.zeros(4)
        ct, cr = clip_pose_error(p, q, pd, qd, me, ma, op, oq)
        cp, cq = np.zeros(3), np.zeros(4)
        c = lib.lfd_clip_pose_error(p, q, pd, qd, me, ma, cp, cq)
        assert (bool(c & 1), bool(c & 2)) == (ct, cr)
        hits[0] += ct
        hits[1] += cr
        close(op, cp)
        close(oq, cq)
        if not ct:
            assert same_bits(cp, pd) and same_bits(op, pd)
        if not cr:
            assert same_bits(cq, qd) and same_bits(oq, qd)
    if scale < 0.1:   # every error below its limit
        assert hits == [0, 0]
    else:             # the case is meaningful: clipped sometimes, not always
        assert 0 < hits[0] < 300 and 0 < hits[1] < 300


@pytest.mark.parametrize('kw', [
    {}, {'torque_limits': TORQUE_LIMITS}, {'band': 0.0, 'gain': 0.0},
    {'band': 0.2, 'max_torque': 3.0, 'fraction': 0.5, 'gain': 7.0, 'onset': 0.9,
     'torque_limits': TORQUE_LIMITS * 0.5},
    {'band': 0.0, 'torque_limits': TORQUE_LIMITS}, {'gain': 0.0}])
def test_joint_limit_term(lib, kw):
    py = JointLimitTerm(Q_LOWER, Q_UPPER, JOINT_VELOCITY_LIMITS, **kw)
    full = dict(band=0.1, max_torque=5.0, fraction=0.8, gain=20.0, onset=0.75,
                torque_limits=None)
    full.update(kw)
    tl = full.pop('torque_limits')
    c = JointTerm()
    assert lib.lfd_joint_limit_init(
        byref(c), NJ, Q_LOWER, Q_UPPER, JOINT_VELOCITY_LIMITS, full['band'],
        full['max_torque'], full['fraction'], full['gain'], full['onset'],
        ptr(None if tl is None else np.ascontiguousarray(tl, float))) == 0
    assert bool(c.enabled) == py.enabled
    assert same_bits(arr(c.v_on), py.v_on) and same_bits(arr(c.gains), py.gains)
    assert c.n_active == 0
    rng = np.random.default_rng(7)
    for q, dq in joint_sequence(rng, 300):
        tp = py.torque(q, dq)
        tc = np.ctypeslib.as_array(
            ctypes.cast(lib.lfd_joint_limit_torque(byref(c), q, dq), POINTER(c_double)),
            (NJ,))
        assert c.n_active == py.n_active
        close(tp, tc)
        if py.n_active == 0:
            assert same_bits(tc, np.zeros(NJ))


def test_joint_limit_init_rejects_n(lib):
    z = np.zeros(NJ)
    for n in (0, NJ + 1):
        assert lib.lfd_joint_limit_init(byref(JointTerm()), n, z, z, z, 0.1, 5.0, 0.8, 20.0,
                                        0.75, None) == -1


def joint_sequence(rng, n, mode='mixed'):
    """(q, dq) pairs: in the middle and slow, or near / beyond both limits and fast."""
    mid, half = 0.5 * (Q_LOWER + Q_UPPER), 0.5 * (Q_UPPER - Q_LOWER)
    for i in range(n):
        if mode == 'quiet':
            q = mid + 0.5 * half * rng.uniform(-1, 1, NJ)
            dq = 0.5 * JOINT_VELOCITY_LIMITS * rng.uniform(-1, 1, NJ)
        else:
            q = mid + half * rng.uniform(-0.9, 0.9, NJ)
            near = rng.random(NJ) < 0.3
            side = rng.random(NJ) < 0.5
            # within 0.15 rad of a limit, inside or beyond it
            off = rng.uniform(-0.05, 0.15, NJ)
            q = np.where(near, np.where(side, Q_LOWER + off, Q_UPPER - off), q)
            dq = JOINT_VELOCITY_LIMITS * rng.uniform(-1.1, 1.1, NJ)
            if i % 10 == 0:
                dq[:] = 0.0
                q[:] = mid
        yield q, dq


# -- ControllerSafety ----------------------------------------------------------------------
def mapped(values, torque_limits):
    """The C parameters: ControllerSafety.__init__'s limits.enabled mapping."""
    on, g = values['limits.enabled'], values.get
    inf = math.inf
    p = Params()
    p.max_error, p.max_angle = ((g('limits.max_pose_error'), g('limits.max_orientation_error'))
                                if on else (inf, inf))
    p.max_speed = g('limits.max_speed') if on else 0.0
    p.max_angular_speed = g('limits.max_angular_speed') if on else 0.0
    p.max_accel, p.max_angular_accel = (
        (g('limits.max_acceleration'), g('limits.max_angular_acceleration')) if on
        else (0.0, 0.0))
    p.n = NJ
    p.q_lower[:], p.q_upper[:], p.v_max[:] = Q_LOWER, Q_UPPER, JOINT_VELOCITY_LIMITS
    p.joint_band = g('limits.joint_band') if on else 0.0
    p.joint_repulsion = g('limits.joint_repulsion')
    p.joint_velocity_fraction = g('limits.joint_velocity_fraction')
    p.joint_damping = g('limits.joint_velocity_damping') if on else 0.0
    p.joint_onset = 0.75
    p.torque_limits[:] = torque_limits
    return p


def make_pair(lib, **overrides):
    values = {k: s.default for k, s in SAFETY_PARAMS.items()}
    values.update({'limits.' + k: v for k, v in overrides.items()})
    values.update({'reflex_topic': '', 'desired_pose_topic': 'p', 'desired_wrench_topic': 'w',
                   'stiffness_topic': 's', 'constraint_frame_topic': 'f'})
    node = SimpleNamespace(k_max=(3000.0, 300.0),
                           law=SimpleNamespace(torque_limits=TORQUE_LIMITS),
                           create_timer=lambda *a: None, create_subscription=lambda *a: None)
    py = ControllerSafety(node, values.__getitem__)
    p = mapped(values, TORQUE_LIMITS)
    # the mapping above is the Python's (a change of __init__'s shows here)
    assert (p.max_error, p.max_angle) == tuple(py.max_error)
    assert (p.max_speed, p.max_angular_speed) == (py.limiter.max_speed,
                                                  py.limiter.max_angular_speed)
    assert (p.max_accel, p.max_angular_accel) == tuple(py.max_accel)
    assert (p.joint_band, p.joint_damping) == (py.joints.band, py.joints.gain)
    c = Safety()
    assert lib.lfd_safety_init(byref(c), byref(p)) == 0
    assert same_bits(arr(c.joints.gains), py.joints.gains)
    assert same_bits(arr(c.joints.v_on), py.joints.v_on)
    assert bool(c.joints.enabled) == py.joints.enabled
    return py, c


def counters(c):
    return {'speed_limited_ticks': c.speed_limited_ticks,
            'clipped_pose_ticks': c.clipped_pose_ticks,
            'joint_limit_ticks': c.joint_limit_ticks}


def py_counters(py):
    return {k: py.counts[k] for k in ('speed_limited_ticks', 'clipped_pose_ticks',
                                      'joint_limit_ticks')}


def reference_sequence(rng, n, mode):
    """(measured pose, reference pose, twist, accel, dt, hold?) per tick. ``jump``: the
    reference jumps (far, any rotation) every ~40 ticks, the feed-forward sometimes huge,
    the measured pose lags; ``creep``: the reference moves well below the speed limits,
    the feed-forward within its limits and the measured pose near it (nothing limited)."""
    p, q = np.array([0.4, 0.0, 0.5]), np.array([0.0, 1.0, 0.0, 0.0])
    mp, mq = p.copy(), q.copy()
    for i in range(n):
        if mode == 'jump':
            dt = 1e-3 * rng.uniform(0.5, 3.0) if i % 17 else rng.choice([0.0, 1e-3, 0.05])
            if i % 40 == 1:
                p = p + rng.uniform(-0.5, 0.5, 3)
                q = unit_quats(rng, 1)[0]
            twist = rng.normal(size=6) * rng.choice([0.01, 1.0, 10.0])
            accel = rng.normal(size=6) * rng.choice([0.1, 10.0, 100.0])
            # the measured pose follows the reference slowly
            mp = mp + 0.02 * (p - mp) + 1e-3 * rng.normal(size=3)
            mq = Q.slerp(mq, q if np.dot(mq, q) >= 0 else -q, 0.02)
            hold = rng.random() < 0.02
        else:
            dt = 1e-3 * rng.uniform(0.8, 1.5)
            p = p + 0.1 * dt * rng.uniform(-1, 1, 3)          # <= 0.17 m/s per axis
            q = Q.normalize(Q.multiply(Q.quat_from_rotvec(0.3 * dt * rng.uniform(-1, 1, 3)),
                                       q))
            q = q * (-1.0 if i % 7 == 0 else 1.0)              # either sign of the same
            twist = np.concatenate([0.1 * rng.uniform(-1, 1, 3), 0.3 * rng.uniform(-1, 1, 3)])
            accel = np.concatenate([3.0 * rng.uniform(-1, 1, 3), 5.0 * rng.uniform(-1, 1, 3)])
            mp = p + 0.01 * rng.uniform(-1, 1, 3)
            mq = Q.normalize(Q.multiply(Q.quat_from_rotvec(0.05 * rng.uniform(-1, 1, 3)), q))
            hold = False
        yield mp.copy(), np.array(mq, float), p.copy(), np.array(q, float), twist, accel, \
            float(dt), hold


@pytest.mark.parametrize('mode', ['jump', 'creep'])
@pytest.mark.parametrize('with_twist', [True, False])
@pytest.mark.parametrize('enabled', [True, False])
def test_reference(lib, mode, with_twist, enabled):
    py, c = make_pair(lib, enabled=enabled)
    rng = np.random.default_rng(2 * with_twist + enabled)
    lim = c.limiter
    n_limited = 0
    for mp, mq, pd, qd, twist, accel, dt, hold in reference_sequence(rng, 300, mode):
        m = SimpleNamespace(tcp_position=mp, tcp_quaternion=mq)
        if hold:
            py.hold(m)
            lib.lfd_safety_hold(byref(c), mp, mq)
        tp = ap = tc = ac = None
        if with_twist:
            tp, ap, tc, ac = twist.copy(), accel.copy(), twist.copy(), accel.copy()
        py.reference(m, pd.copy(), qd.copy(), tp, ap, dt)
        lib.lfd_safety_reference(byref(c), mp, mq, pd.copy(), qd.copy(), ptr(tc), ptr(ac), dt)
        lt, lr = py.limiter.limited
        assert (bool(lim.limited[0]), bool(lim.limited[1])) == (lt, lr)
        assert bool(lim.initialized) == py.limiter.initialized
        close(arr(lim.position), py.limiter.position)
        close(arr(lim.quaternion), py.limiter.quaternion)
        close(arr(lim.velocity), py.limiter.velocity)
        close(arr(c.pos), py.pos)
        close(arr(c.quat), py.quat)
        if with_twist:
            close(tc, tp)
            close(ac, ap)
        assert counters(c) == py_counters(py)
        n_limited += lt or lr
        if not lt:   # a reference within reach is taken as is
            assert same_bits(arr(lim.position), pd)
        if not lr:
            assert same_bits(arr(lim.quaternion), qd)
        if mode == 'creep' or not enabled:
            # nothing limited or clipped: every input passes through, bit for bit
            assert not (lt or lr)
            assert same_bits(arr(c.pos), pd) and same_bits(arr(c.quat), qd)
            if with_twist:
                assert same_bits(tc, twist) and same_bits(ac, accel)
    if mode == 'creep' or not enabled:
        assert counters(c) == {'speed_limited_ticks': 0, 'clipped_pose_ticks': 0,
                               'joint_limit_ticks': 0}
    else:
        # the case is meaningful: limited often, not always, and the pose error clipped
        assert 20 < n_limited < 290
        assert c.clipped_pose_ticks > 20


@pytest.mark.parametrize('mode', ['mixed', 'quiet'])
@pytest.mark.parametrize('enabled', [True, False])
def test_torque(lib, mode, enabled):
    py, c = make_pair(lib, enabled=enabled)
    rng = np.random.default_rng(3)
    n_active = 0
    for q, dq in joint_sequence(rng, 300, mode):
        # the law's torque, sometimes at its limits (the sum is clipped)
        tau = TORQUE_LIMITS * rng.uniform(-1.02, 1.02, NJ)
        tp = py.torque(q, dq, tau, TORQUE_LIMITS)
        tc = tau.copy()
        added = lib.lfd_safety_torque(byref(c), q, dq, tc, TORQUE_LIMITS)
        assert bool(added) == (tp is not tau)
        assert c.joints.n_active == getattr(py.joints, 'n_active', 0)
        close(arr(c.joints.tau)[:NJ], py.joints.tau)
        close(tc, tp)
        if not added:
            assert same_bits(tc, tau)
        else:
            assert np.all(np.abs(tc) <= TORQUE_LIMITS)
        assert counters(c) == py_counters(py)
        n_active += bool(added)
    if mode == 'quiet' or not enabled:
        assert n_active == 0 and c.joint_limit_ticks == 0
    else:
        assert 50 < n_active < 300


def test_safety_init_rejects_n(lib):
    p = Params()
    p.n = NJ + 1
    assert lib.lfd_safety_init(byref(Safety()), byref(p)) == -1


# -- LowPassFilter -------------------------------------------------------------------------
@pytest.mark.parametrize('cutoff', [10.0, 1000.0, 0.0, -1.0, math.inf, math.nan])
@pytest.mark.parametrize('dim', [6, 3])
def test_lowpass(lib, cutoff, dim):
    py = LowPassFilter(dim, cutoff)
    c = Lowpass()
    assert lib.lfd_lowpass_init(byref(c), dim, cutoff) == 0
    rng = np.random.default_rng(dim)
    passes = not (cutoff > 0.0 and math.isfinite(cutoff))
    for i in range(300):
        if i % 97 == 50:
            v = rng.normal(size=dim)
            py.reset(v)
            lib.lfd_lowpass_reset(byref(c), ptr(v))
        elif i % 97 == 80:
            py.reset()
            lib.lfd_lowpass_reset(byref(c), None)
        assert bool(c.initialized) == py.initialized
        close(arr(c.y)[:dim], py.y)
        x = rng.normal(size=dim) * 5.0
        dt = 1e-3 * rng.uniform(0.5, 2.0) if i % 13 else rng.choice([0.0, 0.1])
        first = not py.initialized
        yp = py.update(x, dt).copy()
        yc = np.ctypeslib.as_array(
            ctypes.cast(lib.lfd_lowpass_update(byref(c), x, dt), POINTER(c_double)), (dim,))
        close(yc, yp)
        if passes or first:
            assert same_bits(yc, x) and same_bits(yp, x)
        assert bool(c.initialized) == py.initialized


def test_lowpass_init_rejects_dim(lib):
    for dim in (0, 8):
        assert lib.lfd_lowpass_init(byref(Lowpass()), dim, 10.0) == -1
