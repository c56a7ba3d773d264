"""Phase stopping of the DMP stepper (Ijspeert et al. 2013, eq. 2.12), pure parts.

References: the closed form of the canonical system ``s = exp(-alpha t / tau)`` (so the
phase rate under a constant error is ``-alpha s / (tau (1 + alpha_err e^2))``), and the
unmodified stepper (alpha_err = 0 must be bit-identical to ``step``).
"""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lfd_ros.core import quaternion as quat
from lfd_ros.core.dmp import PoseDMP, phase_stop_factor, tracking_error
from test_dmp import smooth_demo


@pytest.fixture(scope='module')
def dmp():
    t, x, q, w, s = smooth_demo()
    return PoseDMP.fit(t, x, q, wrench=w, sigma=s)


def test_alpha_err_zero_is_bit_identical(dmp):
    a, b = dmp.stepper(), dmp.stepper()
    for k in range(300):
        oa = a.step(0.001)
        ob, factor = b.step_held(0.001, 0.0, 0.05 * (k % 7))
        assert factor == 1.0
        for u, v in zip(oa, ob):
            assert np.array_equal(u, v)
    assert a.t == b.t


def test_phase_rate_equals_the_formula(dmp):
    alpha_err, err, dt = 400.0, 0.05, 0.001
    st = dmp.stepper()
    cfg = dmp.config
    st.step(0.3)                      # mid-motion
    s0, t0 = st.phase, st.t
    n = 200
    for _ in range(n):
        st.step_held(dt, alpha_err, err)
    # finite-difference rate of the phase against the formula (exact: s is exp of t)
    rate = (st.phase - s0) / (n * dt)
    s_mid = math.exp(-cfg.alpha * 0.5 * (st.t + t0) / st.tau)
    expected = -cfg.alpha * s_mid / (st.tau * (1.0 + alpha_err * err ** 2))
    assert rate == pytest.approx(expected, rel=1e-4)
    assert st.t - t0 == pytest.approx(n * dt / (1.0 + alpha_err * err ** 2), rel=1e-12)
    # and it can fail: without the slow-down the rate is 2x larger here
    assert abs(rate / (-cfg.alpha * s_mid / st.tau)) < 0.6


def test_held_reference_pauses_and_resumes_without_a_jump(dmp):
    free, held = dmp.stepper(), dmp.stepper()
    free.step(0.4)
    held.step(0.4)
    p_hold = held.output()[0]
    for _ in range(2000):             # 2 s held 5 cm off with alpha_err = 1e5 / m^2
        out, _ = held.step_held(0.001, 1e5, 0.05)
    assert np.linalg.norm(out[0] - p_hold) < 0.01 * np.linalg.norm(
        free.step(2.0)[0] - p_hold) + 1e-3
    # release: the next setpoint is a normal step from where it paused
    p0 = held.output()[0]
    p1, _ = held.step_held(0.001, 1e5, 0.0)
    assert np.linalg.norm(p1[0] - p0) < 1e-3


def test_tracking_error_combines_position_and_weighted_angle():
    rng = np.random.default_rng(3)
    q1 = quat.wxyz_from_xyzw(Rotation.random(random_state=rng).as_quat())
    r = Rotation.from_quat(quat.xyzw_from_wxyz(q1)) * Rotation.from_rotvec([0.0, 0.3, 0.0])
    q2 = quat.wxyz_from_xyzw(r.as_quat())
    e = tracking_error([0.03, 0.0, 0.04], q1, np.zeros(3), -q2, 0.1)
    assert e == pytest.approx(math.hypot(0.05, 0.1 * 0.3), rel=1e-9)
    assert tracking_error([0.03, 0.0, 0.04], q1, np.zeros(3), q2, 0.0) == pytest.approx(0.05)
    assert phase_stop_factor(0.0, 1.0) == 1.0
    assert phase_stop_factor(100.0, 0.1) == pytest.approx(0.5)


def test_deadband_subtracts_the_steady_error():
    # deadband 0 is the paper's law, exactly
    for e in (0.0, 0.003, 0.01, 0.05):
        assert phase_stop_factor(3e5, e, 0.0) == phase_stop_factor(3e5, e)
        assert phase_stop_factor(3e5, e, 0.0) == 1.0 / (1.0 + 3e5 * e ** 2)
    # at or below the deadband the rate is exactly 1
    for e in (0.0, 0.001, 0.004999, 0.005):
        assert phase_stop_factor(3e5, e, 0.005) == 1.0
    # above it the excess counts: 15 mm with a 5 mm deadband is 10 mm of error
    assert phase_stop_factor(3e5, 0.015, 0.005) == pytest.approx(1.0 / (1.0 + 3e5 * 1e-4))
    assert phase_stop_factor(3e5, 0.015, 0.005) > phase_stop_factor(3e5, 0.015)


def test_step_held_inside_the_deadband_is_step(dmp):
    a, b = dmp.stepper(), dmp.stepper()
    for _ in range(200):
        oa = a.step(0.001)
        ob, factor = b.step_held(0.001, 3e5, 0.004, 0.005)
        assert factor == 1.0
        for u, v in zip(oa, ob):
            assert np.array_equal(u, v)
