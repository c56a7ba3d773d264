"""Tests of lfd_ros.core.dmp (thesis 3.4, 4.2.1 / Fig. 5, Appendix B).

References are independent of the implementation: the demonstrations themselves
(analytic, built here), scipy's Rotation, the Appendix B formulas written out as loops,
a textbook RK4 with the full (un-windowed) basis, and physical bounds.
"""
import io
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lfd_ros.core import quaternion as quat
from lfd_ros.core.dmp import (SETTLE_TOLERANCE, DMPConfig, PoseDMP, fig5_demonstration,
                              goal_distance, hold_singularity, kernel_centers_widths,
                              normalized_basis, quaternion_error, quaternion_from_error)
from lfd_ros.io.params import default_params

TAU = 10.0
RATE = 100.0


def min_jerk(u):
    u = np.clip(u, 0.0, 1.0)
    return u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)


def smooth_demo(seed=0):
    """A 10 s, 100 Hz demonstration starting and ending at rest; the rotation axis changes."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(TAU * RATE) + 1) / RATE
    u = t / TAU
    m = min_jerk(u)
    a = rng.uniform(0.5, 1.5, size=3)
    position = np.stack([0.4 + 0.3 * m + 0.05 * a[0] * np.sin(2 * np.pi * m),
                         0.1 * a[1] * np.sin(np.pi * m) ** 2,
                         0.5 + 0.2 * a[2] * m ** 2], axis=1)
    rotvec = np.stack([0.8 * np.sin(np.pi * m), 1.2 * m, 0.5 * np.sin(2 * np.pi * m)], axis=1)
    q0 = Rotation.from_euler('xyz', rng.uniform(-1, 1, size=3)).as_quat()  # x, y, z, w
    rot = Rotation.from_rotvec(rotvec) * Rotation.from_quat(q0)
    quaternion = quat.wxyz_from_xyzw(rot.as_quat())
    wrench = np.stack([5 * np.sin(2 * np.pi * u), 3 * m, np.cos(3 * u),
                       0.5 * np.sin(np.pi * u), -0.2 * m, 0.1 * np.cos(2 * u)], axis=1)
    sigma = np.stack([0.005 + 0.03 * np.sin(np.pi * u) ** 2 * (1 + 0.1 * i) for i in range(12)],
                     axis=1)
    return t, position, quaternion, wrench, sigma


@pytest.fixture(scope='module')
def demo():
    return smooth_demo()


@pytest.fixture(scope='module')
def dmp(demo):
    t, x, q, w, s = demo
    return PoseDMP.fit(t, x, q, wrench=w, sigma=s)


def angle(q1, q2):
    """Rotation angle between orientations [rad], via scipy (sign-invariant)."""
    r1 = Rotation.from_quat(quat.xyzw_from_wxyz(q1))
    r2 = Rotation.from_quat(quat.xyzw_from_wxyz(q2))
    return (r1 * r2.inv()).magnitude()


def rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


# ---------------------------------------------------------------------- building blocks
def test_centers_and_widths_follow_appendix_b():
    n, alpha = 500, 4.0
    c, h = kernel_centers_widths(n, alpha)
    for i in (1, 2, 250, 499):  # 1-based as in Appendix B
        assert c[i - 1] == pytest.approx(math.exp(-alpha * (i - 1) / (n - 1)), rel=1e-15)
    for i in (1, 100, 499):
        assert h[i - 1] == pytest.approx(1.0 / (c[i] - c[i - 1]) ** 2, rel=1e-12)
    assert h[-1] == h[-2]
    # centres equally spaced in time: -ln(c) / alpha * tau is linear in i
    times = -np.log(c) / alpha * TAU
    np.testing.assert_allclose(np.diff(times), TAU / (n - 1), rtol=1e-9)


def test_normalized_basis_is_exact_beyond_underflow():
    c, h = kernel_centers_widths(500, 4.0)
    p = normalized_basis([1.0, 0.5, math.exp(-4.0), math.exp(-8.0)], c, h)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert np.all(np.isfinite(p))
    # at t = 2 tau every phi_i underflows; the normalised basis is the last kernel
    assert p[3, -1] == pytest.approx(1.0)
    # direct formula where it does not underflow
    phi = np.exp(-h * (0.5 - c) ** 2)
    np.testing.assert_allclose(p[1], phi / phi.sum(), rtol=1e-10, atol=1e-300)


def test_quaternion_error_matches_scipy_and_has_no_flip():
    rng = np.random.default_rng(1)
    qg = quat.normalize(rng.standard_normal((200, 4)))
    q = quat.normalize(rng.standard_normal((200, 4)))
    e = quaternion_error(qg, q)
    norms = np.linalg.norm(e, axis=1)
    assert np.all(norms <= 2 * np.pi + 1e-12)
    # same orientation as scipy's rotation from q to q_g
    r = (Rotation.from_quat(quat.xyzw_from_wxyz(qg))
         * Rotation.from_quat(quat.xyzw_from_wxyz(q)).inv())
    np.testing.assert_allclose(Rotation.from_rotvec(e).as_matrix(), r.as_matrix(), atol=1e-10)
    # no shortest-arc flip: q_g . q < 0  <=>  |e_q| > pi
    dots = np.einsum('ij,ij->i', qg, q)
    assert np.array_equal(norms > np.pi, dots < 0)
    # exact inverse of (16) with the sign kept: q = exp(-e_q / 2) * q_g
    np.testing.assert_allclose(quaternion_from_error(e, qg), q, atol=1e-12)


def test_hold_singularity_forward_fills():
    e = np.zeros((8, 3))
    e[:, 2] = [6.0, 6.29, 6.2, 6.275, 6.279, 6.1, 6.27, 6.0]  # thres 0.02: > 6.2632 held
    held, mask = hold_singularity(e, 0.02)
    np.testing.assert_array_equal(mask, [False, True, False, True, True, False, True, False])
    np.testing.assert_array_equal(held[:, 2], [6.0, 6.0, 6.2, 6.2, 6.2, 6.1, 6.1, 6.0])
    # leading samples inside the region take the first value outside it
    held, _ = hold_singularity(e[1:], 0.02)
    assert held[0, 2] == 6.2


# ---------------------------------------------------------------------- reproduction
def test_reproduces_the_demonstration(demo, dmp):
    t, x, q, w, s = demo
    # explicitly with its own start, goal and tau (also the defaults)
    traj = dmp.rollout(start_position=x[0], start_quaternion=q[0], goal_position=x[-1],
                       goal_quaternion=q[-1], tau=t[-1], dt=0.01)
    assert traj.t.shape == t.shape
    np.testing.assert_allclose(traj.t, t, atol=1e-9)
    pos_rms = rms(np.linalg.norm(traj.position - x, axis=1))
    ori_rms = rms(angle(traj.quaternion, q))
    assert pos_rms < 1e-3  # measured ~1e-6 m
    assert ori_rms < 0.01  # measured ~1e-5 rad
    np.testing.assert_allclose(np.linalg.norm(traj.quaternion, axis=1), 1.0, atol=1e-12)


def test_time_scaling(demo, dmp):
    t, x, q, *_ = demo
    traj = dmp.rollout(tau=2.0 * TAU, dt=0.02)  # twice as slow: sample k at t = 2 t_k
    assert rms(np.linalg.norm(traj.position - x, axis=1)) < 1e-3
    assert rms(angle(traj.quaternion, q)) < 0.01


def test_converges_to_any_goal_including_170_degrees(dmp):
    rng = np.random.default_rng(2)
    cases = []
    for deg in (10.0, 90.0, 135.0, 170.0):
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        rot = Rotation.from_rotvec(np.deg2rad(deg) * axis)
        start_q = quat.normalize(rng.standard_normal(4))
        start_r = Rotation.from_quat(quat.xyzw_from_wxyz(start_q))
        goal_q = quat.wxyz_from_xyzw((rot * start_r).as_quat())
        cases.append((rng.uniform(-0.5, 0.5, 3), start_q, rng.uniform(-0.5, 0.5, 3), goal_q))
    cases.append((None, None, None, quat.multiply(
        quat.quat_from_rotvec([0.0, np.deg2rad(170.0), 0.0]), dmp.start_quaternion_)))
    for x0, q0, g, qg in cases:
        # t_end = 2.5 tau: the phase terms decay as exp(-alpha t / tau) (s = 4.5e-5 there)
        traj = dmp.rollout(start_position=x0, start_quaternion=q0, goal_position=g,
                           goal_quaternion=qg, dt=0.05, t_end=2.5 * TAU)
        g_ref = dmp.goal_position_ if g is None else g
        assert np.linalg.norm(traj.position[-1] - g_ref) < 1e-3
        assert angle(traj.quaternion[-1], qg) < 0.005
        if q0 is not None:
            assert angle(traj.quaternion[0], q0) < 1e-12
            np.testing.assert_allclose(traj.position[0], x0, atol=1e-15)


def test_wrench_and_sigma_profiles(demo, dmp):
    t, _, _, w, s = demo
    traj = dmp.rollout(dt=0.01, t_end=1.5 * TAU)
    n = t.shape[0]
    assert traj.wrench.shape == (traj.t.shape[0], 6) and traj.sigma.shape == (traj.t.shape[0], 12)
    for got, ref in ((traj.wrench[:n], w), (traj.sigma[:n], s)):
        scale = np.ptp(ref, axis=0) + np.abs(ref).max(axis=0)
        assert np.all(np.sqrt(np.mean((got - ref) ** 2, axis=0)) < 1e-3 * scale)
        # right at the end of the motion ...
        np.testing.assert_allclose(got[-1], ref[-1], atol=2e-3 * scale.max())
    # ... and held after it
    after = traj.t.shape[0] - n
    np.testing.assert_allclose(traj.wrench[n:], np.tile(traj.wrench[n - 1], (after, 1)), atol=1e-12)
    np.testing.assert_allclose(traj.sigma[n:], np.tile(traj.sigma[n - 1], (after, 1)), atol=1e-12)
    assert np.all(traj.sigma >= 0.0)


def test_single_demonstration_path(demo):
    t, x, q, *_ = demo
    d = PoseDMP.fit(t, x, q)  # no wrench, no sigma
    assert d.weights_sigma_ is None and d.weights_wrench_ is None
    traj = d.rollout(dt=0.1)
    assert traj.wrench is None and traj.sigma is None
    pos, qq, wrench, sigma = d.stepper().step(0.01)
    assert wrench is None and sigma is None and pos.shape == (3,) and qq.shape == (4,)
    assert 'weights_sigma' not in d.to_arrays()


def test_noisy_demonstration_reproduces_and_stays_at_the_goal(demo):
    """White noise on the samples (0.1 mm, 0.5 mrad): the reproduction follows the clean
    truth, and after tau the DMP rests at the goal instead of drifting away (the last
    kernel alone drives (10) there; its weight is fixed to the rest value)."""
    t, x, q, *_ = demo
    rng = np.random.default_rng(5)
    x_noisy = x + rng.normal(scale=1e-4, size=x.shape)
    q_noisy = quat.multiply(quat.quat_from_rotvec(rng.normal(scale=5e-4, size=(t.size, 3))), q)
    d = PoseDMP.fit(t, x_noisy, q_noisy)
    traj = d.rollout(dt=0.01, t_end=2.0 * TAU)
    n = t.size
    assert rms(np.linalg.norm(traj.position[:n] - x, axis=1)) < 1e-3  # measured 0.42 mm
    assert rms(angle(traj.quaternion[:n], q)) < 0.005  # measured 0.0019 rad
    after_p = np.linalg.norm(traj.position[n - 1:] - d.goal_position_, axis=1)
    after_o = angle(traj.quaternion[n - 1:], d.goal_quaternion_)
    assert after_p.max() < 5e-3 and after_o.max() < 0.02  # measured 1.3 mm, 0.005 rad
    assert after_p[-1] < 1e-4 and after_o[-1] < 1e-3


def test_non_uniform_sampling(demo):
    t, x, q, *_ = demo
    rng = np.random.default_rng(3)
    keep = np.sort(np.concatenate([[0, len(t) - 1],
                                   rng.choice(np.arange(1, len(t) - 1), 700, replace=False)]))
    d = PoseDMP.fit(t[keep] + 3.0, x[keep], -q[keep])  # offset times and flipped signs
    traj = d.rollout(dt=0.01)
    assert d.tau_ == pytest.approx(TAU)
    assert rms(np.linalg.norm(traj.position - x, axis=1)) < 1e-3
    assert rms(angle(traj.quaternion, q)) < 0.01


# ---------------------------------------------------------------------- Fig. 5 (4.2.1)
@pytest.fixture(scope='module')
def fig5():
    t, q = fig5_demonstration(rate=100.0, duration=20.0, seed=0)
    return t, q, np.zeros((t.shape[0], 3)), {}


def reproduce(fig5, goal_sign=1.0, **flags):
    """(dmp, trajectory, deviation [rad] from the demonstration, unwrapped z angle [rad]).

    ``goal_sign=-1`` gives the reproduction the learned goal with the opposite sign.
    Cached per variant.
    """
    t, q, x, cache = fig5
    key = (goal_sign, tuple(sorted(flags.items())))
    if key not in cache:
        d = PoseDMP.fit(t, x, q, config=DMPConfig(**flags))
        traj = d.rollout(goal_quaternion=goal_sign * d.goal_quaternion_, dt=0.01)
        rel = quat.multiply(traj.quaternion, quat.conjugate(traj.quaternion[:1]))
        z_angle = np.unwrap(2.0 * np.arctan2(rel[:, 3], rel[:, 0]))  # about the base z axis
        cache[key] = (d, traj, angle(traj.quaternion, q), z_angle)
    return cache[key]


def test_fig5_demonstration_is_what_a_recorder_delivers(fig5):
    t, q, *_ = fig5
    assert np.all(q[:, 0] >= 0.0)
    # exactly one sign jump, in the counter-clockwise segment
    jumps = np.flatnonzero(np.einsum('ij,ij->i', q[1:], q[:-1]) < 0.0) + 1
    assert len(jumps) == 1 and t[jumps[0]] > 20.0 / 3.0
    qc = quat.make_continuous(q)
    rel = quat.multiply(qc, quat.conjugate(qc[:1]))
    z_angle = np.unwrap(2.0 * np.arctan2(rel[:, 3], rel[:, 0]))
    assert z_angle.min() == pytest.approx(-np.pi, abs=1e-3)  # pi clockwise ...
    assert z_angle[-1] == pytest.approx(np.pi, abs=1e-3)  # ... then 2 pi counter-clockwise
    # the singularity is real: near |e_q| = 2 pi the error's axis swings with the noise
    e = quaternion_error(qc[-1], qc)
    assert np.linalg.norm(e, axis=1).max() > 2 * np.pi - 0.005
    assert np.linalg.norm(np.diff(e, axis=0), axis=1).max() > 1.0


def test_fig5_all_corrections(fig5):
    t, q, *_ = fig5
    d, traj, dev, z_angle = reproduce(fig5)
    e = quaternion_error(d.goal_quaternion_, quat.make_continuous(q))
    _, held = hold_singularity(e, d.config.theta_thres)
    assert held.sum() > 10
    # the hold reduces the rotation angle by at most theta_thres near the turning point ...
    assert dev[held].max() < d.config.theta_thres + 0.01  # measured 0.0206
    # ... and the reproduction follows the demonstration everywhere within 0.03 rad
    assert dev.max() < 0.03  # measured 0.0206 (0.0010 outside the hold)
    assert dev[~held].max() < 0.03
    assert z_angle[-1] == pytest.approx(np.pi, abs=0.03)


def test_fig5_without_continuity_oscillates_at_the_sign_jump(fig5):
    t, q, *_ = fig5
    t_jump = t[np.flatnonzero(np.einsum('ij,ij->i', q[1:], q[:-1]) < 0.0)[0] + 1]
    near = np.abs(t - t_jump) < 1.0
    *_, dev_ok, _ = reproduce(fig5)
    *_, dev, _ = reproduce(fig5, continuity=False)
    assert dev_ok[near].max() < 0.01
    assert dev[near].max() > 0.5  # measured 2.53 rad at the jump
    # the artefact is local to the jump: elsewhere the reproduction is still close
    assert np.median(dev[~near]) < 0.05


def test_fig5_without_hold_jumps_near_two_pi(fig5):
    t, q, *_ = fig5
    d, _, dev_ok, _ = reproduce(fig5)
    e = quaternion_error(d.goal_quaternion_, quat.make_continuous(q))
    t_turn = t[np.argmax(np.linalg.norm(e, axis=1))]
    near = np.abs(t - t_turn) < 1.0
    *_, dev, _ = reproduce(fig5, singularity_hold=False)
    assert dev_ok[near].max() < 0.03
    assert dev[near].max() > 0.5  # measured 2.14 rad
    assert np.median(dev[~near]) < 0.05


def test_fig5_without_goal_flip_rotates_the_wrong_way(fig5):
    _, _, dev_ok, z_ok = reproduce(fig5)
    # the goal given with the sign opposite to training (same orientation, other hemisphere):
    # with the correction it is flipped back and the reproduction is the same
    _, _, dev_flip, _ = reproduce(fig5, goal_sign=-1.0)
    np.testing.assert_allclose(dev_flip, dev_ok, atol=1e-9)
    # without it the spring-damper turns the other way round
    _, _, dev, z_angle = reproduce(fig5, goal_sign=-1.0, goal_flip=False)
    assert z_ok[-1] == pytest.approx(np.pi, abs=0.03)
    assert z_angle[-1] < -2.5  # measured -2.82 rad: net rotation clockwise, not counter-clockwise
    assert dev.max() > 3.0  # measured 3.14 rad
    assert np.median(dev) > 1.0


# ---------------------------------------------------------------------- integrators
MOVED_GOAL = dict(start_position=[0.3, 0.2, 0.4], goal_position=[0.6, -0.1, 0.7])


@pytest.mark.parametrize('tau, dt, moved', [(None, 0.01, False), (None, 0.001, False),
                                            (8.0, 0.01, True), (1.0, 0.001, True),
                                            (0.5, 0.004, False)])
def test_rollout_and_stepper_agree_sample_by_sample(dmp, tau, dt, moved):
    """One integrator: the rollout sampled every dt is the stepper stepped by dt, to
    rounding, for the learned and short durations and a moved start and goal."""
    kw = dict(tau=tau)
    if moved:
        kw.update(MOVED_GOAL, goal_quaternion=quat.multiply(
            quat.quat_from_rotvec([0.2, -0.5, 1.0]), dmp.goal_quaternion_))
    t_end = 1.1 * (dmp.tau_ if tau is None else tau)
    traj = dmp.rollout(dt=dt, t_end=t_end, **kw)
    stepper = dmp.stepper(**kw)
    out = [stepper.output()] + [stepper.step(dt) for _ in range(traj.t.shape[0] - 1)]
    assert stepper.t == pytest.approx(traj.t[-1], abs=1e-9) and stepper.done
    for i, got in enumerate((traj.position, traj.quaternion, traj.wrench, traj.sigma)):
        np.testing.assert_allclose(np.array([o[i] for o in out]), got, atol=1e-12, rtol=1e-11)


@pytest.mark.parametrize('tau', [None, 1.0])
def test_rollout_is_within_1e10_of_an_adaptive_reference(dmp, tau):
    """The one integrator's default substep against scipy's RK45 at 1e-12 on the same
    (windowed) forcing term: the step shrinks with tau as the kernels do."""
    from scipy.integrate import solve_ivp
    tau = dmp.tau_ if tau is None else tau
    cfg = dmp.config
    k, d = cfg.stiffness, cfg.damping
    w = np.hstack([dmp.weights_position_, dmp.weights_orientation_])
    basis = dmp._basis
    g = np.concatenate([dmp.goal_position_, np.zeros(3)])
    x0 = np.concatenate([dmp.start_position_,
                         quaternion_error(dmp.goal_quaternion_, dmp.start_quaternion_)])

    def rhs(t, y):
        s = math.exp(-cfg.alpha * t / tau)
        f = s * basis.expand(t / tau, s, w)
        return np.concatenate([y[6:], k * (g - y[:6]) - d * y[6:] - k * (g - x0) * s
                               + k * f]) / tau

    t = np.arange(int(round(tau / 0.01)) + 1) * 0.01
    ref = solve_ivp(rhs, (0.0, t[-1]), np.concatenate([x0, np.zeros(6)]), t_eval=t,
                    rtol=1e-12, atol=1e-13, max_step=tau / (cfg.n_kernels - 1)).y.T
    traj = dmp.rollout(tau=tau, dt=0.01)
    # (one kernel spacing per substep instead of a quarter: 4e-7 at tau = 1 s)
    np.testing.assert_allclose(traj.position, ref[:, :3], atol=1e-10, rtol=0)
    np.testing.assert_allclose(traj.quaternion,
                               quaternion_from_error(ref[:, 3:6], dmp.goal_quaternion_),
                               atol=1e-10, rtol=0)


def test_one_substep_default_for_rollout_and_stepper(dmp):
    for tau in (dmp.tau_, 1.0, 0.2):
        expected = min(0.002, tau / (4 * (dmp.config.n_kernels - 1)))
        assert dmp.stepper(tau=tau).max_substep == pytest.approx(expected, rel=1e-15)
        assert dmp._max_substep(tau) == pytest.approx(expected, rel=1e-15)
    coarse = PoseDMP.from_arrays({**dmp.to_arrays(), 'config.max_step': 1e-4})
    assert coarse.stepper().max_substep == 1e-4   # DMPConfig.max_step bounds it


def test_settle_runs_on_until_at_a_moved_goal(dmp):
    """A moved goal: at tau the DMP is still short of it (the phase term of (14)); with
    settle the rollout runs on until within 0.1 mm / 0.001 rad and stays there."""
    g = dmp.goal_position_ + np.array([0.0, 0.0, 0.1])
    qg = quat.multiply(quat.quat_from_rotvec([0.0, -np.pi / 3, 0.0]), dmp.goal_quaternion_)
    short = dmp.rollout(goal_position=g, goal_quaternion=qg, dt=0.01)
    assert short.t[-1] == pytest.approx(dmp.tau_, abs=0.01)
    dp, dr = goal_distance(short.position[-1], short.quaternion[-1], g, qg)
    assert dp > 1e-3 and dr > 1e-2   # far from settled at tau
    tol = SETTLE_TOLERANCE
    traj = dmp.rollout(goal_position=g, goal_quaternion=qg, dt=0.01, settle=tol)
    dp, dr = goal_distance(traj.position, traj.quaternion, g, qg)
    assert dp[-1] <= tol[0] and dr[-1] <= tol[1]
    assert dmp.tau_ < traj.t[-1] < 3.0 * dmp.tau_
    # the first such sample: the one before is outside the tolerance
    assert dp[-2] > tol[0] or dr[-2] > tol[1]
    # and it stays settled: run on by another tau
    longer = dmp.rollout(goal_position=g, goal_quaternion=qg, dt=0.01, t_end=2 * traj.t[-1])
    n = traj.t.shape[0]
    np.testing.assert_allclose(longer.position[:n], traj.position, atol=1e-12)
    dpl, drl = goal_distance(longer.position[n:], longer.quaternion[n:], g, qg)
    assert dpl.max() <= tol[0] and drl.max() <= tol[1]
    # t_end is the earliest end: already settled there, it ends there
    late = dmp.rollout(goal_position=g, goal_quaternion=qg, dt=0.01,
                       t_end=traj.t[-1] + 1.0, settle=tol)
    assert late.t[-1] == pytest.approx(traj.t[-1] + 1.0)


def test_stepper_equals_textbook_rk4_with_full_basis(dmp):
    """The affine-map RK4 on a 17-kernel window == four-stage RK4 on all 500 kernels."""
    cfg = dmp.config
    tau, k, d = dmp.tau_, cfg.stiffness, cfg.damping
    c, h = kernel_centers_widths(cfg.n_kernels, cfg.alpha)
    w = np.hstack([dmp.weights_position_, dmp.weights_orientation_])
    g = np.concatenate([dmp.goal_position_, np.zeros(3)])
    x0 = np.concatenate([dmp.start_position_,
                         quaternion_error(dmp.goal_quaternion_, dmp.start_quaternion_)])

    def rhs(t, y):
        s = math.exp(-cfg.alpha * t / tau)
        f = s * (normalized_basis([s], c, h)[0] @ w)  # (10) with every kernel
        acc = (k * (g - y[:6]) - d * y[6:] - k * (g - x0) * s + k * f) / tau  # (14), (20)
        return np.concatenate([y[6:] / tau, acc])

    y = np.concatenate([x0, np.zeros(6)])
    stepper = dmp.stepper(max_substep=0.01)
    hstep = 0.01
    for i in range(300):
        t = i * hstep
        k1 = rhs(t, y)
        k2 = rhs(t + hstep / 2, y + hstep / 2 * k1)
        k3 = rhs(t + hstep / 2, y + hstep / 2 * k2)
        k4 = rhs(t + hstep, y + hstep * k3)
        y = y + hstep / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        pos, q, *_ = stepper.step(hstep)
    np.testing.assert_allclose(pos, y[:3], atol=1e-12)
    np.testing.assert_allclose(q, quaternion_from_error(y[3:6], dmp.goal_quaternion_), atol=1e-12)


def test_stepper_phase_and_done(dmp):
    st = dmp.stepper(tau=2.0)
    assert st.phase == 1.0 and not st.done
    for _ in range(100):
        st.step(0.01)
    assert st.t == pytest.approx(1.0)
    assert st.phase == pytest.approx(math.exp(-dmp.config.alpha * 0.5))
    assert not st.done
    for _ in range(100):
        st.step(0.01)
    assert st.done


def test_online_goal_change_is_smooth_and_converges(dmp):
    dt, n_change, n_total = 0.001, 4000, 25000  # change at 0.4 tau, run to 2.5 tau
    new_p = dmp.goal_position_ + np.array([0.1, -0.05, 0.08])
    new_q = quat.multiply(quat.quat_from_rotvec([0.3, -0.4, 0.2]), dmp.goal_quaternion_)
    time_constant = 0.1

    def run(change):
        st = dmp.stepper(goal_time_constant=time_constant)
        out = [st.output()]
        for i in range(n_total):
            if change and i == n_change:
                st.set_goal(new_p, -new_q)  # sign must not matter
            out.append(st.step(dt))
        return np.array([o[0] for o in out]), np.array([o[1] for o in out])

    x_ref, q_ref = run(False)
    x, q = run(True)
    # converges to the new goal
    assert np.linalg.norm(x[-1] - new_p) < 1e-3
    assert angle(q[-1], new_q) < 0.005
    # no jump: per-step motion stays of the size of the nominal motion
    assert np.abs(np.diff(x, axis=0)).max() < 2.0 * np.abs(np.diff(x_ref, axis=0)).max()
    ang, ang_ref = angle(q[1:], q[:-1]), angle(q_ref[1:], q_ref[:-1])
    assert ang.max() < 2.0 * ang_ref.max()
    # continuous acceleration: the filtered goal moves at most |dg| dt / T per step, so the
    # spring's acceleration (K / tau^2)(g - x) changes per step by at most that much
    jerk_bound = (dmp.config.stiffness / dmp.tau_ ** 2 * np.abs(new_p - dmp.goal_position_).max()
                  * dt / time_constant * dt ** 2)
    assert np.abs(np.diff(x, n=3, axis=0)).max() < 2.0 * jerk_bound + np.abs(
        np.diff(x_ref, n=3, axis=0)).max()
    assert np.abs(np.diff(ang)).max() < 3.0 * np.abs(np.diff(ang_ref)).max()
    # before the change: identical to the run without it
    np.testing.assert_array_equal(x[:n_change + 1], x_ref[:n_change + 1])


# ---------------------------------------------------------------------- (de)serialisation
def test_to_arrays_round_trip_through_npz(dmp):
    d = dmp.to_arrays()
    assert all(isinstance(k, str) for k in d)
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in d.items()})
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as z:
        back = PoseDMP.from_arrays({k: z[k] for k in z.files})
    assert back.config == dmp.config
    assert back.same_hemisphere_ == dmp.same_hemisphere_
    a = dmp.rollout(dt=0.05, goal_position=[0.5, 0.5, 0.5])
    b = back.rollout(dt=0.05, goal_position=[0.5, 0.5, 0.5])
    for name in ('t', 'position', 'quaternion', 'wrench', 'sigma'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_learner_yaml_reaches_the_fitted_dmp(demo):
    """The path lfd-learn and lfd_learner take (lfd_ros.core.learning.learn): every DMPConfig
    field has a dmp.* key in config/learner.yaml, the file holds the Appendix B defaults,
    and each key, changed, reaches the fitted DMP."""
    from dataclasses import fields
    from lfd_ros.core.demonstration import Demonstration
    from lfd_ros.pipeline import learn
    p = default_params('learner')
    assert {f'dmp.{f.name}' for f in fields(DMPConfig)} <= set(p)
    t, x, q, w, _ = demo
    demos = [Demonstration(t=t, position=x, quaternion=q, wrench=w)]  # one: no DTW, fast
    assert learn(demos).dmp.config == DMPConfig()
    assert DMPConfig().damping == pytest.approx(20.0)
    changed = {'n_kernels': 60, 'stiffness': 64.0, 'alpha': 5.0, 'theta_thres': 0.05,
               'max_step': 0.05, 'regularization': 1e-6, 'continuity': False,
               'singularity_hold': False, 'goal_flip': False}
    assert set(changed) == {f.name for f in fields(DMPConfig)}
    model = learn(demos, params={f'dmp.{k}': v for k, v in changed.items()})
    assert model.dmp.config == DMPConfig(**changed)


# ---------------------------------------------------------------------- bad input
def test_bad_inputs_raise_clear_errors(demo, dmp):
    t, x, q, w, s = demo
    bad_q = q.copy()
    bad_q[5] *= 1.1
    nan_x = x.copy()
    nan_x[3, 1] = np.nan
    cases = [
        (lambda: PoseDMP.fit(t[:2], x[:2], q[:2]), 'n >= 3'),
        (lambda: PoseDMP.fit(t, x[:, :2], q), 'position'),
        (lambda: PoseDMP.fit(t, nan_x, q), 'NaN'),
        (lambda: PoseDMP.fit(t, x, bad_q), 'unit quaternion'),
        (lambda: PoseDMP.fit(t[::-1], x, q), 'increasing'),
        (lambda: PoseDMP.fit(t, x, q, wrench=w[:, :3]), 'wrench'),
        (lambda: PoseDMP.fit(t, x, q, sigma=-s), 'sigma'),
        (lambda: dmp.rollout(tau=0.0), 'tau'),
        (lambda: dmp.rollout(tau=-1.0), 'tau'),
        (lambda: dmp.rollout(dt=0.0), 'dt'),
        (lambda: dmp.rollout(goal_quaternion=[1.0, 1.0, 0.0, 0.0]), 'goal_quaternion'),
        (lambda: dmp.rollout(start_position=[0.0, 0.0]), 'start_position'),
        (lambda: dmp.rollout(goal_position=[0.0, np.inf, 0.0]), 'goal_position'),
        (lambda: dmp.stepper().step(-0.001), 'dt'),
        (lambda: dmp.stepper().set_goal(quaternion=[0.0, 0.0, 0.0, 0.0]), 'goal quaternion'),
        (lambda: PoseDMP().rollout(), 'not fitted'),
        (lambda: DMPConfig(n_kernels=1), 'n_kernels'),
        (lambda: DMPConfig(stiffness=-1.0), 'stiffness'),
        (lambda: PoseDMP.from_arrays({'tau': 1.0}), 'missing'),
    ]
    for call, words in cases:
        with pytest.raises(ValueError, match=words):
            call()


def test_one_argument_check_for_vectors_and_arrays(dmp):
    """core.checks.finite_array(what, value, shape): the one check of the DMP, its stepper,
    the task registry and lfd_sim's vector parameters."""
    from lfd_ros.core.checks import finite_array, unit_quaternions
    np.testing.assert_array_equal(finite_array('v', [1, 2, 3], 3), [1.0, 2.0, 3.0])
    for bad in ([1, 2], [1, np.nan, 2], 'abc'):
        with pytest.raises(ValueError, match=r'^v: expected 3 finite numbers'):
            finite_array('v', bad, 3)
    with pytest.raises(ValueError, match=r'^m: expected shape \(2, 3\), got \(3, 2\)'):
        finite_array('m', np.zeros((3, 2)), (2, 3))
    with pytest.raises(ValueError, match='^m: contains NaN or inf'):
        finite_array('m', np.full((2, 3), np.inf), (2, 3))
    np.testing.assert_array_equal(unit_quaternions('q', [1.0, 0, 0, 0], (4,)), [1, 0, 0, 0])
    with pytest.raises(ValueError, match='^q: not a unit quaternion'):
        unit_quaternions('q', [2.0, 0, 0, 0], (4,))
    with pytest.raises(ValueError, match='^start_position: expected 3 finite numbers'):
        dmp.rollout(start_position=[0.0, 0.0])
