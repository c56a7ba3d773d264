"""Online reproduction of a pose DMP, one setpoint at a time (the playback node's 1 kHz path)."""
import math

import numpy as np

from lfd_ros.core import quaternion as quat
from lfd_ros.core.dmp.integrate import TransformationRK4
from lfd_ros.core.checks import finite_array, unit_quaternions
from lfd_ros.core.dmp.orientation import quaternion_error, quaternion_from_error

__all__ = ['DMPStepper', 'phase_stop_factor', 'tracking_error']


def tracking_error(position, quaternion, ref_position, ref_quaternion, rot_weight):
    """Tracking error ``e`` [m] of phase stopping: ``sqrt(|p - p_ref|^2 + (w_rot theta)^2)``.

    ``theta`` [rad] is the angle between the measured and the reference orientation
    (quaternions (w, x, y, z), either sign), ``w_rot`` [m/rad] the rotational weight
    (0: position only), so that position and orientation add as one squared norm.
    """
    d = np.asarray(position, dtype=float) - np.asarray(ref_position, dtype=float)
    e2 = float(d @ d)
    if rot_weight:
        c = min(1.0, abs(float(np.dot(quaternion, ref_quaternion))))
        theta = 2.0 * math.acos(c)
        e2 += (float(rot_weight) * theta) ** 2
    return math.sqrt(e2)


def phase_stop_factor(alpha_err, error, deadband=0.0):
    """Phase stopping (Ijspeert et al. 2013, eq. 2.12): the rate of the DMP's time,
    ``1 / (1 + alpha_err e_eff^2)`` [-], so that ``tau x' = -alpha_x x / (1 + alpha_err
    e_eff^2)``, with ``e_eff = max(0, e - deadband)``.

    ``alpha_err`` [1/m^2], ``e`` [m] (:func:`tracking_error`), ``deadband`` [m]: the
    steady tracking error of normal reproduction, which must not slow the DMP (0: the
    paper's law). ``alpha_err = 0`` or ``e <= deadband`` gives exactly 1.0.
    """
    if alpha_err == 0.0:
        return 1.0
    e_eff = float(error) - float(deadband)
    if e_eff <= 0.0:
        return 1.0
    return 1.0 / (1.0 + float(alpha_err) * e_eff ** 2)


class DMPStepper:
    """Online reproduction of a :class:`~lfd_ros.core.dmp.PoseDMP` (create it with
    :meth:`PoseDMP.stepper`).

    The state is ``[x, e_q]`` (6,) and ``[v, z]`` (6,), advanced by the integrator of
    :meth:`PoseDMP.rollout` (:class:`~lfd_ros.core.dmp.integrate.TransformationRK4`):
    ``step(dt)`` splits ``dt`` into equal substeps of at most ``max_substep``; per substep
    the basis is evaluated at two new times (``t + h/2``, ``t + h``; ``t`` is kept from
    the step before), each on 17 kernels, and the wrench/sigma profiles come from the
    same basis evaluation as the forcing term.

    Online goal change (:meth:`set_goal`): the DMP goal follows the new target through a
    first-order filter with time constant ``goal_time_constant`` (exact discretisation per
    substep: position ``g += (g* - g)(1 - exp(-h/T))``, orientation a slerp by the same
    fraction along the shorter arc, so the goal quaternion stays sign-continuous). Since
    the goal enters (14) only through the acceleration, position and velocity stay
    continuous, and the filter keeps the acceleration continuous too. For the
    orientation, whose state ``e_q`` is expressed relative to the goal, ``e_q`` is
    re-expressed at every goal update so that the current orientation is unchanged
    (``e_q = 2 log(q_g,new * conj(q))``), and ``e_q0`` follows the moving goal like
    ``g - x_0`` does in (14); ``z`` is kept (so the angular velocity changes by the
    goal's own rate, which the filter keeps small and smooth). Correction iii is not
    re-applied to an online goal: its sign follows by continuity.

    Attributes
    ----------
    t : float
        Time since the start [s].
    tau : float
        Duration of the reproduction [s].
    max_substep : float
        Largest RK4 substep [s].
    """

    def __init__(self, dmp, x0, q0, g, qg, tau, e0, goal_time_constant=0.1, max_substep=None):
        cfg = dmp.config
        self.tau = float(tau)
        self._inv_tau = 1.0 / self.tau
        self._alpha = cfg.alpha
        self._integ = TransformationRK4(cfg.stiffness, cfg.damping, self.tau, cfg.alpha)
        self._basis = dmp._basis
        wd, wp = dmp._weights_dmp(), dmp._weights_profiles()
        self._w = wd if wp is None else np.hstack([wd, wp])
        self._has_wrench = dmp.weights_wrench_ is not None
        self._has_sigma = dmp.weights_sigma_ is not None
        # each profile's columns in the expansion (after the 6 of the forcing term)
        self._sl = {k: slice(6 + v.start, 6 + v.stop) for k, v in dmp.profile_slices().items()}
        self.goal_time_constant = float(goal_time_constant)
        self.max_substep = dmp._max_substep(self.tau, max_substep)
        self._q0 = np.array(q0, dtype=float)
        self._qg = np.array(qg, dtype=float)
        self._goal = np.concatenate([g, np.zeros(3)])     # G: position goal, e_q goal 0
        self._start = np.concatenate([x0, e0])            # X_0: start, e_q0
        self._y = np.zeros((2, 6))                        # rows [x, e_q], [v, z]
        self._y[0] = self._start
        self._terms = self._integ.goal_terms(self._goal, self._start)
        self._goal_target = None  # (position, quaternion) while the goal filter moves
        self.t = 0.0
        self._r = self._expand(0.0)   # basis expansion of all weights at self.t
        self._profile_end = None

    # ---------------------------------------------------------------- state
    @property
    def phase(self):
        """Phase ``s(t) = exp(-alpha t / tau)`` (12)."""
        return math.exp(-self._alpha * self.t * self._inv_tau)

    @property
    def done(self):
        """True once ``t >= tau`` (the DMP keeps converging if stepped further)."""
        return self.t >= self.tau - 1e-12

    @property
    def goal(self):
        """Current (filtered) DMP goal: position (3,) [m], quaternion (4,)."""
        return self._goal[:3].copy(), self._qg.copy()

    def _expand(self, t):
        """Basis expansion of all weights (DMP forcing without ``s``, then profiles) at t."""
        u = t * self._inv_tau
        return self._basis.expand(u, math.exp(-self._alpha * u), self._w)

    def output(self):
        """Current ``(position (3,), quaternion (4,), wrench (6,)|None, sigma (12,)|None)``."""
        x = self._y[0]
        e0, e1, e2 = x[3:6].tolist()
        q = np.array(quat.mul1(quat.from_rotvec1(-e0, -e1, -e2), self._qg.tolist()))
        wrench = sigma = None
        if self._has_wrench or self._has_sigma:
            vals = self._profile_values()
            if self._has_wrench:
                wrench = vals[self._sl['wrench']].copy()
            if self._has_sigma:
                sigma = np.maximum(vals[self._sl['sigma']], 0.0)
        return x[:3].copy(), q, wrench, sigma

    def profile(self, name):
        """Current value of a learned profile ('wrench', 'sigma', 'covariance',
        'constraint'; :class:`DMPTrajectory`), or None when the DMP has none."""
        if name not in self._sl:
            return None
        vals = self._profile_values()[self._sl[name]].copy()
        return np.maximum(vals, 0.0) if name == 'sigma' else vals

    def covariance(self):
        """Current off-diagonal covariances (6,) (:attr:`DMPTrajectory.covariance`), or
        None when the DMP has no covariance profile."""
        return self.profile('covariance')

    def _profile_values(self):
        if self.t <= self.tau:
            return self._r
        if self._profile_end is None:   # profiles are held at their value at t = tau
            self._profile_end = self._basis.expand(1.0, math.exp(-self._alpha), self._w)
        return self._profile_end

    # ---------------------------------------------------------------- goal change
    def set_goal(self, position=None, quaternion=None):
        """Move the goal online (smoothly, see the class docstring).

        Parameters
        ----------
        position : array-like, shape (3,), optional
            New goal position [m] (default: keep the current target).
        quaternion : array-like, shape (4,), optional
            New goal orientation (w, x, y, z) (default: keep the current target).
        """
        cur_p, cur_q = (self._goal_target if self._goal_target is not None
                        else (self._goal[:3].copy(), self._qg.copy()))
        p = cur_p if position is None else finite_array('goal position', position, (3,))
        q = cur_q if quaternion is None else unit_quaternions('goal quaternion', quaternion, (4,))
        if np.dot(q, self._qg) < 0.0:
            q = -q  # the filter moves along the shorter arc, keeping the goal's sign
        self._goal_target = (np.array(p, dtype=float), np.array(q, dtype=float))

    def _update_goal(self, h):
        p_t, q_t = self._goal_target
        a = 1.0 - math.exp(-h / self.goal_time_constant)
        g = self._goal[:3]
        g += a * (p_t - g)
        qg_old = self._qg
        # q_t . qg >= 0 (set_goal), and stays so along the arc
        qg_new = np.array(quat.slerp1(qg_old.tolist(), q_t.tolist(), a))
        x = self._y[0]
        q_cur = quaternion_from_error(x[3:], qg_old)
        self._qg = qg_new
        x[3:] = quaternion_error(qg_new, q_cur)
        self._start[3:] = quaternion_error(qg_new, self._q0)
        if (np.max(np.abs(p_t - g)) < 1e-12
                and math.hypot(*quat.rotvec_between1(qg_new, q_t)) < 1e-12):
            self._goal[:3] = p_t
            self._qg = q_t
            self._goal_target = None
        self._terms = self._integ.goal_terms(self._goal, self._start)

    # ---------------------------------------------------------------- integration
    def step_held(self, dt, alpha_err, error, deadband=0.0):
        """Phase stopping: advance the DMP's time by ``dt * phase_stop_factor(alpha_err,
        error, deadband)`` (:func:`phase_stop_factor`) and return :meth:`output`.

        The whole DMP (canonical and transformation systems) runs on the slowed time, so
        ``tau x' = -alpha_x x / (1 + alpha_err e^2)`` as in Ijspeert et al. 2013 and the
        reference pauses on its path (the paper slows only the phase, leaving the
        transformation system to relax toward the frozen phase's attractor, which moves
        the reference off the demonstrated path). With ``alpha_err = 0`` this is
        ``step(dt)`` exactly. Returns ``(output, factor)``.
        """
        factor = phase_stop_factor(alpha_err, error, deadband)
        return self.step(dt if factor == 1.0 else float(dt) * factor), factor

    def step(self, dt):
        """Advance by ``dt`` [s] and return :meth:`output` at the new time ``t + dt``."""
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be finite and > 0, got {dt}')
        integ = self._integ
        n, h = integ.split(dt, self.max_substep)
        rate = integ.phase_rate
        s = np.empty((n, 3))
        r = np.empty((n, 3, 6))
        t0 = t = self.t
        r_prev = self._r
        for j in range(n):   # the substep times of TransformationRK4.times
            tm, te = t0 + h * (j + 0.5), t0 + h * (j + 1)
            r_mid, r_end = self._expand(tm), self._expand(te)
            s[j] = math.exp(rate * t), math.exp(rate * tm), math.exp(rate * te)
            r[j, 0], r[j, 1], r[j, 2] = r_prev[:6], r_mid[:6], r_end[:6]
            r_prev, t = r_end, te
        if self._goal_target is None:
            integ.propagate(self._y, integ.inputs(h, s, r, self._terms), h)
        else:
            for j in range(n):
                if self._goal_target is not None:
                    self._update_goal(h)
                integ.propagate(self._y, integ.inputs(h, s[j:j + 1], r[j:j + 1], self._terms), h)
        self._r, self.t = r_prev, t
        return self.output()
