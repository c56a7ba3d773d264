"""The pose DMP: learning (3.4.1-3.4.4) and reproduction of position, orientation, wrench
and sigma profiles.

One shared canonical system (12) drives

* a translational DMP in the revised form of Pastor et al. (14)-(15), one transformation
  system per axis x, y, z [m];
* an orientation DMP on the quaternion error ``e_q = 2 log(q_g * conj(q))`` (16), (20)-(21),
  after Koutras & Doulgeri, with the three corrections of 3.4.3, each switchable
  (:class:`DMPConfig` ``continuity``, ``singularity_hold``, ``goal_flip``);
* the wrench (6) and sigma (12) profiles, approximated by the basis functions alone
  (3.4.4): no transformation system, the value is read off at the current phase.

Notation (per dimension; ``K``, ``D = 2 sqrt(K)`` scalars shared by all dimensions; the
forcing terms ``f``, ``F`` and the phase ``s`` are those of :mod:`lfd_ros.core.dmp.basis`):

.. math::

    \\tau \\dot v = K (g - x) - D v - K (g - x_0) s + K f(s), \\qquad \\tau \\dot x = v  (14)

    \\tau \\dot z = -K e_q - D z + K e_{q0} s + K F(s), \\qquad \\tau \\dot e_q = z  (20)

Two notes on the printed equations (both checked by the reproduction tests):

* (20) is (14) for ``x -> e_q``, ``g -> 0``, so the learning target consistent with (20) is
  ``F_d = e_q + (D tau de_q + tau^2 dde_q)/K - e_q0 s``. (21) as printed has the signs of
  the ``e_q`` and ``e_q0 s`` terms swapped; with it the DMP would not reproduce the
  demonstration. We use the target consistent with (20).
* The inverse of (16) is ``q = exp(-e_q/2) * q_g`` (Koutras & Doulgeri); (19) as printed
  omits the minus sign. :func:`quaternion_from_error` is tested as the inverse of
  :func:`quaternion_error`.

Design choices (the thesis leaves them open):

* Rest after the demonstration: (13)/(15) take ``x_g = x_d(T)``, a demonstration that
  ends at rest at its goal. For ``t > tau`` the normalised basis is soon the last kernel
  alone, so (10) becomes ``w_N s``, and the DMP comes to rest at the goal only if that
  cancels the ``K (g - x_0) s`` term: ``w_N = g - x_0`` (orientation: ``-e_q0``). The fit
  therefore fixes the last weight to that value and solves for the others. Left free,
  ``w_N`` is set by the last few samples alone, carries their noise amplified by
  ``1/s(tau) = e^alpha``, and the DMP drifts away from the goal after ``tau`` (visibly
  so on the bundled watering mean demonstration). After ``tau``
  the remaining error to a *new* goal is that of (14) itself: the term
  ``K ((g - x_0) - (g' - x_0')) s`` decays with the phase and leaves an offset of about
  ``K / (K - D alpha + alpha^2) |(g' - x_0') - (g - x_0)| s(t)`` (gain 2.8 for K = 100,
  alpha = 4; e.g. 2.2 mm for a 0.15 m goal shift 3 s after tau = 9.6 s). A rollout with
  ``settle`` runs on past ``tau`` until that offset is within a tolerance.
* Derivatives of the demonstration: ``np.gradient`` with the sample times (second-order
  central differences inside, first-order one-sided at the ends; non-uniform spacing
  allowed), applied twice for the second derivative. The velocity of the first and the
  last sample is set to 0 before the second pass: a DMP starts at rest
  (``v(0) = z(0) = 0``) and ends at rest, and a one-sided difference of noisy samples
  would otherwise hand the fit an initial velocity the DMP does not have. The free
  response to that mismatch, ``~tau v_d(0) / (sqrt(K) e)``, dominated the reproduction
  error of noisy demonstrations.
* Wrench and sigma profiles (3.4.4): approximated with the same normalised kernels, but
  *without* the ``s`` factor of (10). That factor exists so that a DMP's forcing term
  vanishes and the spring-damper converges; a profile has no spring-damper, and with the
  factor the fit would have to amplify the last weights by ``exp(alpha)`` and the value
  would decay to 0 as soon as ``t > tau``. For ``t > tau`` the profile is held at its value
  at ``t = tau``. Sigma is clipped at 0 (a standard deviation).
* A DMP starts at rest (``v(0) = z(0) = 0``); demonstrations are expected to start at rest.

Reproduction, offline (:meth:`PoseDMP.rollout`) and online (:meth:`PoseDMP.stepper`), is
integrated by the one fixed-step RK4 of :mod:`lfd_ros.core.dmp.integrate`.
"""
import math
from dataclasses import dataclass, fields

import numpy as np

from lfd_ros.core import quaternion as quat
from lfd_ros.core.dmp.basis import Basis, kernel_centers_widths, ridge
from lfd_ros.core.checks import finite_array, unit_quaternions
from lfd_ros.core.dmp.integrate import TransformationRK4, default_max_substep
from lfd_ros.core.dmp.orientation import quaternion_error, quaternion_from_error
from lfd_ros.core.dmp.stepper import DMPStepper

__all__ = [
    'DMPConfig', 'DMPTrajectory', 'PoseDMP', 'quaternion_error', 'quaternion_from_error',
    'hold_singularity', 'goal_distance', 'SETTLE_TOLERANCE', 'DMP_ARRAYS_VERSION',
]

#: Version of the :meth:`PoseDMP.to_arrays` layout.
DMP_ARRAYS_VERSION = 1
#: Default ``settle`` tolerance of a rollout: position [m], rotation angle [rad].
SETTLE_TOLERANCE = (1e-4, 1e-3)
#: A settling rollout stops at this many ``tau`` at the latest (the phase has decayed
#: to ``exp(-5 alpha)`` there).
SETTLE_LIMIT_TAUS = 5.0
_TWO_PI = 2.0 * math.pi


@dataclass
class DMPConfig:
    """Hyper-parameters of the DMP (Appendix B defaults).

    Attributes
    ----------
    n_kernels : int
        Number N of Gaussian kernels per dimension (500).
    stiffness : float
        Spring constant K of the transformation systems (100); D = 2 sqrt(K).
    alpha : float
        Decay rate of the canonical system (12); ``s(tau) = exp(-alpha)``.
    theta_thres : float
        Singularity-avoidance region around ``|e_q| = 2 pi`` [rad] (0.02).
    max_step : float
        Largest integration step [s] (0.1, Appendix B's RK45 ``max_step``): an upper bound
        on the RK4 substep, whose default (:func:`~lfd_ros.core.dmp.integrate.default_max_substep`)
        is normally far smaller.
    regularization : float
        Ridge regularisation, relative to ``trace(A^T A) / N``.
    continuity, singularity_hold, goal_flip : bool
        Corrections i, ii, iii of 3.4.3.
    """

    n_kernels: int = 500
    stiffness: float = 100.0
    alpha: float = 4.0
    theta_thres: float = 0.02
    max_step: float = 0.1
    regularization: float = 1e-8
    continuity: bool = True
    singularity_hold: bool = True
    goal_flip: bool = True

    def __post_init__(self):
        if int(self.n_kernels) != self.n_kernels or self.n_kernels < 2:
            raise ValueError(f'n_kernels must be an integer >= 2, got {self.n_kernels}')
        self.n_kernels = int(self.n_kernels)
        for name in ('stiffness', 'alpha', 'max_step'):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {v}')
            setattr(self, name, v)
        for name in ('theta_thres', 'regularization'):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {v}')
            setattr(self, name, v)
        if self.theta_thres >= math.pi:
            raise ValueError(f'theta_thres must be < pi rad, got {self.theta_thres}')
        for name in ('continuity', 'singularity_hold', 'goal_flip'):
            setattr(self, name, bool(getattr(self, name)))

    @property
    def damping(self):
        """D = 2 sqrt(K): critical damping of the transformation systems."""
        return 2.0 * math.sqrt(self.stiffness)

    @classmethod
    def from_params(cls, params, prefix='dmp.'):
        """Build from flattened params (``dmp.n_kernels`` ... of config/learner.yaml).

        Missing keys keep their defaults.
        """
        kw = {f.name: params[prefix + f.name] for f in fields(cls) if prefix + f.name in params}
        return cls(**kw)


@dataclass
class DMPTrajectory:
    """A rolled-out trajectory.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time from the start of the motion [s].
    position : ndarray, shape (n, 3)
        Position [m].
    quaternion : ndarray, shape (n, 4)
        Orientation (w, x, y, z), sign-continuous in time (it starts with the sign of the
        given start quaternion).
    wrench : ndarray, shape (n, 6) or None
        Force [N] and torque [Nm], if a wrench profile was learned.
    sigma : ndarray, shape (n, 12) or None
        Standard deviations (SIGMA_DIMS order), if learned.
    covariance : ndarray, shape (n, 6) or None
        Off-diagonal covariances of position [m^2] and rotation vector [rad^2]
        (:func:`lfd_ros.core.stiffness.covariance_pairs`), if learned.
    constraint : ndarray, shape (n, 4) or None
        The identified constraint frame's profile
        (:data:`lfd_ros.core.constraint_frame.CONSTRAINT_PROFILE`), if learned.
    """

    t: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    wrench: np.ndarray = None
    sigma: np.ndarray = None
    covariance: np.ndarray = None
    constraint: np.ndarray = None


# ---------------------------------------------------------------------- orientation helpers
def hold_singularity(e_q, theta_thres):
    """Correction ii of 3.4.3: keep the previous ``e_q`` near ``|e_q| = 2 pi``.

    Every sample with ``|e_q| > 2 pi - theta_thres`` takes the value of the last sample
    before it outside that region (leading samples inside it take the first sample
    outside it). Vectorised forward fill.

    Parameters
    ----------
    e_q : array-like, shape (n, 3)
        Quaternion errors [rad].
    theta_thres : float
        Width of the avoided region [rad].

    Returns
    -------
    held : ndarray, shape (n, 3)
    mask : ndarray of bool, shape (n,)
        True where a sample was replaced.
    """
    e_q = np.asarray(e_q, dtype=float)
    mask = np.linalg.norm(e_q, axis=-1) > _TWO_PI - theta_thres
    if mask.all():  # nothing to hold on to: leave the demonstration as it is
        return e_q.copy(), np.zeros_like(mask)
    if not mask.any():
        return e_q.copy(), mask
    n = e_q.shape[0]
    idx = np.where(mask, -1, np.arange(n))
    idx = np.maximum.accumulate(idx)
    idx[idx < 0] = np.argmin(mask)  # first sample outside the region
    return e_q[idx], mask


def goal_distance(position, quaternion, goal_position, goal_quaternion):
    """Distance of poses to a goal: position [m] ``(n,)`` and rotation angle [rad] ``(n,)``
    (sign-blind, in ``[0, pi]``)."""
    dp = np.linalg.norm(np.asarray(position, dtype=float) - goal_position, axis=-1)
    return dp, quat.rotation_angle(quaternion, goal_quaternion)


# ---------------------------------------------------------------------- validation
def _positive(name, value):
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f'{name} must be finite and > 0, got {value}')
    return v


# ---------------------------------------------------------------------- the DMP
class PoseDMP:
    """Pose DMP (position + orientation) with wrench and sigma profiles.

    Learned state (trailing underscores; set by :meth:`fit` or :meth:`from_arrays`):
    ``start_position_`` (3,) [m], ``start_quaternion_`` (4,), ``goal_position_`` (3,) [m],
    ``goal_quaternion_`` (4,) (after the continuity correction), ``tau_`` [s] (duration of
    the demonstration), ``weights_position_`` (N, 3), ``weights_orientation_`` (N, 3),
    ``weights_wrench_`` (N, 6) or None, ``weights_sigma_`` (N, 12) or None,
    ``weights_covariance_`` (N, 6) or None (the off-diagonal covariances, for the full
    stiffness), ``weights_constraint_`` (N, 4) or None (the constraint frame's profile),
    ``same_hemisphere_`` (``q_g . q_0 >= 0`` in training), ``centers_``, ``widths_`` (N,).
    """

    def __init__(self, config=None):
        self.config = DMPConfig() if config is None else config
        self.start_position_ = None
        self.start_quaternion_ = None
        self.goal_position_ = None
        self.goal_quaternion_ = None
        self.tau_ = None
        self.weights_position_ = None
        self.weights_orientation_ = None
        self.weights_wrench_ = None
        self.weights_sigma_ = None
        self.weights_covariance_ = None
        self.weights_constraint_ = None
        self.same_hemisphere_ = None
        self.centers_ = None
        self.widths_ = None
        self._basis = None

    # ------------------------------------------------------------------ learning
    @classmethod
    def fit(cls, t, position, quaternion, wrench=None, sigma=None, config=None,
            covariance=None, constraint=None):
        """Learn from one (mean) demonstration.

        Parameters
        ----------
        t : array-like, shape (n,)
            Strictly increasing sample times [s], n >= 3 (need not start at 0).
        position : array-like, shape (n, 3)
            Positions [m].
        quaternion : array-like, shape (n, 4)
            Unit quaternions (w, x, y, z), any signs.
        wrench : array-like, shape (n, 6), optional
            Force [N] and torque [Nm] profile to encode (3.4.4).
        sigma : array-like, shape (n, 12), optional
            Standard deviations to encode (3.4.4); None for a single demonstration.
        config : DMPConfig, optional
        covariance : array-like, shape (n, 6), optional
            Off-diagonal covariances to encode like sigma (the full stiffness).
        constraint : array-like, shape (n, 4), optional
            Constraint-frame profile to encode like the wrench.

        Returns
        -------
        PoseDMP
        """
        self = cls(config)
        cfg = self.config
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or t.shape[0] < 3:
            raise ValueError(f't: expected shape (n,) with n >= 3, got {t.shape}')
        n = t.shape[0]
        if not np.all(np.isfinite(t)):
            raise ValueError('t: contains NaN or inf')
        if np.any(np.diff(t) <= 0.0):
            raise ValueError('t: sample times must be strictly increasing')
        x = finite_array('position', position, (n, 3))
        q = unit_quaternions('quaternion', quaternion, (n, 4))
        w = None if wrench is None else finite_array('wrench', wrench, (n, 6))
        sg = None if sigma is None else finite_array('sigma', sigma, (n, 12))
        if sg is not None and np.any(sg < 0.0):
            raise ValueError('sigma: standard deviations must be >= 0')
        cv = None if covariance is None else finite_array('covariance', covariance, (n, 6))
        cf = None if constraint is None else finite_array('constraint', constraint, (n, 4))

        t = t - t[0]
        tau = float(t[-1])
        if cfg.continuity:  # correction i
            q = quat.make_continuous(q)
        q0, qg = q[0].copy(), q[-1].copy()
        e = quaternion_error(qg, q)  # (16)
        if cfg.singularity_hold:  # correction ii
            e, _ = hold_singularity(e, cfg.theta_thres)

        self.centers_, self.widths_ = kernel_centers_widths(cfg.n_kernels, cfg.alpha)
        self._basis = Basis(self.centers_, self.widths_)
        u = t / tau
        s = np.exp(-cfg.alpha * u)
        k, d = cfg.stiffness, cfg.damping
        g, x0 = x[-1], x[0]
        e0 = e[0]

        def derivatives(y):
            dy = np.gradient(y, t, axis=0)
            dy[0] = dy[-1] = 0.0  # a DMP starts and ends at rest (module docstring)
            return dy, np.gradient(dy, t, axis=0)

        dx, ddx = derivatives(x)
        de, dde = derivatives(e)
        f_pos = -(g - x) + (d * tau * dx + tau * tau * ddx) / k + (g - x0) * s[:, None]  # (15)
        f_ori = e + (d * tau * de + tau * tau * dde) / k - e0 * s[:, None]  # consistent with (20)
        # the last kernel alone drives (10) for t > tau: fix its weight to the value of
        # rest at the goal, lim f/s = g - x_0, lim F/s = -e_q0 (see the module docstring)
        w_dmp = ridge(self._basis.design(u, s, scale=s), np.hstack([f_pos, f_ori]),
                       cfg.regularization, self._basis.length - 1,
                       last=np.concatenate([g - x0, -e0]))
        profiles = [a for a in (w, sg, cv, cf) if a is not None]
        if profiles:
            w_prof = ridge(self._basis.design(u, s), np.hstack(profiles), cfg.regularization,
                            self._basis.length - 1)
        self.start_position_, self.goal_position_ = x0.copy(), g.copy()
        self.start_quaternion_, self.goal_quaternion_ = q0, qg
        self.tau_ = tau
        self.weights_position_ = w_dmp[:, :3].copy()
        self.weights_orientation_ = w_dmp[:, 3:].copy()
        i = 0
        for name, a in (('wrench', w), ('sigma', sg), ('covariance', cv), ('constraint', cf)):
            if a is not None:
                setattr(self, f'weights_{name}_', w_prof[:, i:i + a.shape[1]].copy())
                i += a.shape[1]
        self.same_hemisphere_ = bool(np.dot(qg, q0) >= 0.0)
        return self

    # ------------------------------------------------------------------ reproduction
    def _check_fitted(self):
        if self.weights_position_ is None:
            raise ValueError('PoseDMP is not fitted: call fit() or from_arrays() first')

    def _task(self, start_position, start_quaternion, goal_position, goal_quaternion, tau):
        """Validated reproduction parameters, with the goal-flip correction iii applied."""
        self._check_fitted()
        x0 = self.start_position_ if start_position is None else \
            finite_array('start_position', start_position, (3,))
        g = self.goal_position_ if goal_position is None else \
            finite_array('goal_position', goal_position, (3,))
        q0 = self.start_quaternion_ if start_quaternion is None else \
            unit_quaternions('start_quaternion', start_quaternion, (4,))
        qg = self.goal_quaternion_ if goal_quaternion is None else \
            unit_quaternions('goal_quaternion', goal_quaternion, (4,))
        tau = self.tau_ if tau is None else _positive('tau', tau)
        if self.config.goal_flip and (bool(np.dot(qg, q0) >= 0.0) != self.same_hemisphere_):
            qg = -qg  # correction iii: same hemisphere relation as in training
        e0 = quaternion_error(qg, q0)
        return (np.array(x0, dtype=float), np.array(q0, dtype=float),
                np.array(g, dtype=float), np.array(qg, dtype=float), float(tau), e0)

    def _weights_dmp(self):
        return np.hstack([self.weights_position_, self.weights_orientation_])

    _PROFILES = ('wrench', 'sigma', 'covariance', 'constraint')
    _PROFILE_WIDTH = {'wrench': 6, 'sigma': 12, 'covariance': 6, 'constraint': 4}

    def _weights_profiles(self):
        parts = [getattr(self, f'weights_{n}_') for n in self._PROFILES]
        parts = [w for w in parts if w is not None]
        return np.hstack(parts) if parts else None

    def profile_slices(self):
        """name -> slice of that profile in the columns of the profile weights (the
        learned ones of 'wrench', 'sigma', 'covariance', 'constraint', in this order)."""
        out, i = {}, 0
        for name in self._PROFILES:
            w = getattr(self, f'weights_{name}_')
            if w is not None:
                out[name] = slice(i, i + w.shape[1])
                i += w.shape[1]
        return out

    def split_profiles(self, vals):
        """(wrench, sigma, covariance, constraint), each (..., k) or None, from profile
        values (..., columns of :meth:`profile_slices`); sigma clipped to >= 0."""
        sl = self.profile_slices()
        out = [vals[..., sl[n]] if n in sl else None for n in self._PROFILES]
        if out[1] is not None:
            out[1] = np.maximum(out[1], 0.0)
        return tuple(out)

    def _profiles(self, t, tau):
        """Wrench (m,6), sigma (m,12), covariance (m,6), constraint (m,4) (each or None)
        at times t, held for t > tau."""
        wp = self._weights_profiles()
        if wp is None:
            return None, None, None, None
        u = np.minimum(np.asarray(t, dtype=float) / tau, 1.0)
        i0, p = self._basis.batch(u, np.exp(-self.config.alpha * u))
        return self.split_profiles(self._basis.apply(i0, p, wp))

    def _max_substep(self, tau, max_substep=None):
        """The integrator's largest substep [s]: ``max_substep`` or the one default."""
        if max_substep is None:
            return default_max_substep(tau, self.config.n_kernels, self.config.max_step)
        return _positive('max_substep', max_substep)

    def _integrator(self, tau):
        cfg = self.config
        return TransformationRK4(cfg.stiffness, cfg.damping, tau, cfg.alpha)

    def _expand(self, t, tau, weights):
        """Basis expansion ``(m, d)`` of ``weights`` at the times ``t`` ``(m,)`` [s]."""
        u = np.asarray(t, dtype=float) / tau
        return self._basis.expand_batch(u, np.exp(-self.config.alpha * u), weights)

    def rollout(self, start_position=None, start_quaternion=None, goal_position=None,
                goal_quaternion=None, tau=None, dt=0.01, t_end=None, settle=None,
                max_substep=None):
        """Reproduce offline, sampled every ``dt``: the states :class:`DMPStepper` reaches
        by steps of ``dt`` (same integrator, same substeps).

        Parameters
        ----------
        start_position, goal_position : array-like, shape (3,), optional
            New start / goal [m] (default: the learned ones).
        start_quaternion, goal_quaternion : array-like, shape (4,), optional
            New start / goal orientation (w, x, y, z) (default: the learned ones). The goal
            is flipped to the training hemisphere relation (correction iii) if enabled.
        tau : float, optional
            Duration [s] (default: the demonstration's).
        dt : float
            Output sample period [s].
        t_end : float, optional
            Last output time [s] (default ``tau``); may exceed ``tau`` to let the DMP
            converge. With ``settle``: the earliest end.
        settle : (float, float), optional
            Position [m] and rotation-angle [rad] tolerance (e.g. :data:`SETTLE_TOLERANCE`):
            run on past ``t_end`` until the pose is within it of the goal, and stays so
            for ``tau / alpha`` (one phase time constant); end at the first such sample,
            at ``SETTLE_LIMIT_TAUS * tau`` at the latest (see :func:`goal_distance`).
        max_substep : float, optional
            Largest RK4 substep [s] (default:
            :func:`~lfd_ros.core.dmp.integrate.default_max_substep`).

        Returns
        -------
        DMPTrajectory
            Samples at ``t = 0, dt, 2 dt, ...``.
        """
        x0, q0, g, qg, tau, e0 = self._task(start_position, start_quaternion, goal_position,
                                            goal_quaternion, tau)
        dt = _positive('dt', dt)
        t_end = tau if t_end is None else float(t_end)
        if not (math.isfinite(t_end) and t_end >= 0.0):
            raise ValueError(f't_end must be finite and >= 0, got {t_end}')
        integ = self._integrator(tau)
        n_sub, h = integ.split(dt, self._max_substep(tau, max_substep))
        weights = self._weights_dmp()
        start = np.concatenate([x0, e0])
        terms = integ.goal_terms(np.concatenate([g, np.zeros(3)]), start)
        y = np.zeros((2, 6))
        y[0] = start
        block = max(1, 4096 // n_sub)  # samples per batch of basis evaluations

        def expand(t):
            return self._expand(t, tau, weights)

        def advance(k0, count):
            """States x (count, 6) at samples k0 + 1 ... k0 + count (y moves on)."""
            out = np.empty((count, 6))
            for b0 in range(0, count, block):
                m = min(block, count - b0)
                c = integ.batch_inputs((k0 + b0) * dt, h, m * n_sub, terms, expand)
                out[b0:b0 + m] = integ.propagate(y, c, h, every=n_sub)[:, 0]
            return out

        n = int(math.floor(t_end / dt + 1e-9)) + 1
        x = np.vstack([start[None, :], advance(0, n - 1)])
        if settle is not None:
            x = self._settle(x, advance, g, qg, tau, dt, settle)
        t = np.arange(x.shape[0]) * dt
        wrench, sigma, cov, cf = self._profiles(t, tau)
        return DMPTrajectory(t=t, position=x[:, :3].copy(),
                             quaternion=quaternion_from_error(x[:, 3:], qg),
                             wrench=wrench, sigma=sigma, covariance=cov, constraint=cf)

    def _settle(self, x, advance, g, qg, tau, dt, settle):
        """Extend the rollout states ``x`` (n, 6) until settled (see :meth:`rollout`)."""
        tol_p, tol_r = (float(v) for v in settle)
        if not (tol_p > 0.0 and tol_r > 0.0):
            raise ValueError(f'settle tolerances must be > 0, got {settle}')
        k_min = x.shape[0] - 1
        n_limit = max(x.shape[0], int(math.floor(SETTLE_LIMIT_TAUS * tau / dt + 1e-9)) + 1)
        look = int(math.ceil(tau / (self.config.alpha * dt)))
        while True:
            dp, dr = goal_distance(x[:, :3], quaternion_from_error(x[:, 3:], qg), g, qg)
            bad = np.flatnonzero((dp > tol_p) | (dr > tol_r))
            k = max(k_min, int(bad[-1]) + 1 if bad.size else 0)
            if k + look <= x.shape[0] - 1:
                return x[:k + 1]
            if x.shape[0] >= n_limit:
                return x
            more = min(max(look, k + look - x.shape[0] + 1), n_limit - x.shape[0])
            x = np.vstack([x, advance(x.shape[0] - 1, more)])

    def stepper(self, start_position=None, start_quaternion=None, goal_position=None,
                goal_quaternion=None, tau=None, *, goal_time_constant=0.1, max_substep=None):
        """The online form of :meth:`rollout` (same integrator and substeps): a
        :class:`~lfd_ros.core.dmp.DMPStepper` at ``t = 0``.

        Parameters are those of :meth:`rollout`, plus ``goal_time_constant`` [s] of the
        goal filter used by :meth:`DMPStepper.set_goal`.
        """
        x0, q0, g, qg, tau, e0 = self._task(start_position, start_quaternion, goal_position,
                                            goal_quaternion, tau)
        return DMPStepper(self, x0, q0, g, qg, tau, e0,
                          goal_time_constant=_positive('goal_time_constant', goal_time_constant),
                          max_substep=self._max_substep(tau, max_substep))

    # ------------------------------------------------------------------ (de)serialisation
    def to_arrays(self):
        """Everything needed to rebuild the DMP, as ``str -> ndarray/float/int/bool``.

        Keys: ``version``, the learned state without the trailing underscore
        (``weights_<profile>`` only when learned), and ``config.<field>``
        for every :class:`DMPConfig` field.
        """
        self._check_fitted()
        d = {
            'version': DMP_ARRAYS_VERSION,
            'start_position': self.start_position_.copy(),
            'start_quaternion': self.start_quaternion_.copy(),
            'goal_position': self.goal_position_.copy(),
            'goal_quaternion': self.goal_quaternion_.copy(),
            'tau': float(self.tau_),
            'weights_position': self.weights_position_.copy(),
            'weights_orientation': self.weights_orientation_.copy(),
            'same_hemisphere': bool(self.same_hemisphere_),
            'centers': self.centers_.copy(),
            'widths': self.widths_.copy(),
        }
        if self.weights_wrench_ is not None:
            d['weights_wrench'] = self.weights_wrench_.copy()
        if self.weights_sigma_ is not None:
            d['weights_sigma'] = self.weights_sigma_.copy()
        for name in ('covariance', 'constraint'):
            w = getattr(self, f'weights_{name}_')
            if w is not None:
                d[f'weights_{name}'] = w.copy()
        for f in fields(DMPConfig):
            d['config.' + f.name] = getattr(self.config, f.name)
        return d

    @classmethod
    def from_arrays(cls, d):
        """Rebuild from :meth:`to_arrays` output (values may be 0-d arrays, as from npz)."""
        required = ('start_position', 'start_quaternion', 'goal_position', 'goal_quaternion',
                    'tau', 'weights_position', 'weights_orientation', 'same_hemisphere',
                    'centers', 'widths')
        missing = [k for k in required if k not in d]
        if missing:
            raise ValueError(f'DMP arrays: missing {", ".join(missing)}')
        version = int(np.asarray(d.get('version', 1)))
        if version > DMP_ARRAYS_VERSION:
            raise ValueError(f'DMP arrays version {version} is newer than supported '
                             f'({DMP_ARRAYS_VERSION})')
        cfg_kw = {}
        for f in fields(DMPConfig):
            key = 'config.' + f.name
            if key in d:
                cfg_kw[f.name] = np.asarray(d[key]).item()
        self = cls(DMPConfig(**cfg_kw))
        n = self.config.n_kernels
        self.start_position_ = finite_array('start_position', d['start_position'], (3,))
        self.goal_position_ = finite_array('goal_position', d['goal_position'], (3,))
        self.start_quaternion_ = unit_quaternions('start_quaternion', d['start_quaternion'], (4,))
        self.goal_quaternion_ = unit_quaternions('goal_quaternion', d['goal_quaternion'], (4,))
        self.tau_ = _positive('tau', np.asarray(d['tau']).item())
        self.weights_position_ = finite_array('weights_position', d['weights_position'], (n, 3))
        self.weights_orientation_ = finite_array('weights_orientation',
                                                 d['weights_orientation'], (n, 3))
        self.weights_wrench_ = (finite_array('weights_wrench', d['weights_wrench'], (n, 6))
                                if 'weights_wrench' in d else None)
        self.weights_sigma_ = (finite_array('weights_sigma', d['weights_sigma'], (n, 12))
                               if 'weights_sigma' in d else None)
        for name in ('covariance', 'constraint'):
            key = f'weights_{name}'
            setattr(self, key + '_', finite_array(key, d[key], (n, self._PROFILE_WIDTH[name]))
                    if key in d else None)
        self.same_hemisphere_ = bool(np.asarray(d['same_hemisphere']).item())
        self.centers_ = finite_array('centers', d['centers'], (n,))
        self.widths_ = finite_array('widths', d['widths'], (n,))
        self._basis = Basis(self.centers_, self.widths_)
        return self


