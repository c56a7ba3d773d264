"""Tests of lfd_ros.core.control.law (no ROS): analytic checks, and closed loops with the
shared Pinocchio robot model as the plant (forward dynamics by ABA, semi-implicit Euler
at 1 ms), so stability, damping, stiffness and force claims are checked with physics.

Every law test runs on both backends (the numpy reference and the compiled port), and
the two are compared with each other tick by tick on random states and closed loops."""
import shutil

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from lfd_ros.core.control import law as CL
from lfd_ros.core import quaternion as Q
from lfd_ros.core.robot_model import TORQUE_LIMITS, RobotModel
from lfd_ros.tasks import HOME_Q
from lfd_ros.core.control.setpoints import SetpointTrack

DT = 0.001


@pytest.fixture(scope='module')
def robot():
    return RobotModel('none')


def random_quat(rng, n=None):
    q = rng.normal(size=(4,) if n is None else (n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


BACKENDS = ['numpy'] + (['c'] if CL.FAST_BACKEND else [])
_backend = ['auto']


@pytest.fixture(params=BACKENDS, autouse=True)
def backend(request):
    _backend[0] = request.param
    yield request.param
    _backend[0] = 'auto'


#: The configuration these tests' analytic expectations are written for (LawConfig's
#: defaults are lfd_controller's; the tests pin what they depend on).
TEST_CONFIG = CL.LawConfig(stiffness=[600.0] * 3 + [15.0] * 3, force_integral_limit=10.0,
                           force_contact_threshold=0.0, force_filter_cutoff=50.0,
                           friction_compensation=0.0, friction_torque_eps=0.05,
                           friction_sign='torque')


def make_law(**kw):
    base = dict(q_nullspace=HOME_Q['empty'], backend=_backend[0])
    base.update(kw)
    return CL.HybridForceImpedanceLaw(TEST_CONFIG, **base)


class Plant:
    """The robot model driven by the law: M ddq + C dq + g = tau + J^T F_env + tau_dist."""

    def __init__(self, model, q0, dq0=None):
        self.m = model
        self.data = model.model.createData()
        self.q = np.array(q0, float)
        self.dq = np.zeros(7) if dq0 is None else np.array(dq0, float)

    def step(self, tau, tau_ext=None):
        t = tau if tau_ext is None else tau + tau_ext
        ddq = pin.aba(self.m.model, self.data, self.q, self.dq, t)
        self.dq = self.dq + DT * ddq
        self.q = pin.integrate(self.m.model, self.q, DT * self.dq)


def run_loop(robot, law, x_d_fn, quat_d, steps, *, k_fn=None, q0=None, dq0=None,
             wrench_d=np.zeros(6), env=None, dist=None):
    """Closed loop; ``x_d_fn(i)`` desired position, ``env(x) -> wrench tool on env``.

    Returns dict of arrays: x (steps,3), quat (steps,4), wrench (steps,6), tau, q, dq.
    """
    plant = Plant(robot, HOME_Q['empty'] if q0 is None else q0, dq0)
    robot.update(plant.q, plant.dq)
    law.reset(tau_init=robot.gravity)
    log = {k: [] for k in ('x', 'quat', 'wrench', 'tau', 'q', 'dq', 'k', 'tank')}
    k_const = law.k.copy()
    for i in range(steps):
        robot.update(plant.q, plant.dq)
        x, quat = robot.tcp_position.copy(), robot.tcp_quaternion.copy()
        f_env = np.zeros(6) if env is None else env(x, robot.jacobian @ plant.dq)
        kd = k_const if k_fn is None else k_fn(i, x, plant)
        tau = law.compute(plant.q, plant.dq, robot.jacobian, robot.mass_matrix,
                          robot.nonlinear, robot.gravity, x, quat, x_d_fn(i), quat_d,
                          wrench_d, kd, f_env, DT).copy()
        # the environment pushes back with -f_env on the tool (23): tau_ext = -J^T f_env
        tau_ext = -robot.jacobian.T @ f_env
        if dist is not None:
            tau_ext = tau_ext + dist(i, robot, plant)
        for key, val in (('x', x), ('quat', quat), ('wrench', f_env), ('tau', tau),
                         ('q', plant.q.copy()), ('dq', plant.dq.copy()), ('k', law.k.copy()),
                         ('tank', law.tank.energy)):
            log[key].append(val)
        plant.step(tau, tau_ext)
    return {k: np.array(v) for k, v in log.items()}


# ---------------------------------------------------------------------------------------
# pure functions
# ---------------------------------------------------------------------------------------

def test_orientation_error_matches_scipy_rotvec():
    rng = np.random.default_rng(1)
    qd, q = random_quat(rng, 200), random_quat(rng, 200)
    for a, b in zip(qd, q):
        r = CL.orientation_error(a, b)
        ref = (Rotation.from_quat(Q.xyzw_from_wxyz(a))
               * Rotation.from_quat(Q.xyzw_from_wxyz(b)).inv()).as_rotvec()
        np.testing.assert_allclose(r, ref, atol=1e-9)
        # sign of either quaternion does not matter (shortest arc)
        np.testing.assert_allclose(CL.orientation_error(-a, b), ref, atol=1e-9)
        assert np.linalg.norm(r) <= np.pi + 1e-12
    # small angle: full rotation vector, not half (Nm/rad keeps its unit)
    qs = Q.quat_from_rotvec([0.0, 0.01, 0.0])
    np.testing.assert_allclose(CL.orientation_error(qs, Q.IDENTITY), [0, 0.01, 0], atol=1e-12)


def test_critical_damping_modes_are_critically_damped():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(6, 6))
    lam = a @ a.T + 0.5 * np.eye(6)                  # full, coupled inertia
    b = rng.normal(size=(6, 6))
    k = b @ b.T * 100.0 + np.diag([600, 600, 600, 15, 15, 15.0])
    r = np.linalg.cholesky(np.linalg.inv(lam))
    r_inv = np.linalg.inv(r)
    np.testing.assert_allclose(r_inv.T @ r_inv, lam, rtol=1e-9)
    d = CL.critical_damping(k, r, r_inv, 1.0)
    np.testing.assert_allclose(d, d.T, atol=1e-9 * np.abs(d).max())
    assert np.linalg.eigvalsh(d).min() > 0
    # state matrix of  lam e'' + d e' + k e = 0: critical damping = double real poles
    li = np.linalg.inv(lam)
    a_sys = np.block([[np.zeros((6, 6)), np.eye(6)], [-li @ k, -li @ d]])
    ev = np.linalg.eigvals(a_sys)
    # generalized eigenvalues w of (k, lam): poles must all be -sqrt(w) (doubled)
    w = np.sort(np.linalg.eigvals(li @ k).real)
    expected = np.sort(np.repeat(-np.sqrt(w), 2))
    np.testing.assert_allclose(np.sort(ev.real), expected, rtol=1e-3)
    assert np.max(np.abs(ev.imag)) < 1e-3 * np.max(np.abs(ev))
    # zeta = 0.3 must give oscillatory poles (the check above can fail)
    d3 = CL.critical_damping(k, r, r_inv, 0.3)
    ev3 = np.linalg.eigvals(np.block([[np.zeros((6, 6)), np.eye(6)], [-li @ k, -li @ d3]]))
    assert np.max(np.abs(ev3.imag)) > 0.5
    # diagonal inertia and stiffness: D = 2 sqrt(k m) per axis
    lam_d = np.diag([2.0, 3.0, 4.0, 0.1, 0.2, 0.3])
    k_d = np.diag([600.0, 40.0, 100.0, 15.0, 3.0, 12.0])
    r_d = np.linalg.cholesky(np.linalg.inv(lam_d))
    np.testing.assert_allclose(CL.critical_damping(k_d, r_d, np.linalg.inv(r_d)),
                               2 * np.sqrt(k_d * lam_d),
                               atol=1e-9)


def test_task_space_inertia_and_nullspace(robot):
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = HOME_Q['empty'] + rng.normal(scale=0.3, size=7)
        robot.update(q, np.zeros(7))
        J, M = robot.jacobian, robot.mass_matrix
        lam, minv_jt, _, _ = CL.task_space_inertia(J, M, regularization=0.0)
        np.testing.assert_allclose(lam, np.linalg.inv(J @ np.linalg.inv(M) @ J.T), rtol=1e-8)
        tau0 = rng.normal(size=7)
        tn = CL.nullspace_torque(tau0, J, minv_jt, lam)
        # no task-space acceleration from the null-space torque ...
        np.testing.assert_allclose(J @ np.linalg.solve(M, tn), 0.0, atol=1e-10)
        # ... and no task-space force in statics: J#^T N^T tau0 = 0, J# = M^-1 J^T lam
        np.testing.assert_allclose((minv_jt @ lam).T @ tn, 0.0, atol=1e-10)
        # a torque J^T F is removed entirely
        f = rng.normal(size=6)
        np.testing.assert_allclose(CL.nullspace_torque(J.T @ f, J, minv_jt, lam), 0.0,
                                   atol=1e-9)


def test_limit_torque_rate_then_saturation():
    lim = TORQUE_LIMITS
    prev = np.array([86.5, 0.0, -10.0, 0.0, 11.8, 0.0, 0.0])
    want = np.array([200.0, 0.3, -20.0, -0.2, 20.0, 5.0, -5.0])
    out, n = CL.limit_torque(want, prev, lim, 1.0)
    np.testing.assert_allclose(out, [87.0, 0.3, -11.0, -0.2, 12.0, 1.0, -1.0])
    assert n == 5


def test_stiffness_matrix_validation():
    np.testing.assert_allclose(CL.stiffness_matrix([1, 2, 3, 4, 5, 6]), np.diag([1, 2, 3, 4, 5, 6.]))
    rng = np.random.default_rng(4)
    a = rng.normal(size=(6, 6))
    k = a @ a.T
    np.testing.assert_allclose(CL.stiffness_matrix(k.ravel()), k)
    for bad in ([1, 2, 3], [1, 2, 3, 4, 5, np.nan], [1, 2, 3, 4, 5, -1.0], a.ravel(),
                (-k).ravel(), list(range(7))):
        with pytest.raises(ValueError):
            CL.stiffness_matrix(bad)
    with pytest.raises(ValueError):
        CL.stiffness_matrix([5000, 1, 1, 1, 1, 1], max_translational=3000)


def test_force_pi_antiwindup():
    pi = CL.ForcePI(kp=0.5, ki=10.0, integral_limit=2.0)
    s = np.array([1.0, 0, 0, 0, 0, 0])
    fd, fm = np.array([5.0, 3.0, 0, 0, 0, 0]), np.zeros(6)
    out = pi.update(fd, fm, s, 0.001)
    np.testing.assert_allclose(out, [5 + 0.5 * 5 + 10 * 5 * 0.001, 0, 0, 0, 0, 0])
    for _ in range(10000):                        # no contact: the integral winds up ...
        out = pi.update(fd, fm, s, 0.001)
    np.testing.assert_allclose(pi.integral[0], 2.0)   # ... only to its clamp
    before = pi.integral.copy()
    pi.update(-fd, fm, s, 0.001, freeze=True)   # saturated: frozen
    np.testing.assert_allclose(pi.integral, before)


def test_force_pi_contact_gating_and_integral_cleared_on_contact_loss():
    """The arm presses harder than asked: the integral goes negative, to its clamp. When
    contact is lost, the push must be the feed-forward F_d again, not F_d - 5 N (= 0)."""
    pi = CL.ForcePI(kp=1.5, ki=60.0, integral_limit=5.0, contact_threshold=1.0)
    s = np.array([1.0, 0, 0, 0, 0, 0])
    fd = np.array([5.0, 0, 0, 0, 0, 0])
    for _ in range(2000):                       # in contact at 9 N: error -4 N
        out = pi.update(fd, np.array([9.0, 0, 0, 0, 0, 0]), s, 0.001)
    np.testing.assert_allclose(pi.integral[0], -5.0)
    np.testing.assert_allclose(out[0], 5.0 + 1.5 * -4.0 - 5.0)
    out = pi.update(fd, np.array([0.5, 0, 0, 0, 0, 0]), s, 0.001)    # below 1 N: lost
    np.testing.assert_allclose(out, fd)                              # F_d alone, no P, no I
    assert pi.integral[0] == 0.0
    # back in contact at 4 N: P on the 1 N error, the integral starts from zero
    out = pi.update(fd, np.array([4.0, 0, 0, 0, 0, 0]), s, 0.001)
    np.testing.assert_allclose(out[0], 5.0 + 1.5 * 1.0 + 60.0 * 1.0 * 0.001)


def test_energy_tank_accounting():
    tank = CL.EnergyTank(initial=0.1, maximum=1.0, minimum=0.0)
    k = np.diag([40.0] * 3 + [3.0] * 3)
    e = np.array([0.02, 0, 0, 0, 0, 0])
    # raising K_x 40 -> 600 at 2 cm costs 0.5 * 560 * 0.02^2 = 0.112 J > 0.1 J in the tank:
    # the change is scaled to what the tank holds and the tank is left empty
    frac = tank.apply(k, np.diag([600.0] * 3 + [15.0] * 3), e)
    assert frac == pytest.approx(0.1 / 0.112)
    assert tank.energy == pytest.approx(0.0, abs=1e-12)
    assert k[0, 0] == pytest.approx(40 + 560 * 0.1 / 0.112)
    assert k[4, 4] == pytest.approx(3 + 12 * 0.1 / 0.112)     # whole change scaled alike
    assert tank.n_scaled == 1
    # lowering K refunds the released spring energy (0.1 J)
    tank.apply(k, np.diag([40.0] * 3 + [3.0] * 3), e)
    assert tank.energy == pytest.approx(0.1)
    assert k[0, 0] == 40.0
    # with zero error any change is free and applied at once
    frac = tank.apply(k, np.diag([600.0] * 6), np.zeros(6))
    assert frac == 1.0 and k[0, 0] == 600.0 and tank.energy == pytest.approx(0.1)
    # harvest is capped
    tank.harvest(5.0)
    assert tank.energy == 1.0


# ---------------------------------------------------------------------------------------
# the law, open loop
# ---------------------------------------------------------------------------------------

def _state(robot, rng=None):
    q = HOME_Q['empty'].copy()
    if rng is not None:
        q += rng.normal(scale=0.2, size=7)
    robot.update(q, np.zeros(7))
    return q, robot.tcp_position.copy(), robot.tcp_quaternion.copy()


def _compute(law, robot, q, dq, x_d, quat_d, wrench_d=np.zeros(6), k=None, f_meas=np.zeros(6)):
    robot.update(q, dq)
    return law.compute(q, dq, robot.jacobian, robot.mass_matrix, robot.nonlinear,
                       robot.gravity, robot.tcp_position, robot.tcp_quaternion, x_d, quat_d,
                       wrench_d, CL.stiffness_matrix([600.0] * 3 + [15.0] * 3) if k is None
                       else k, f_meas, DT).copy()


def test_zero_error_gives_compensation_only(robot):
    rng = np.random.default_rng(6)
    q, x, quat = _state(robot, rng)
    dq = np.zeros(7)
    law = make_law(q_nullspace=q)
    robot.update(q, dq)
    law.reset(tau_init=robot.gravity)
    tau = _compute(law, robot, q, dq, x, quat)
    np.testing.assert_allclose(tau, robot.gravity, atol=1e-9)


def test_jacobian_transpose_maps_wrench_like_virtual_work(robot):
    """tau - g = J^T F for S = I, checked with finite differences of the FK (virtual work)."""
    rng = np.random.default_rng(7)
    q, x, quat = _state(robot, rng)
    f = np.array([5.0, -3.0, 2.0, 0.4, -0.2, 0.3])
    law = make_law(selection=[1] * 6, q_nullspace=q, torque_rate_limit=1e9)
    robot.update(q, np.zeros(7))
    law.reset(tau_init=robot.gravity)
    tau = _compute(law, robot, q, np.zeros(7), x, quat, wrench_d=f)
    # finite-difference Jacobian from forward kinematics alone
    h = 1e-6
    jfd = np.zeros((6, 7))
    p0, q0 = robot.tcp_pose(q)
    for i in range(7):
        dqi = np.zeros(7)
        dqi[i] = h
        p1, q1 = robot.tcp_pose(q + dqi)
        jfd[:3, i] = (p1 - p0) / h
        jfd[3:, i] = CL.orientation_error(q1, q0) / h
    np.testing.assert_allclose(tau - robot.gravity, jfd.T @ f, atol=2e-4 * np.abs(f).sum())


def test_selection_separates_force_and_impedance(robot):
    q, x, quat = _state(robot)
    s = [1, 0, 0, 0, 0, 0]

    def tau_for(x_d, wrench_d):
        law = make_law(selection=s, q_nullspace=q, torque_rate_limit=1e9)
        robot.update(q, np.zeros(7))
        law.reset(tau_init=robot.gravity)
        return _compute(law, robot, q, np.zeros(7), x_d, quat, wrench_d=wrench_d)

    base = tau_for(x, np.zeros(6))
    # moving the desired pose along the force axis changes nothing ...
    np.testing.assert_allclose(tau_for(x + [0.05, 0, 0], np.zeros(6)), base, atol=1e-9)
    # ... a desired force on a free axis changes nothing ...
    np.testing.assert_allclose(tau_for(x, [0, 7.0, 0, 0, 0, 0]), base, atol=1e-9)
    # ... a desired force on the force axis adds J^T F (positive sign: tool pushes on env)
    robot.update(q, np.zeros(7))
    np.testing.assert_allclose(tau_for(x, [5.0, 0, 0, 0, 0, 0]) - base,
                               robot.jacobian[0] * 5.0, atol=1e-9)
    # ... and a position error on a free axis acts through K
    np.testing.assert_allclose(tau_for(x + [0, 0.01, 0], np.zeros(6)) - base,
                               robot.jacobian[1] * 6.0, atol=1e-9)


def test_friction_feedforward_term(robot):
    """tau_fr = s (F_c tanh(tau_c / eps) + F_v dq), tau_c = the law's torque without it and
    without the rigid-body compensation; zero at rest with zero error."""
    q, x, quat = _state(robot)
    dq = np.array([0.02, -0.005, 0.0, 0.3, -0.1, 0.001, 0.05])
    fc = np.array([0.5, 0.9, 0.6, 1.3, 0.8, 0.3, 0.6])
    fv = np.array([0.06, 0.2, 0.04, 0.2, 0.1, 0.002, 0.06])
    taus = []
    for s in (0.0, 0.8):
        law = make_law(q_nullspace=q, torque_rate_limit=1e9, friction_compensation=s,
                       friction_coulomb=fc, friction_viscous=fv, friction_torque_eps=0.05)
        robot.update(q, dq)
        law.reset(tau_init=robot.gravity)
        taus.append(_compute(law, robot, q, dq, x + [0.002, -0.001, 0.0], quat))
    tau_c = taus[0] - robot.nonlinear
    np.testing.assert_allclose(taus[1] - taus[0],
                               0.8 * (fc * np.tanh(tau_c / 0.05) + fv * dq), atol=1e-9)
    law = make_law(q_nullspace=q, friction_compensation=0.8, friction_coulomb=fc,
                   friction_viscous=fv)
    robot.update(q, np.zeros(7))
    law.reset(tau_init=robot.gravity)
    np.testing.assert_allclose(_compute(law, robot, q, np.zeros(7), x, quat), robot.gravity,
                               atol=1e-9)
    with pytest.raises(ValueError):
        make_law(friction_compensation=1.5)


def test_blend_friction_sign(robot):
    """friction_sign 'blend': tau_fr = s F_c tanh(J# V_d / eps_v + tau_c / eps_tau) (+ s F_v
    dq): the reference's joint velocity while it moves, the commanded torque at rest."""
    q, x, quat = _state(robot)
    dq = np.array([0.02, -0.005, 0.0, 0.1, -0.05, 0.001, 0.03])
    fc = np.array([0.5, 0.9, 0.6, 1.3, 0.8, 0.3, 0.6])
    fv = np.array([0.06, 0.2, 0.04, 0.2, 0.1, 0.002, 0.06])
    robot.update(q, dq)
    minv = np.linalg.inv(robot.mass_matrix)
    lam = np.linalg.inv(robot.jacobian @ minv @ robot.jacobian.T)
    j_sharp = minv @ robot.jacobian.T @ lam
    for twist in (np.zeros(6), np.array([0.0, 0.004, -0.002, 0.0, 0.01, 0.0])):
        taus = []
        for s in (0.0, 0.8):
            law = make_law(q_nullspace=q, torque_rate_limit=1e9, friction_compensation=s,
                           friction_coulomb=fc, friction_viscous=fv, friction_sign='blend',
                           friction_torque_eps=0.05, friction_velocity_eps=0.01)
            robot.update(q, dq)
            law.reset(tau_init=robot.gravity)
            taus.append(law.compute(q, dq, robot.jacobian, robot.mass_matrix, robot.nonlinear,
                                    robot.gravity, robot.tcp_position, robot.tcp_quaternion,
                                    x + [0.002, -0.001, 0.0], quat, np.zeros(6),
                                    CL.stiffness_matrix([600.0] * 3 + [15.0] * 3),
                                    np.zeros(6), DT, twist, np.zeros(6)).copy())
        tau_c = taus[0] - robot.nonlinear
        arg = j_sharp @ twist / 0.01 + tau_c / 0.05
        np.testing.assert_allclose(taus[1] - taus[0], 0.8 * (fc * np.tanh(arg) + fv * dq),
                                   atol=1e-5)
    with pytest.raises(ValueError):
        make_law(friction_sign='sideways')


def test_reference_friction_sign_frees_the_approach_of_a_force_axis(robot):
    """friction_sign 'reference' on a force axis out of contact: the Coulomb feed-forward
    along J# v, v = w (min(F_d / D_f, approach_speed) - (J dq)_S), w = 1 - |F_m| /
    threshold (clipped to [0, 1]): it frees the joints below the approach speed, fades
    out towards contact and is nothing in contact or at the approach speed."""
    q, x, quat = _state(robot)
    fc = np.array([0.5, 0.9, 0.6, 1.3, 0.8, 0.3, 0.6])
    robot.update(q, np.zeros(7))
    minv = np.linalg.inv(robot.mass_matrix)
    lam = np.linalg.inv(robot.jacobian @ minv @ robot.jacobian.T)
    j_sharp = minv @ robot.jacobian.T @ lam

    def tau(s, f_meas, fd=5.0, dq=np.zeros(7), approach=True):
        law = make_law(selection=[1, 0, 0, 0, 0, 0], q_nullspace=q, torque_rate_limit=1e9,
                       force_damping=[60.0, 0, 0, 0, 0, 0], force_contact_threshold=1.0,
                       force_filter_cutoff=0.0, friction_compensation=s,
                       friction_coulomb=fc, friction_sign='reference',
                       friction_velocity_eps=0.01, approach_speed=0.02,
                       friction_approach=approach)
        robot.update(q, dq)
        law.reset(tau_init=robot.gravity)
        return _compute(law, robot, q, dq, x, quat, wrench_d=np.array([fd, 0, 0, 0, 0, 0]),
                        f_meas=np.array([f_meas, 0, 0, 0, 0, 0]))

    def ff(f_meas, **kw):
        return tau(0.8, f_meas, **kw) - tau(0.0, f_meas, **kw)

    for f_meas, w in ((0.0, 1.0), (0.5, 0.5), (-0.25, 0.75), (1.0, 0.0), (3.0, 0.0)):
        for fd, speed in ((5.0, 0.02), (0.6, 0.01), (-3.0, -0.02)):   # 5/60 is capped
            np.testing.assert_allclose(ff(f_meas, fd=fd),
                                       0.8 * fc * np.tanh(j_sharp @ [w * speed, 0, 0, 0, 0, 0]
                                                          / 0.01), atol=1e-5)
    # already approaching at the approach speed: nothing to free (no reference twist here:
    # the S-axis term is the only one)
    dq = j_sharp @ [0.02, 0, 0, 0, 0, 0]
    np.testing.assert_allclose(ff(0.0, dq=dq), 0.0, atol=1e-5)
    # faster than that: it brakes (against the approach)
    assert np.all(np.sign(ff(0.0, dq=3 * dq)) == -np.sign(ff(0.0)))
    np.testing.assert_allclose(ff(0.0, approach=False), 0.0, atol=1e-12)   # switch off


def test_saturation_and_rate_limit_hold_under_huge_error(robot):
    q, x, quat = _state(robot)
    law = make_law(q_nullspace=q)
    robot.update(q, np.zeros(7))
    law.reset(tau_init=robot.gravity)
    prev = robot.gravity.copy()
    for _ in range(200):
        tau = _compute(law, robot, q, np.zeros(7), x + [0.0, 2.0, -1.0],
                       Q.quat_from_rotvec([2.0, 0, 0]), k=CL.stiffness_matrix([3000] * 3 + [300] * 3))
        assert np.all(np.abs(tau - prev) <= 1.0 + 1e-12)       # 1000 Nm/s at 1 ms
        assert np.all(np.abs(tau) <= TORQUE_LIMITS + 1e-12)
        prev = tau
    assert np.any(np.abs(tau) == TORQUE_LIMITS)               # it did saturate
    assert law.n_saturated == 200


@pytest.mark.parametrize('what', ['jacobian', 'mass', 'nonlinear', 'q', 'setpoint', 'quat0'])
def test_nonfinite_input_gives_finite_gravity_torque(robot, what):
    q, x, quat = _state(robot)
    law = make_law(q_nullspace=q)
    robot.update(q, np.zeros(7))
    g = robot.gravity.copy()
    law.reset(tau_init=g)
    J, M, nle = robot.jacobian.copy(), robot.mass_matrix.copy(), robot.nonlinear.copy()
    qq, xd, qd = q.copy(), x + [0.01, 0, 0], quat.copy()
    if what == 'jacobian':
        J[2, 3] = np.nan
    elif what == 'mass':
        M[:] = np.inf
    elif what == 'nonlinear':
        nle[1] = np.nan
    elif what == 'q':
        qq[0] = np.nan
    elif what == 'setpoint':
        xd[1] = np.nan
    elif what == 'quat0':
        qd[:] = 0.0
    tau = law.compute(qq, np.zeros(7), J, M, nle, g, x, quat, xd, qd, np.zeros(6),
                      CL.stiffness_matrix([600] * 6), np.zeros(6), DT)
    assert np.all(np.isfinite(tau))
    if what != 'quat0':          # zero quaternion gives a finite (meaningless) error; NaNs:
        assert law.last.nonfinite and law.n_nonfinite == 1
        np.testing.assert_allclose(tau, g, atol=1e-12)
    # the law recovers: with good inputs again the torque is the normal one (no NaN kept
    # in the tank, stiffness, filter or integral)
    ref = make_law(q_nullspace=q)
    ref.reset(tau_init=g)
    good = ref.compute(q, np.zeros(7), robot.jacobian, robot.mass_matrix, robot.nonlinear, g,
                       x, quat, x + [0.01, 0, 0], quat, np.zeros(6),
                       CL.stiffness_matrix([600] * 6), np.zeros(6), DT).copy()
    law2 = make_law(q_nullspace=q)
    law2.reset(tau_init=g)
    law2.compute(qq, np.zeros(7), J, M, nle, g, x, quat, xd, qd, np.zeros(6),
                 CL.stiffness_matrix([600] * 6), np.zeros(6), DT)
    law2.tau_prev[:] = g
    again = law2.compute(q, np.zeros(7), robot.jacobian, robot.mass_matrix, robot.nonlinear,
                         g, x, quat, x + [0.01, 0, 0], quat, np.zeros(6),
                         CL.stiffness_matrix([600] * 6), np.zeros(6), DT)
    assert np.isfinite(law2.tank.energy) and np.all(np.isfinite(law2.k))
    if what != 'quat0':
        np.testing.assert_allclose(again, good, atol=1e-9)
    # NaN in gravity too: previous command
    tau2 = law.compute(qq, np.zeros(7), J * np.nan, M, nle, g * np.nan, x, quat, xd, qd,
                       np.zeros(6), CL.stiffness_matrix([600] * 6), np.zeros(6), DT)
    assert np.all(np.isfinite(tau2))
    np.testing.assert_allclose(tau2, tau, atol=1e-12)


# ---------------------------------------------------------------------------------------
# closed loop with Pinocchio ABA as the plant
# ---------------------------------------------------------------------------------------

def test_hold_drift_below_1mm(robot):
    law = make_law(stiffness=[400.0] * 3 + [12.0] * 3)
    q0 = HOME_Q['empty']
    robot.update(q0, np.zeros(7))
    x0, quat0 = robot.tcp_position.copy(), robot.tcp_quaternion.copy()
    rng = np.random.default_rng(8)
    log = run_loop(robot, law, lambda i: x0, quat0, 5000,
                   dq0=rng.normal(scale=0.02, size=7))      # start with a small kick
    drift = np.linalg.norm(log['x'][-1] - x0)
    print(f'hold drift after 5 s: {drift * 1e3:.4f} mm, max {np.abs(log["x"] - x0).max()*1e3:.3f} mm')
    assert drift < 1e-3
    assert np.linalg.norm(log['dq'][-1]) < 1e-3          # at rest
    assert Q.rotation_angle(log['quat'][-1], quat0) < 1e-3


@pytest.mark.parametrize('axis', [0, 2])
def test_step_5cm_K600_no_overshoot(robot, axis):
    law = make_law(stiffness=[600.0] * 3 + [15.0] * 3)
    robot.update(HOME_Q['empty'], np.zeros(7))
    x0, quat0 = robot.tcp_position.copy(), robot.tcp_quaternion.copy()
    step = np.zeros(3)
    step[axis] = 0.05
    log = run_loop(robot, law, lambda i: x0 + step, quat0, 2500)
    prog = (log['x'][:, axis] - x0[axis]) / 0.05
    overshoot = max(prog.max() - 1.0, 0.0)
    err = np.linalg.norm(log['x'] - (x0 + step), axis=1)
    settled = np.nonzero(err > 2e-3)[0][-1] * DT + DT
    print(f'step axis {axis}: overshoot {overshoot * 100:.2f} %, within 2 mm after {settled:.3f} s,'
          f' final error {err[-1] * 1e3:.3f} mm')
    assert overshoot <= 0.05
    assert err[-1] < 2e-3
    assert settled < 2.0


def test_orientation_step_converges_without_overshoot(robot):
    """0.3 rad about base y, then about a skew axis: the TCP turns to the desired
    orientation (sign convention of the rotation-vector error and of J's omega rows)."""
    robot.update(HOME_Q['empty'], np.zeros(7))
    x0, quat0 = robot.tcp_position.copy(), robot.tcp_quaternion.copy()
    for axis in ([0.0, 1.0, 0.0], [0.6, -0.3, 0.74]):
        r = 0.3 * np.asarray(axis) / np.linalg.norm(axis)
        q_d = Q.multiply(Q.quat_from_rotvec(r), quat0)
        law = make_law(stiffness=[600.0] * 3 + [15.0] * 3)
        log = run_loop(robot, law, lambda i: x0, q_d, 2000)
        angle_to_goal = Q.rotation_angle(log['quat'], q_d)
        # progress along the commanded rotation: projection of the achieved rotation
        prog = np.array([CL.orientation_error(q, quat0) @ r / (r @ r) for q in log['quat']])
        print(f'orientation step {np.round(r, 3)}: final error '
              f'{np.degrees(angle_to_goal[-1]):.3f} deg, overshoot {max(prog.max() - 1, 0) * 100:.2f} %')
        assert angle_to_goal[-1] < np.radians(0.2)
        assert prog.max() <= 1.05
        assert np.linalg.norm(log['x'][-1] - x0) < 1e-3


def test_low_stiffness_is_softer_under_the_same_push(robot):
    """Steady deflection under a 4 N push follows Hooke's law F/K for both K."""
    robot.update(HOME_Q['empty'], np.zeros(7))
    x0, quat0 = robot.tcp_position.copy(), robot.tcp_quaternion.copy()
    push = np.array([0.0, 4.0, 0.0, 0, 0, 0])                # environment pushes the tool +y

    def dist(i, model, plant):
        return model.jacobian.T @ push

    defl = {}
    for k in (40.0, 600.0):
        law = make_law(stiffness=[k] * 3 + [15.0] * 3)
        log = run_loop(robot, law, lambda i: x0, quat0, 4000 if k < 100 else 2000, dist=dist)
        defl[k] = log['x'][-1, 1] - x0[1]
        print(f'K = {k:.0f} N/m: deflection {defl[k] * 1e3:.2f} mm (F/K = {4 / k * 1e3:.2f} mm)')
    assert defl[40.0] == pytest.approx(4 / 40.0, rel=0.05)
    assert defl[600.0] == pytest.approx(4 / 600.0, rel=0.05)
    assert defl[40.0] > 10 * defl[600.0]


def _pumping_schedule(x0):
    """Raise K when the spring is stretched, drop it near the equilibrium: pumps energy."""
    def k_fn(i, x, plant):
        e = np.linalg.norm(x - x0)
        kk = 600.0 if e > 0.01 else 40.0
        return np.diag([kk] * 3 + [15.0] * 3)
    return k_fn


def _energy(robot, log, law_k, x0, quat0):
    data = robot.model.createData()
    out = []
    for q, dq, x, quat, k in zip(log['q'], log['dq'], log['x'], log['quat'], law_k):
        m = pin.crba(robot.model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        e = np.concatenate([x0 - x, CL.orientation_error(quat0, quat)])
        out.append(0.5 * dq @ m @ dq + 0.5 * e @ k @ e)
    return np.array(out)


def test_stiffness_changes_are_passive_with_the_tank(robot):
    robot.update(HOME_Q['empty'], np.zeros(7))
    x0, quat0 = robot.tcp_position.copy(), robot.tcp_quaternion.copy()
    common = dict(stiffness=[40.0] * 3 + [15.0] * 3, damping_ratio=0.15,
                  nullspace_stiffness=0.0, nullspace_damping=0.5,
                  coriolis_compensation=False)      # M q'' + C q' = tau: passive rigid body
    # start displaced 4 cm, at rest: energy 0.5 * 40 * 0.04^2 = 0.032 J
    q_start = robot.inverse_kinematics(x0 + [0.0, 0.04, 0.0], quat0, HOME_Q['empty'])
    results = {}
    for name, tank in (('no tank', dict(tank_initial=1e6, tank_max=1e6, tank_min=0.0)),
                       ('tank', dict(tank_initial=0.0, tank_max=1.0, tank_min=0.0))):
        law = make_law(**common, **tank)
        log = run_loop(robot, law, lambda i: x0, quat0, 3000, q0=q_start,
                       k_fn=_pumping_schedule(x0))
        energy = _energy(robot, log, log['k'], x0, quat0)
        results[name] = (energy, log['tank'] - log['tank'][0])
        print(f'{name}: robot+spring energy start {energy[0]:.4f} J, max {energy.max():.4f} J, '
              f'end {energy[-1]:.4f} J; tank end {log["tank"][-1]:.4f} J')
    e0 = 0.5 * 40.0 * 0.04 ** 2             # at rest, 4 cm out, the initial K = 40 N/m
    e_free, _ = results['no tank']
    assert e_free.max() > 5.0 * e0                          # the schedule pumps energy
    e_tank, tank = results['tank']
    # robot + spring + tank never gains energy (1 % slack for the Euler discretisation)
    assert np.max(e_tank + tank) <= 1.01 * e0
    assert e_tank[-1] < 0.1 * e0                            # and it still converges


def test_force_control_against_wall_feedforward_and_pi(robot):
    """Push on a stiff wall at +x with F_d = 5 N; an unmodelled 1.5 N pull away from the
    wall (a cable, say) spoils the feed-forward force, PI feedback (26) removes the error.
    The wall reaction is computed by physics, so this checks the sign convention too."""
    q0 = HOME_Q['empty']
    robot.update(q0, np.zeros(7))
    x0, quat0 = robot.tcp_position.copy(), robot.tcp_quaternion.copy()
    x_wall = x0[0] + 0.005
    k_wall = 2.0e4

    def env(x, v):
        pen = x[0] - x_wall
        f = k_wall * pen + 30.0 * v[0] if pen > 0 else 0.0
        return np.array([max(f, 0.0), 0, 0, 0, 0, 0])

    pull = np.array([-1.5, 0.0, 0.5, 0.0, 0.0, 0.0])     # unmodelled wrench on the tool
    fd = np.array([5.0, 0, 0, 0, 0, 0])
    res = {}
    for name, gains in (('ff', dict(force_kp=0.0, force_ki=0.0)),
                        ('pi', dict(force_kp=0.3, force_ki=15.0))):
        law = make_law(selection=[1, 0, 0, 0, 0, 0], force_damping=[20.0, 0, 0, 0, 0, 0],
                       force_filter_cutoff=50.0, force_integral_limit=10.0, **gains)
        log = run_loop(robot, law, lambda i: x0, quat0, 3000, wrench_d=fd, env=env,
                       dist=lambda i, m, p: m.jacobian.T @ pull)
        f = log['wrench'][-500:, 0]
        res[name] = abs(f.mean() - 5.0)
        print(f'{name}: steady F_x = {f.mean():.3f} N (std {f.std():.3f})')
        assert f.min() > 0.0                                    # in contact, pushing
    assert res['ff'] > 0.5              # the bias really spoils the feed-forward force
    assert res['pi'] < 0.1


# ---------------------------------------------------------------------------------------
# tracking a moving reference: damping the twist error + acceleration feed-forward
# ---------------------------------------------------------------------------------------

def test_reference_at_rest_gives_the_same_torque(robot):
    """V_d = A_d = 0: the tracking form is exactly the thesis' (24), with a moving arm."""
    rng = np.random.default_rng(12)
    q, x, quat = _state(robot, rng)
    dq = rng.normal(scale=0.3, size=7)
    taus = []
    for flags, extra in ((dict(reference_velocity_damping=False, acceleration_feedforward=False),
                          {}),
                         (dict(), dict(twist_d=np.zeros(6), accel_d=np.zeros(6))),
                         (dict(), {})):
        law = make_law(q_nullspace=q, torque_rate_limit=1e9, **flags)
        robot.update(q, dq)
        law.reset(tau_init=robot.gravity)
        taus.append(law.compute(q, dq, robot.jacobian, robot.mass_matrix, robot.nonlinear,
                                robot.gravity, robot.tcp_position, robot.tcp_quaternion,
                                x + [0.01, 0, -0.005], quat, np.zeros(6),
                                CL.stiffness_matrix([600.0] * 3 + [15.0] * 3), np.zeros(6),
                                DT, **extra).copy())
    np.testing.assert_array_equal(taus[1], taus[0])
    np.testing.assert_array_equal(taus[2], taus[0])
    # and a non-zero V_d adds exactly J^T (I - S) D V_d (S = 0 here)
    law = make_law(q_nullspace=q, torque_rate_limit=1e9, acceleration_feedforward=False)
    robot.update(q, dq)
    law.reset(tau_init=robot.gravity)
    vd = np.array([0.1, 0.0, 0.0, 0.0, 0.5, 0.0])
    tau_v = law.compute(q, dq, robot.jacobian, robot.mass_matrix, robot.nonlinear,
                        robot.gravity, robot.tcp_position, robot.tcp_quaternion,
                        x + [0.01, 0, -0.005], quat, np.zeros(6),
                        CL.stiffness_matrix([600.0] * 3 + [15.0] * 3), np.zeros(6), DT,
                        twist_d=vd).copy()
    np.testing.assert_allclose(tau_v - taus[0], robot.jacobian.T @ (law.damping @ vd),
                               atol=1e-9)


def _track(robot, law, x0, quat0, steps, setpoint_period=0.01):
    """Smooth moving reference streamed at 100 Hz (stamped 50 ms ahead) through the
    controller's setpoint tracks: x = x0 + 0.05 sin(2 t) (peak 0.1 m/s), rotation about base y by
    0.25 sin(2 t) rad (peak 0.5 rad/s). Returns the pose errors against the rendered
    reference after 0.5 s: (position error (m,3) [m], orientation error (m,3) [rad])."""
    plant = Plant(robot, HOME_Q['empty'])
    robot.update(plant.q, plant.dq)
    law.reset(tau_init=robot.gravity)
    ref_p = SetpointTrack((3,))
    ref_q = SetpointTrack((4,), quaternion=True)
    ref_p.reset(x0)
    ref_q.reset(quat0)
    acc_filter = CL.LowPassFilter(6, 10.0)
    lookahead = 0.05
    every = int(round(setpoint_period / DT))
    k = CL.stiffness_matrix([600.0] * 3 + [15.0] * 3)
    ep, eo = [], []
    for i in range(steps):
        t = i * DT
        if i % every == 0:                   # published lookahead s before its stamp
            ts = t + lookahead
            s = np.sin(2.0 * ts)
            pos = x0 + [0.05 * s, 0.0, 0.0]
            quat = Q.multiply(Q.quat_from_rotvec([0.0, 0.25 * s, 0.0]), quat0)
            ref_p.push(ts, pos, t)
            ref_q.push(ts, quat, t)
        robot.update(plant.q, plant.dq)
        x, quat_m = robot.tcp_position.copy(), robot.tcp_quaternion.copy()
        xd, qd = ref_p.sample(t).copy(), ref_q.sample(t).copy()
        twist = np.concatenate([ref_p.velocity, ref_q.velocity])
        acc = acc_filter.update(np.concatenate([ref_p.acceleration, ref_q.acceleration]), DT)
        tau = law.compute(plant.q, plant.dq, robot.jacobian, robot.mass_matrix,
                          robot.nonlinear, robot.gravity, x, quat_m, xd, qd, np.zeros(6), k,
                          np.zeros(6), DT, twist, acc).copy()
        if t >= 0.5:
            ep.append(xd - x)
            eo.append(CL.orientation_error(qd, quat_m))
        plant.step(tau)
    return np.array(ep), np.array(eo)


def test_tracking_a_moving_reference_3x_better_than_thesis_literal(robot):
    robot.update(HOME_Q['empty'], np.zeros(7))
    x0, quat0 = robot.tcp_position.copy(), robot.tcp_quaternion.copy()
    rms = {}
    for name, flags in (('literal', dict(reference_velocity_damping=False,
                                         acceleration_feedforward=False)),
                        ('tracking', dict())):
        law = make_law(stiffness=[600.0] * 3 + [15.0] * 3, **flags)
        ep, eo = _track(robot, law, x0, quat0, 3000)
        rms[name] = (np.sqrt(np.mean(ep[:, 0] ** 2)), np.sqrt(np.mean(eo[:, 1] ** 2)),
                     np.sqrt(np.mean(np.sum(ep ** 2, 1))), np.sqrt(np.mean(np.sum(eo ** 2, 1))))
        print(f'{name}: RMS x {rms[name][0] * 1e3:.3f} mm, theta_y {rms[name][1]:.4f} rad, '
              f'|p| {rms[name][2] * 1e3:.3f} mm, |r| {rms[name][3]:.4f} rad')
    lit, trk = rms['literal'], rms['tracking']
    # the literal law lags by ~D v / K: several mm and a few 1e-2 rad (the check can fail)
    assert lit[0] > 3e-3 and lit[1] > 1e-2
    for i in range(4):
        assert trk[i] * 3.0 <= lit[i]


def test_without_gravity_compensation_the_command_excludes_exactly_g(robot):
    """gravity_compensation false (a Franka through libfranka, which adds g itself): the
    command is the full law minus g(q), the limits act on that command, and a non-finite
    tick falls back to zero torque."""
    rng = np.random.default_rng(21)
    q, x, quat = _state(robot, rng)
    dq = rng.normal(scale=0.2, size=7)
    robot.update(q, dq)
    args = (q, dq, robot.jacobian, robot.mass_matrix, robot.nonlinear, robot.gravity, x,
            quat, x + [0.02, -0.01, 0.005], quat, np.zeros(6),
            CL.stiffness_matrix([600.0] * 3 + [15.0] * 3), np.zeros(6), DT)
    full = make_law(q_nullspace=q, torque_rate_limit=1e9, torque_limits=[1e6] * 7)
    full.reset(tau_init=robot.gravity)
    arm = make_law(q_nullspace=q, torque_rate_limit=1e9, torque_limits=[1e6] * 7,
                   gravity_compensation=False)
    arm.reset(tau_init=robot.gravity)
    np.testing.assert_array_equal(arm.tau_prev, 0.0)          # rate limiter starts at 0
    tau_full, tau_arm = full.compute(*args).copy(), arm.compute(*args).copy()
    np.testing.assert_allclose(tau_arm, tau_full - robot.gravity, atol=1e-9)
    assert np.abs(robot.gravity).max() > 10.0                 # the difference is real
    # the rate limit acts on the command: from rest, one tick moves at most 1 Nm
    limited = make_law(q_nullspace=q, gravity_compensation=False)
    limited.reset(tau_init=robot.gravity)
    big = list(args)
    big[8] = x + [0.3, 0.0, 0.0]                               # position_d: 30 cm away
    tau = limited.compute(*big)
    assert np.abs(tau).max() <= 1000.0 * DT + 1e-12
    # non-finite input: zero torque (the arm holds itself), not g
    bad = list(args)
    bad[2] = np.full((6, 7), np.nan)
    tau = arm.compute(*bad)
    assert arm.last.nonfinite
    np.testing.assert_array_equal(tau, 0.0)


def test_acceleration_feedforward_decouples_the_force_axis(robot):
    """Operational-space decoupling: at rest, with S = x and F_d = 0, the commanded
    reference acceleration of the impedance axes is exactly the TCP acceleration the
    torque produces (ddx = J M^-1 (tau - C dq - g)), and the force axis x is not
    accelerated by Lambda's coupling (masking the feed-forward wrench instead of the
    acceleration would leave Lambda_xy a_y out and accelerate x)."""
    rng = np.random.default_rng(31)
    q, x, quat = _state(robot, rng)
    robot.update(q, np.zeros(7))
    a_d = np.array([0.0, 1.0, 0.5, 0.2, -0.3, 0.1])     # x entry ignored (force axis)
    law = make_law(q_nullspace=q, torque_rate_limit=1e9, torque_limits=[1e6] * 7,
                   selection=[1, 0, 0, 0, 0, 0], friction_compensation=0.0)
    law.reset(tau_init=robot.gravity)
    tau = law.compute(q, np.zeros(7), robot.jacobian, robot.mass_matrix, robot.nonlinear,
                      robot.gravity, x, quat, x, quat, np.zeros(6),
                      CL.stiffness_matrix([600.0] * 3 + [15.0] * 3), np.zeros(6), DT,
                      np.zeros(6), a_d)
    ddq = np.linalg.solve(robot.mass_matrix, tau - robot.nonlinear)
    ddx = robot.jacobian @ ddq
    np.testing.assert_allclose(ddx, [0.0, *a_d[1:]], atol=1e-4)   # Lambda is regularised
    # and the coupling is real here: the masked wrench would accelerate x
    lam = np.linalg.inv(robot.jacobian @ np.linalg.solve(robot.mass_matrix, robot.jacobian.T))
    masked = lam @ (a_d * [0, 1, 1, 1, 1, 1]) * [0, 1, 1, 1, 1, 1]
    assert abs((np.linalg.inv(lam) @ masked)[0]) > 0.01


# ------------------------------------------------------------ compiled vs reference
@pytest.mark.skipif(shutil.which('gcc') is None, reason='no C compiler: nothing built')
def test_the_compiled_backend_is_built():
    assert CL.FAST_BACKEND, 'lfd_ros.core.control._fastlaw did not build (see setup.py ext_modules)'
    assert make_law(backend='auto').backend == 'c'


def _random_tick_inputs(rng, robot, k):
    q = np.array(HOME_Q['whiteboard']) + 0.3 * np.sin(0.01 * k + np.arange(7))
    dq = 0.4 * np.cos(0.013 * k + np.arange(7))
    robot.update(q, dq)
    pos_d = robot.tcp_position + 0.02 * rng.standard_normal(3)
    quat_d = Q.normalize(robot.tcp_quaternion + 0.05 * rng.standard_normal(4))
    k_d = np.diag(np.r_[rng.uniform(40, 600, 3), rng.uniform(3, 15, 3)])
    if k % 7 == 0:                                   # a full (non-diagonal) stiffness
        a = rng.standard_normal((6, 6))
        k_d = k_d + 5.0 * a @ a.T
    twist = rng.standard_normal(6) * 0.1 if k % 2 else None
    accel = rng.standard_normal(6) if k % 3 else None
    return (q, dq, robot.jacobian, robot.mass_matrix, robot.nonlinear, robot.gravity,
            robot.tcp_position, robot.tcp_quaternion, pos_d, quat_d,
            3.0 * rng.standard_normal(6), k_d, 3.0 * rng.standard_normal(6), 0.001, twist,
            accel)


@pytest.mark.skipif(not CL.FAST_BACKEND, reason='compiled backend not built')
@pytest.mark.parametrize('case', range(8))
def test_compiled_tick_equals_the_reference_over_sequences(robot, case, backend):
    """The same random inputs, 150 ticks, each option in turn: torques, stiffness, tank,
    force integral and saturation agree to rounding (the state evolves identically)."""
    if backend != 'numpy':
        pytest.skip('one comparison per case')
    rng = np.random.default_rng(case)
    from lfd_ros.core.robot_model import JOINT_DAMPING, JOINT_FRICTION
    kw = dict(selection=[1, 0, 0, 0, 0, 0] if case % 2 else [0] * 6,
              friction_compensation=0.9, friction_coulomb=JOINT_FRICTION,
              friction_viscous=JOINT_DAMPING,
              friction_sign=('torque', 'velocity', 'reference', 'blend')[case % 4],
              force_kp=rng.random(6), force_ki=10 * rng.random(6),
              force_contact_threshold=[1.0] * 3 + [0.05] * 3, force_damping=5 * rng.random(6),
              gravity_compensation=case != 5, coriolis_compensation=case != 6,
              tank_initial=0.02 if case == 3 else 0.5)     # case 3: the tank scales changes
    laws = [make_law(**kw, backend=b) for b in ('numpy', 'c')]
    robot.update(np.array(HOME_Q['whiteboard']), np.zeros(7))
    for law in laws:
        law.reset(tau_init=robot.gravity)
    scaled = 0
    for k in range(150):
        args = _random_tick_inputs(rng, robot, k)
        out = [law.compute(*args).copy() for law in laws]
        np.testing.assert_allclose(out[1], out[0], rtol=1e-10, atol=1e-10)
        ref, fast = laws
        np.testing.assert_allclose(fast.k, ref.k, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast.damping, ref.damping, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(fast.force_pi.integral, ref.force_pi.integral, atol=1e-12)
        assert abs(fast.tank.energy - ref.tank.energy) < 1e-12
        assert fast.last.n_limited == ref.last.n_limited
        assert fast.last.tank_fraction == pytest.approx(ref.last.tank_fraction, abs=1e-12)
        scaled += ref.last.tank_fraction < 1.0
    assert laws[0].tank.n_scaled == laws[1].tank.n_scaled
    if case == 3:
        assert scaled > 0           # the scaled branch was exercised


@pytest.mark.skipif(not CL.FAST_BACKEND, reason='compiled backend not built')
def test_bound_tick_equals_compute(robot, backend):
    """compute_bound on arrays bound once (the controller node's path) = compute."""
    if backend != 'numpy':
        pytest.skip('one comparison')
    rng = np.random.default_rng(3)
    bufs = dict(q=np.zeros(7), dq=np.zeros(7), pos_d=np.zeros(3), quat_d=np.zeros(4),
                wd=np.zeros(6), kd=np.zeros((6, 6)), wm=np.zeros(6), tw=np.zeros(6),
                ac=np.zeros(6))
    plain, bound = (make_law(selection=[1, 0, 0, 0, 0, 0], backend='c') for _ in range(2))
    assert bound.bind(bufs['q'], bufs['dq'], robot.jacobian, robot.mass_matrix,
                      robot.nonlinear, robot.gravity, robot.tcp_position,
                      robot.tcp_quaternion, bufs['pos_d'], bufs['quat_d'], bufs['wd'],
                      bufs['kd'], bufs['wm'], bufs['tw'], bufs['ac'])
    robot.update(np.array(HOME_Q['whiteboard']), np.zeros(7))
    plain.reset(tau_init=robot.gravity)
    bound.reset(tau_init=robot.gravity)
    for k in range(100):
        a = _random_tick_inputs(rng, robot, k)
        for key, v in zip(('q', 'dq'), a[:2]):
            bufs[key][:] = v
        robot.update(bufs['q'], bufs['dq'])
        for key, v in zip(('pos_d', 'quat_d', 'wd', 'kd', 'wm'), a[8:13]):
            bufs[key][:] = v
        use = a[14] is not None and a[15] is not None
        if use:
            bufs['tw'][:], bufs['ac'][:] = a[14], a[15]
        ref = plain.compute(bufs['q'], bufs['dq'], robot.jacobian, robot.mass_matrix,
                            robot.nonlinear, robot.gravity, robot.tcp_position,
                            robot.tcp_quaternion, *a[8:13], 0.001,
                            bufs['tw'] if use else None, bufs['ac'] if use else None).copy()
        np.testing.assert_array_equal(bound.compute_bound(0.001, use, use), ref)
    bufs['q'][0] = np.nan                        # the fallback path of the bound tick
    robot.update(np.where(np.isnan(bufs['q']), 0.0, bufs['q']), bufs['dq'])
    tau = bound.compute_bound(0.001, False, False)
    assert bound.last.nonfinite and np.all(np.isfinite(tau))


# ---------------------------------------------------------------------------------------
# the constraint frame: S applied in a rotated frame
# ---------------------------------------------------------------------------------------

def _r6(quat_wxyz):
    """blockdiag(R, R) by scipy (independent of the law's frame_rotation)."""
    r = Rotation.from_quat(Q.xyzw_from_wxyz(quat_wxyz)).as_matrix()
    out = np.zeros((6, 6))
    out[:3, :3] = out[3:, 3:] = r
    return out


def _pre_rotated(args, quat_c):
    """The tick's inputs (as _random_tick_inputs) expressed in the constraint frame
    quat_c, built by hand: J_c = R6^T J, poses seen from that frame, wrenches, twist,
    acceleration R6^T, stiffness R6^T K R6 -- what the identity-frame law then gets."""
    (q, dq, jac, mass, nle, grav, pos, quat, pos_d, quat_d, wd, kd, wm, dt, tw,
     ac) = args
    r6 = _r6(quat_c)
    r = r6[:3, :3]
    qc_inv = Q.conjugate(quat_c)
    return (q, dq, r6.T @ jac, mass, nle, grav, r.T @ pos, Q.multiply(qc_inv, quat),
            r.T @ pos_d, Q.multiply(qc_inv, quat_d), r6.T @ wd, r6.T @ kd @ r6, r6.T @ wm,
            dt, None if tw is None else r6.T @ tw, None if ac is None else r6.T @ ac)


def _frame_law_kw(rng, case):
    from lfd_ros.core.robot_model import JOINT_DAMPING, JOINT_FRICTION
    return dict(selection=([1, 0, 0, 0, 0, 0], [0, 1, 1, 0, 0, 1], [1, 1, 0, 1, 0, 0],
                           [0, 0, 1, 0, 0, 0])[case % 4],
                friction_compensation=0.9, friction_coulomb=JOINT_FRICTION,
                friction_viscous=JOINT_DAMPING,
                friction_sign=('torque', 'velocity', 'reference', 'blend')[case % 4],
                force_kp=rng.random(6), force_ki=10 * rng.random(6),
                force_contact_threshold=[1.0] * 3 + [0.05] * 3,
                force_damping=5 * rng.random(6), tank_initial=0.02 if case == 3 else 0.5)


@pytest.mark.parametrize('case', range(4))
def test_selection_in_a_constraint_frame_is_the_law_on_pre_rotated_inputs(robot, case):
    """With a random constant R_c, the law with S in that frame gives the torques of the
    base-frame law fed with every input rotated into the frame by hand (150 ticks: the
    state -- reached K, force integral, filter, tank -- evolves alike)."""
    rng = np.random.default_rng(100 + case)
    quat_c = random_quat(rng)
    kw = _frame_law_kw(rng, case)
    framed = make_law(**kw, constraint_frame=quat_c)
    reference = make_law(**kw)
    robot.update(np.array(HOME_Q['whiteboard']), np.zeros(7))
    for law in (framed, reference):
        law.reset(tau_init=robot.gravity)
    np.testing.assert_allclose(framed.frame, quat_c, atol=1e-15)
    worst = 0.0
    for k in range(150):
        args = _random_tick_inputs(rng, robot, k)
        tau = framed.compute(*args).copy()
        ref = reference.compute(*_pre_rotated(args, quat_c)).copy()
        np.testing.assert_allclose(tau, ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(framed.k, reference.k, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(framed.force_pi.integral, reference.force_pi.integral,
                                   atol=1e-9)
        assert framed.tank.energy == pytest.approx(reference.tank.energy, abs=1e-12)
        worst = max(worst, np.abs(tau - ref).max())
    assert not np.allclose(tau, reference.compute(*args))   # the frame matters here
    print(f'case {case}: max |tau - tau_reference| {worst:.2e} Nm')


def test_identity_frame_is_bit_identical_to_the_base_axes_law(robot):
    """The identity frame, given explicitly (either sign), or reached again after a
    rotation, runs the base-axes law bit for bit."""
    rng = np.random.default_rng(7)
    kw = _frame_law_kw(rng, 1)
    laws = [make_law(**kw), make_law(**kw, constraint_frame=[1.0, 0, 0, 0]),
            make_law(**kw, constraint_frame=[-1.0, 0, 0, 0]),
            make_law(**kw, constraint_frame=Q.quat_from_rotvec([0.3, 0.0, 0.0]))]
    robot.update(np.array(HOME_Q['whiteboard']), np.zeros(7))
    for law in laws:
        law.reset(tau_init=robot.gravity)
    laws[3].set_frame([1.0, 0.0, 0.0, 0.0])        # back to identity before the first tick
    for k in range(100):
        args = _random_tick_inputs(rng, robot, k)
        taus = [law.compute(*args).copy() for law in laws]
        for tau, law in zip(taus[1:], laws[1:]):
            np.testing.assert_array_equal(tau, taus[0])
            np.testing.assert_array_equal(law.k, laws[0].k)


@pytest.mark.skipif(not CL.FAST_BACKEND, reason='compiled backend not built')
@pytest.mark.parametrize('case', range(4))
def test_compiled_tick_equals_the_reference_with_a_rotating_frame(robot, case, backend):
    """A frame that turns every tick (with jumps, and passing through identity), numpy vs
    C: torques to 1e-10, and the state (K, damping, integral, tank, its scaling) alike;
    also through bind() with the frame written in place, as lfd_controller does."""
    if backend != 'numpy':
        pytest.skip('one comparison per case')
    rng = np.random.default_rng(200 + case)
    kw = _frame_law_kw(rng, case)
    kw['tank_initial'] = 0.011 if case % 2 else 0.5          # odd: the tank scales
    laws = [make_law(**kw, backend=b) for b in ('numpy', 'c', 'c')]
    bufs = dict(q=np.zeros(7), dq=np.zeros(7), pos_d=np.zeros(3), quat_d=np.zeros(4),
                wd=np.zeros(6), kd=np.zeros((6, 6)), wm=np.zeros(6), tw=np.zeros(6),
                ac=np.zeros(6))
    bound = laws[2]
    assert bound.bind(bufs['q'], bufs['dq'], robot.jacobian, robot.mass_matrix,
                      robot.nonlinear, robot.gravity, robot.tcp_position,
                      robot.tcp_quaternion, bufs['pos_d'], bufs['quat_d'], bufs['wd'],
                      bufs['kd'], bufs['wm'], bufs['tw'], bufs['ac'])
    robot.update(np.array(HOME_Q['whiteboard']), np.zeros(7))
    for law in laws:
        law.reset(tau_init=robot.gravity)
    axis = rng.standard_normal(3)
    frame = Q.IDENTITY.copy()
    scaled = 0
    for k in range(200):
        if k % 50 == 25:
            frame = random_quat(rng)                          # a jump
        elif k % 50 == 0:
            frame = Q.IDENTITY.copy()
        else:
            frame = Q.multiply(Q.quat_from_rotvec(0.02 * axis), frame)
        args = _random_tick_inputs(rng, robot, k)
        laws[0].set_frame(frame)
        laws[1].set_frame(frame)
        bound.frame[:] = laws[0].frame                        # in place, read by the tick
        for key, v in zip(('q', 'dq'), args[:2]):
            bufs[key][:] = v
        for key, v in zip(('pos_d', 'quat_d', 'wd', 'kd', 'wm'), args[8:13]):
            bufs[key][:] = v
        use = args[14] is not None and args[15] is not None
        if use:
            bufs['tw'][:], bufs['ac'][:] = args[14], args[15]
        call = list(args)
        if not use:
            call[14] = call[15] = None
        out = [law.compute(*call).copy() for law in laws[:2]]
        out.append(bound.compute_bound(0.001, use, use).copy())
        ref = laws[0]
        for fast in laws[1:]:
            np.testing.assert_allclose(fast.tau, ref.tau, rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(fast.k, ref.k, rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(fast.damping, ref.damping, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(fast.force_pi.integral, ref.force_pi.integral,
                                       atol=1e-12)
            assert abs(fast.tank.energy - ref.tank.energy) < 1e-12
            assert fast.last.frame_scale == pytest.approx(ref.last.frame_scale, abs=1e-12)
            assert fast.last.tank_fraction == pytest.approx(ref.last.tank_fraction,
                                                            abs=1e-12)
            assert fast.last.n_limited == ref.last.n_limited
            np.testing.assert_array_equal(fast._frame_prev, ref._frame_prev)
        scaled += ref.last.frame_scale < 1.0
    assert laws[0].tank.n_scaled == laws[1].tank.n_scaled == bound.tank.n_scaled
    if case % 2:
        assert scaled > 0                       # the tank had to soften a rotation


def test_frame_rotation_keeps_a_held_force_integral(robot):
    """A force integral built along the constraint x axis and then held (K_I = 0) stays
    attached to that axis when the frame turns by 5 deg: the torque is the one of the
    turned geometry, J^T R6_new S (F_d + I), with the integral unchanged -- the jump is
    the geometry's, well below the one of dropping or mis-projecting the integral."""
    q, x, quat = _state(robot, np.random.default_rng(41))
    law = make_law(selection=[1, 0, 0, 0, 0, 0], q_nullspace=q, torque_rate_limit=1e9,
                   torque_limits=[1e6] * 7, force_kp=0.0, force_ki=20.0,
                   force_contact_threshold=1.0, force_filter_cutoff=0.0,
                   force_integral_limit=10.0)
    robot.update(q, np.zeros(7))
    law.reset(tau_init=robot.gravity)
    frame_a = Q.quat_from_rotvec([0.2, -0.5, 0.9])
    frame_b = Q.multiply(frame_a, Q.quat_from_rotvec([0.0, 0.0, np.radians(5.0)]))  # about z_c
    law.set_frame(frame_a)
    k = CL.stiffness_matrix([600.0] * 3 + [15.0] * 3)
    e_x = np.array([1.0, 0, 0, 0, 0, 0])

    def tick(frame):
        r6 = _r6(frame)        # desired 5 N and measured 3 N along the (turning) normal x_c
        return law.compute(q, np.zeros(7), robot.jacobian, robot.mass_matrix,
                           robot.nonlinear, robot.gravity, x, quat, x, quat, r6 @ (5.0 * e_x),
                           k, r6 @ (3.0 * e_x), DT).copy()

    for _ in range(100):                           # in contact: K_I (5 - 3) N per second
        tau_a = tick(frame_a)
    held = law.force_pi.integral.copy()
    np.testing.assert_allclose(held, [100 * DT * 20.0 * 2.0, 0, 0, 0, 0, 0], atol=1e-9)
    law.force_pi.ki[:] = 0.0                       # hold it
    tau_a = tick(frame_a)
    law.set_frame(frame_b)
    tau_b = tick(frame_b)
    np.testing.assert_array_equal(law.force_pi.integral, held)
    jt = robot.jacobian.T
    for tau, frame in ((tau_a, frame_a), (tau_b, frame_b)):
        expected = robot.gravity + jt @ (_r6(frame) @ ((5.0 + held[0]) * e_x))
        np.testing.assert_allclose(tau, expected, atol=1e-9)
    jump = np.abs(tau_b - tau_a).max()
    geometry = np.abs(jt @ ((_r6(frame_b) - _r6(frame_a)) @ ((5.0 + held[0]) * e_x))).max()
    dropped = np.abs(jt @ (_r6(frame_a) @ (held[0] * e_x))).max()
    print(f'5 deg turn, integral {held[0]:.2f} N held: torque jump {jump:.4f} Nm (geometry '
          f'{geometry:.4f} Nm; dropping the integral: {dropped:.4f} Nm)')
    assert jump == pytest.approx(geometry, rel=1e-9)
    assert jump < 0.3 * dropped
    assert law.last.frame_scale == 1.0 and law.tank.energy == pytest.approx(0.5)  # no spring


def _frame_schedule(i):
    """Constraint frame of tick i: x_c along base y at first (a 4 cm error along base y
    is then on the force axis: no spring), turned to base axes in 50 ms at t = 0.1 s (the
    spring appears at 4 cm), then swinging +-30 deg about z and +-10 deg about x."""
    t = i * DT
    if t < 0.1:
        a = np.pi / 2
    elif t < 0.15:
        a = np.pi / 2 * (1.0 - (t - 0.1) / 0.05)
    else:
        a = np.radians(30.0) * np.sin(2 * np.pi * (t - 0.15) / 0.5)
    return Q.multiply(Q.quat_from_rotvec([0.0, 0.0, a]),
                      Q.quat_from_rotvec([a / 3.0 if t >= 0.15 else 0.0, 0.0, 0.0]))


def test_a_rotating_frame_is_passive_with_the_tank(robot):
    """S = x of a rotating frame (F_d = 0): the spring on the other axes turns with the
    frame; turning it onto a 4 cm error injects 0.5 K e^2 = 0.48 J without the tank. With
    it, robot + spring + tank never gains energy and the tank never goes below its floor."""
    robot.update(HOME_Q['empty'], np.zeros(7))
    x0, quat0 = robot.tcp_position.copy(), robot.tcp_quaternion.copy()
    q_start = robot.inverse_kinematics(x0 + [0.0, 0.04, 0.0], quat0, HOME_Q['empty'])
    common = dict(selection=[1, 0, 0, 0, 0, 0], stiffness=[600.0] * 3 + [15.0] * 3,
                  damping_ratio=0.15, nullspace_stiffness=0.0, nullspace_damping=0.5,
                  coriolis_compensation=False, force_kp=0.0, force_ki=0.0,
                  force_damping=[30.0, 0, 0, 0, 0, 0])
    # (D_f on the force axis, as a force axis has (config/controller_drawing.yaml): with
    # none the arm coasts along it, and the semi-implicit Euler plant then gains ~1 % of
    # the energy over 2.5 s -- halved with each halving of the step, so discretisation)
    k = CL.stiffness_matrix([600.0] * 3 + [15.0] * 3)
    results = {}
    for name, tank in (('no tank', dict(tank_initial=1e6, tank_max=1e6, tank_min=0.0)),
                       ('tank', dict(tank_initial=0.05, tank_max=1.0, tank_min=0.01))):
        law = make_law(**common, **tank, constraint_frame=_frame_schedule(0))
        plant = Plant(robot, q_start)
        robot.update(plant.q, plant.dq)
        law.reset(tau_init=robot.gravity)
        data = robot.model.createData()
        energy, tank_e, scales = [], [], []
        for i in range(2500):
            robot.update(plant.q, plant.dq)
            x, quat = robot.tcp_position.copy(), robot.tcp_quaternion.copy()
            frame = _frame_schedule(i)
            law.set_frame(frame)
            tau = law.compute(plant.q, plant.dq, robot.jacobian, robot.mass_matrix,
                              robot.nonlinear, robot.gravity, x, quat, x0, quat0,
                              np.zeros(6), k, np.zeros(6), DT).copy()
            # the spring energy the law holds: its reached K (constraint frame) on the
            # elongation seen in that frame (K is zero on the force axis)
            e_c = _r6(frame).T @ np.concatenate([x0 - x, CL.orientation_error(quat0, quat)])
            m = pin.crba(robot.model, data, plant.q)
            m = np.triu(m) + np.triu(m, 1).T
            energy.append(0.5 * plant.dq @ m @ plant.dq + 0.5 * e_c @ law.k @ e_c)
            tank_e.append(law.tank.energy)
            scales.append(law.last.frame_scale)
            plant.step(tau)
        results[name] = np.array(energy), np.array(tank_e), np.array(scales)
        print(f'{name}: robot+spring energy start {energy[0]:.4f} J, max {max(energy):.4f} '
              f'J, end {energy[-1]:.4f} J; tank min {min(tank_e):.4f} J, end {tank_e[-1]:.4f} '
              f'J; rotations softened on {int(np.sum(np.array(scales) < 1))} ticks')
    e_free, _, _ = results['no tank']
    assert e_free[0] < 1e-4                         # the error starts on the force axis
    assert e_free.max() > 0.4                       # turning the spring onto it: ~0.48 J
    e_tank, tank_e, scales = results['tank']
    total0 = e_tank[0] + 0.05
    assert np.max(e_tank + tank_e) <= 1.01 * total0      # never gains energy
    assert tank_e.min() >= 0.01 - 1e-12                  # never below the floor
    assert np.any(scales < 1.0)                          # the tank had to step in
    assert e_tank[-1] < 0.1 * total0                     # and the arm settles
