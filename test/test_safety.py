"""The controller's safety layer (lfd_ros.core.control.safety) against hand-computed
references: the error clip, the wrench and stiffness clamps, the speed limiter, the joint
terms, the commander guard and the reflex hold; numpy vs the compiled law with the
safety layer in front (the layer is outside the law, the two backends see the same
inputs)."""
import math

import numpy as np
import pytest

from lfd_ros.core import quaternion as Q
from lfd_ros.core.control.safety import (CommanderGuard, JointLimitTerm, ReflexHold,
                                         SpeedLimiter, clamp_stiffness, clamp_wrench,
                                         clip_norm, clip_pose_error)
from lfd_ros.core.control.terms import orientation_error
from lfd_ros.core.limits import JOINT_VELOCITY_LIMITS, Q_LOWER, Q_UPPER


def test_clip_norm_keeps_direction_and_is_exact_below():
    v = np.array([3.0, 4.0, 0.0])
    assert clip_norm(v, 2.5)
    np.testing.assert_allclose(v, [1.5, 2.0, 0.0], rtol=0, atol=1e-15)
    w = np.array([0.1, -0.2, 0.3])
    ref = w.copy()
    assert not clip_norm(w, 1.0)
    assert np.array_equal(w, ref)
    assert not clip_norm(np.array([1e9, 0, 0]), math.inf)
    assert not clip_norm(np.array([1e9, 0, 0]), 0.0)


def test_clamp_wrench_by_norm():
    w, c = clamp_wrench([120.0, 160.0, 0.0, 0.0, 0.0, 30.0], 60.0, 10.0)
    assert c
    np.testing.assert_allclose(w, [36.0, 48.0, 0.0, 0.0, 0.0, 10.0], atol=1e-12)
    src = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    w, c = clamp_wrench(src, 60.0, 10.0)
    assert not c and w is src


def test_clamp_stiffness_eigenvalues_kept_eigenvectors():
    # a rotated diagonal block diag(1e4, 500, 100): eigenvalue 1e4 -> 3000, the rest kept
    r = Q.matrix_from_quat(Q.normalize(np.array([0.9, 0.1, -0.3, 0.2])))
    k = np.zeros((6, 6))
    k[:3, :3] = r @ np.diag([1e4, 500.0, 100.0]) @ r.T
    k[3:, 3:] = np.diag([400.0, 20.0, 10.0])
    out, c = clamp_stiffness(k, 3000.0, 300.0)
    assert c
    np.testing.assert_allclose(out[:3, :3], r @ np.diag([3000.0, 500.0, 100.0]) @ r.T,
                               atol=1e-9)
    np.testing.assert_allclose(out[3:, 3:], np.diag([300.0, 20.0, 10.0]), atol=1e-9)
    low = np.diag([600.0, 600, 600, 30, 30, 30])
    out, c = clamp_stiffness(low, 3000.0, 300.0)
    assert not c and out is low


def test_clamp_stiffness_cross_block_stays_psd():
    k = np.diag([5000.0, 5000, 5000, 100, 100, 100])
    k[0, 4] = k[4, 0] = 600.0
    out, c = clamp_stiffness(k, 3000.0, 300.0)
    assert c and np.min(np.linalg.eigvalsh(out)) > -1e-9
    assert np.max(np.linalg.eigvalsh(out[:3, :3])) <= 3000.0 + 1e-9


def test_clip_pose_error_translation_and_rotation():
    p = np.array([0.3, 0.0, 0.5])
    q = Q.normalize(np.array([0.0, 1.0, 0.0, 0.0]))
    pd = p + np.array([0.3, 0.4, 0.0])           # 0.5 m away
    qd = Q.normalize(Q.multiply(Q.quat_from_rotvec([0.0, 0.0, math.pi / 2]), q))
    op, oq = np.zeros(3), np.zeros(4)
    ct, cr = clip_pose_error(p, q, pd, qd, 0.1, 0.5, op, oq)
    assert ct and cr
    np.testing.assert_allclose(op - p, [0.06, 0.08, 0.0], atol=1e-12)
    np.testing.assert_allclose(orientation_error(oq, q), [0.0, 0.0, 0.5], atol=1e-12)
    # below: the desired pose itself, bit for bit
    pd2, qd2 = p + 0.01, Q.normalize(Q.multiply(Q.quat_from_rotvec([0.1, 0, 0]), q))
    ct, cr = clip_pose_error(p, q, pd2, qd2, 0.1, 0.5, op, oq)
    assert not ct and not cr and np.array_equal(op, pd2) and np.array_equal(oq, qd2)


def test_speed_limiter_approaches_and_passes_slow_through():
    lim = SpeedLimiter(0.3, 1.5)
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    lim.step(np.zeros(3), q0, 0.001)
    target = np.array([0.5, 0.0, 0.0])
    qt = Q.quat_from_rotvec([0.0, 0.0, math.pi / 2])
    n = 0
    while n < 10000:
        p, q = lim.step(target, qt, 0.001)
        n += 1
        if not any(lim.limited):
            break
    # 0.5 m at 0.3 m/s = 1667 ticks, pi/2 at 1.5 rad/s = 1047: the translation decides
    assert n == math.ceil(0.5 / 0.0003)
    assert np.array_equal(p, target) and np.array_equal(q, qt)
    # a slow reference (0.1 m/s) passes through bit for bit
    for i in range(100):
        pt = target + np.array([0.0, 1e-4 * i, 0.0])
        p, _ = lim.step(pt, qt, 0.001)
        assert np.array_equal(p, pt) and lim.limited == (False, False)
    # while limited, the step is max_speed * dt along the direction
    lim.reset(np.zeros(3), q0)
    p, _ = lim.step(np.array([0.0, 1.0, 0.0]), q0, 0.002)
    np.testing.assert_allclose(p, [0.0, 0.0006, 0.0], atol=1e-15)
    np.testing.assert_allclose(lim.velocity[:3], [0.0, 0.3, 0.0], atol=1e-12)


def test_joint_limit_term():
    jt = JointLimitTerm(Q_LOWER, Q_UPPER, JOINT_VELOCITY_LIMITS, band=0.1, max_torque=5.0,
                        fraction=0.8, gain=20.0, onset=0.75)
    q = 0.5 * (Q_LOWER + Q_UPPER)
    dq = np.zeros(7)
    assert np.array_equal(jt.torque(q, dq), np.zeros(7)) and jt.n_active == 0
    q2 = q.copy()
    q2[0] = Q_LOWER[0] + 0.025        # 3/4 into the band: 3.75 Nm away from the limit
    q2[3] = Q_UPPER[3] - 0.05         # half: -2.5 Nm
    q2[5] = Q_UPPER[5] + 0.1          # beyond: -5 Nm
    t = jt.torque(q2, dq)
    np.testing.assert_allclose(t[[0, 3, 5]], [3.75, -2.5, -5.0], atol=1e-12)
    assert jt.n_active == 3
    dq2 = np.zeros(7)
    dq2[1] = 1.5                      # onset 0.75 * 0.8 * 2.175 = 1.305 rad/s
    dq2[6] = -2.0                     # onset 0.75 * 0.8 * 2.61 = 1.566
    t = jt.torque(q, dq2)
    np.testing.assert_allclose(t[[1, 6]], [-20.0 * (1.5 - 1.305), 20.0 * (2.0 - 1.566)],
                               atol=1e-12)
    off = JointLimitTerm(Q_LOWER, Q_UPPER, JOINT_VELOCITY_LIMITS, band=0.0, gain=0.0)
    assert not off.enabled and not off.torque(q2, dq2).any()


def test_commander_guard():
    g = CommanderGuard(1)
    assert g.update({'pose': ['/playback']}) == [] and g.accepts('pose')
    msgs = g.update({'pose': ['/playback', '/intruder']})
    assert len(msgs) == 1 and '/intruder' in msgs[0] and not g.accepts('pose')
    assert g.update({'pose': ['/playback', '/intruder']}) == []     # said once
    assert g.n_refusals == 1
    msgs = g.update({'pose': ['/playback']})
    assert 'accepted' in msgs[0] and g.accepts('pose')
    assert CommanderGuard(0).update({'pose': ['/a', '/b', '/c']}) == []


def test_reflex_hold():
    r = ReflexHold()
    assert not r.holding and not r.take_release()
    assert not r.on_status(False)
    assert r.on_status(True, 'joint 4 external torque 23.1 Nm > 20 Nm')
    assert r.holding and r.n_reflexes == 1 and not r.take_release()
    assert not r.on_status(True)
    assert r.on_status(False) and not r.holding
    assert r.take_release() and not r.take_release()


@pytest.mark.skipif(not __import__('lfd_ros.core.control.law', fromlist=['x']).FAST_BACKEND,
                    reason='compiled law not built')
def test_numpy_and_c_equal_with_safety_layer():
    """The layer limits the law's inputs: numpy and C see the same and agree to 1e-10."""
    pin = pytest.importorskip('pinocchio')  # noqa: F841
    from lfd_ros.core import robot_model as rm
    from lfd_ros.core.control.law import HybridForceImpedanceLaw
    model = rm.RobotModel('none')
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    dq = np.full(7, 0.1)
    model.update(q, dq)
    laws = [HybridForceImpedanceLaw(backend=b, stiffness=[600.0] * 3 + [30.0] * 3)
            for b in ('numpy', 'c')]
    lim = SpeedLimiter(0.3, 1.5)
    lim.reset(model.tcp_position, model.tcp_quaternion)
    pd = model.tcp_position + np.array([0.5, 0.0, 0.0])
    qd = Q.multiply(Q.quat_from_rotvec([0, 0, math.pi / 2]), model.tcp_quaternion)
    jt = JointLimitTerm(Q_LOWER, Q_UPPER, JOINT_VELOCITY_LIMITS)
    k, _ = clamp_stiffness(np.diag([1e4] * 3 + [30.0] * 3), 3000.0, 300.0)
    w, _ = clamp_wrench([0, 0, 200.0, 0, 0, 0], 60.0, 10.0)
    out = []
    for law in laws:
        law.reset(tau_init=model.gravity)
        op, oq = np.zeros(3), np.zeros(4)
        lim.reset(model.tcp_position, model.tcp_quaternion)
        for _ in range(5):
            p, qq = lim.step(pd, qd, 0.001)
            clip_pose_error(model.tcp_position, model.tcp_quaternion, p, qq, 0.1, 0.5, op, oq)
            tau = law.compute(q, dq, model.jacobian, model.mass_matrix, model.nonlinear,
                              model.gravity, model.tcp_position, model.tcp_quaternion, op, oq,
                              w, k, np.zeros(6), 0.001)
        out.append(np.clip(tau + jt.torque(q, dq), -law.torque_limits, law.torque_limits))
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-10)
