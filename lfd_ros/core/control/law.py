"""Hybrid force / variable-impedance Cartesian torque control law (thesis 3.5-3.6, (22)-(27)).

Pure numpy: the caller (``lfd_controller``, or a test with Pinocchio as the plant) passes
the robot's Jacobian, mass matrix and non-linear terms as arrays; nothing here imports
rclpy, MuJoCo or Pinocchio. The law's pure terms are in :mod:`lfd_ros.core.control.terms`,
its small stateful pieces in :mod:`lfd_ros.core.control.components` (both importable from
here); this module holds the law itself.

The law, in this package's sign convention (every wrench is the wrench the *tool exerts
on the environment*, so the thesis' minus signs of (23), (25), (26) disappear)::

    tau = J^T [ (I - S) F_imp + S F_f ] + N^T tau_0 + tau_comp + tau_fr         (25)
    F_imp = [ K_p (x_d - x) ; K_o r(q_d * conj(q)) ] - D(K, Lambda) J dq        (24)
          (tracking form, default: ... + D (V_d - J dq) + Lambda(q) A_d)
    F_f   = F_d + K_P (F_d - F_m) + K_I int (F_d - F_m) dt  - D_f J dq          (26)
    tau_0 = K_n (q_n - q) - D_n N dq,   N^T = I - J^T Lambda J M^-1,  N dq = dq - J# J dq

Quantities: joint positions [rad], velocities [rad/s], torques [Nm]; poses in base axes
[m] with quaternions (w, x, y, z); twists [m/s, rad/s]; wrenches [N, Nm]; stiffness (6, 6)
[N/m, Nm/rad]; S (6,) flags of the constraint frame R_c (``S_base = R6 S R6^T``, R6 =
blockdiag(R_c, R_c)); the orientation error r is the rotation vector ``2 log(q_d
conj(q))`` [rad]; D is the double-diagonalisation critical damping of the task-space
inertia ``Lambda = (J M^-1 J^T)^-1``; stiffness increases are paid from an energy tank
(passivity). The design and the reasons for it: docs/controller.md ("The law").
"""
import dataclasses
import math
import warnings

import numpy as np

from lfd_ros.core.control.components import EnergyTank, ForcePI, LowPassFilter
from lfd_ros.core.control.terms import (critical_damping, frame_rotation, is_identity_frame,
                                        limit_torque, nullspace_torque, orientation_error,
                                        selection_matrix, stiffness_matrix,
                                        task_space_inertia)
from lfd_ros.core.limits import TORQUE_LIMITS as TORQUE_LIMITS_PANDA
from lfd_ros.core.control.config import LawConfig

try:   # the compiled tick (lfd_ros/core/control/_fastlaw.c), built by setup.py when a C compiler is there
    from lfd_ros.core.control import _fastlaw
except ImportError:   # pragma: no cover - a build without the extension: numpy reference
    _fastlaw = None

# The compiled tick's slots, by name, in the order this module fills them; checked against
# _fastlaw.layout() at import (_checked_backend). CFG: scalar configuration (_sync_config);
# SC: scalar state exchanged each tick; ARGS: the arrays of _fastlaw.compute() / Workspace
# (then dt): the law's state (_ARG_HEAD), the tick's inputs (those of compute() from q to
# accel_d), the output torque.
CFG_SLOTS = ('zeta', 'cutoff', 'rate', 'fric_eps', 'fric_vel_eps', 'tank_max', 'tank_min',
             'regularization', 'coriolis', 'gravity', 'reference_velocity_damping',
             'acceleration_feedforward', 'friction_approach', 'friction_mode', 'any_s',
             'any_friction')
SC_SLOTS = ('tank', 'filter_initialized', 'has_prev', 'freeze', 'tank_fraction', 'n_limited',
            'tank_scaled', 'frame_scale')
FRICTION_MODES = ('torque', 'velocity', 'reference', 'blend')
_ARG_HEAD = ('cfg', 'sc', 'selection', 'force_damping', 'kp', 'ki', 'integral_limit',
             'contact_threshold', 'kn', 'dn', 'q_null', 'torque_limits', 'fric_c', 'fric_v',
             'approach_speed', 'df_floor', 'k', 'integral', 'filter_y', 'tau_prev', 'damping',
             'frame', 'frame_prev')
_ARG_INPUTS = ('q', 'dq', 'jacobian', 'mass_matrix', 'nonlinear', 'gravity', 'position',
               'quaternion', 'position_d', 'quaternion_d', 'wrench_d', 'stiffness_d',
               'wrench_meas', 'twist_d', 'accel_d')
ARG_SLOTS = _ARG_HEAD + _ARG_INPUTS + ('tau_out',)
_N_IN = len(_ARG_INPUTS)        # compute()'s inputs, then dt (the slot after them)
(_SC_TANK, _SC_FILTER_INITIALIZED, _SC_HAS_PREV, _SC_FREEZE, _SC_TANK_FRACTION,
 _SC_N_LIMITED, _SC_TANK_SCALED, _SC_FRAME_SCALE) = (SC_SLOTS.index(name) for name in (
     'tank', 'filter_initialized', 'has_prev', 'freeze', 'tank_fraction', 'n_limited',
     'tank_scaled', 'frame_scale'))


def layout_mismatch(layout):
    """None if ``layout`` (``_fastlaw.layout()``) has the slots this module fills, in its
    order; else a message naming the first slot that differs."""
    expected = {'cfg': CFG_SLOTS + ('end',), 'sc': SC_SLOTS, 'friction_modes': FRICTION_MODES,
                'args': ARG_SLOTS}
    for key, ours in expected.items():
        theirs = tuple(layout.get(key, ()))
        for i in range(max(len(ours), len(theirs))):
            a = ours[i] if i < len(ours) else '(none)'
            b = theirs[i] if i < len(theirs) else '(none)'
            if a != b:
                return (f'{key} slot {i}: law.py fills {a!r}, _fastlaw.c has {b!r} '
                        f'(rebuild the extension or update law.py\'s slot tables)')
    return None


def _checked_backend(module):
    """``module`` (the compiled tick) if its layout() matches this module's slots, else
    None with a warning naming the slot (the numpy law is then used)."""
    if module is None:
        return None
    why = layout_mismatch(module.layout())
    if why is None:
        return module
    global FAST_REFUSED
    FAST_REFUSED = f'lfd_ros.core.control._fastlaw refused: {why}'
    warnings.warn(FAST_REFUSED + '; using the numpy law', RuntimeWarning, stacklevel=2)
    return None


#: Why the compiled tick was refused at import ('' = it was not).
FAST_REFUSED = ''
_fastlaw = _checked_backend(_fastlaw)

# the terms and the stateful pieces are importable from here too (one import for a caller)
__all__ = [
    'TORQUE_LIMITS_PANDA',
    'orientation_error', 'task_space_inertia', 'critical_damping', 'nullspace_torque',
    'limit_torque', 'stiffness_matrix', 'selection_matrix', 'frame_rotation',
    'LowPassFilter', 'ForcePI', 'EnergyTank', 'ControlOutput', 'HybridForceImpedanceLaw',
    'LawConfig', 'FAST_BACKEND', 'FAST_REFUSED', 'CFG_SLOTS', 'SC_SLOTS', 'ARG_SLOTS',
    'FRICTION_MODES', 'layout_mismatch',
]

#: True when the compiled tick (``lfd_ros.core.control._fastlaw``) is available.
FAST_BACKEND = _fastlaw is not None


# ---------------------------------------------------------------------------------------
# The law
# ---------------------------------------------------------------------------------------

class ControlOutput:
    """Diagnostics of the last :meth:`HybridForceImpedanceLaw.compute` call."""

    __slots__ = ('n_limited', 'nonfinite', 'saturated', 'tank_fraction', 'frame_scale')

    def __init__(self):
        self.n_limited = 0
        self.nonfinite = False
        self.saturated = False
        self.tank_fraction = 1.0   # fraction of the requested stiffness change applied
        self.frame_scale = 1.0     # spring scale of a frame rotation (EnergyTank.reframe)


class HybridForceImpedanceLaw:
    """The hybrid force / variable-impedance torque law (25)-(26) with its safety layer.

    Stateful only where the law needs memory (force filter, PI integral, energy tank,
    current stiffness, previous command); every per-tick buffer is preallocated.

    Parameters
    ----------
    config : LawConfig, optional
        The settings (:class:`lfd_ros.core.control.config.LawConfig`: gains, damping,
        filters, limits, energy tank, friction feed-forward, tracking terms); default
        ``LawConfig()``, the settings lfd_controller runs with by default.
    n_joints : int
    selection : array-like, shape (6,)
        S flags (1 = force-controlled axis) in (x, y, z, rx, ry, rz) of the constraint
        frame (base axes by default).
    constraint_frame : array-like, shape (4,), optional
        Rotation base-from-constraint-frame ``R_c`` (w, x, y, z) in which S acts; None =
        identity (base axes). See :meth:`set_frame`.
    q_nullspace : array-like, shape (n,), optional
        Posture the null-space term pulls towards [rad] (default zeros; lfd_controller
        sets it at the first joint state).
    friction_coulomb, friction_viscous : array-like, shape (n,)
        Coulomb friction F_c [Nm] and viscous friction F_v [Nm s/rad] of the joints (the
        robot's: ``robot_model.JOINT_FRICTION``, ``JOINT_DAMPING``), scaled by
        ``config.friction_compensation``. Default 0: no feed-forward.
    backend : {'auto', 'c', 'numpy'}
        ``'numpy'``: this module's code, the reference. ``'c'``: the compiled port
        (``lfd_ros/core/control/_fastlaw.c``, 7 joints only), checked against the reference in the
        tests; many times faster per tick (docs/controller.md, "The compiled tick"). ``'auto'``: ``'c'`` where it is built and
        ``n_joints == 7``.
    **changes
        Fields of :class:`LawConfig` to change (``stiffness=[...]``, ``force_kp=...``).

    Notes on the settings
    ---------------------
    ``stiffness`` is the initial K [N/m, Nm/rad] (6 values). ``force_kp``, ``force_ki``,
    ``force_integral_limit``, ``force_contact_threshold``: the PI force feedback (26), see
    :class:`ForcePI`. ``tank_max = inf`` (or huge) with a huge initial energy effectively
    disables the tank. ``gravity_compensation`` False (a Franka through libfranka /
    franka_ros2, which adds its own gravity model): the commanded torque, which the
    saturation and the rate limit then act on, excludes g(q), and the fallback torque of
    a non-finite tick is zero (the arm still holds itself). ``friction_sign``: the
    direction of the Coulomb feed-forward -- the commanded torque (helps break away at
    rest, but pushes on against a surface that blocks the motion, and lags a moving
    reference), the measured joint velocity ``tanh(dq / friction_velocity_eps)`` (what
    sliding friction opposes; none at rest, but an abrupt kick at break-away), the joint
    velocity the reference asks for, ``J# (I - S) V_d`` (predictive, smooth, none at rest
    and none along the force-controlled axes), or ``'blend'``,
    ``tanh(J# (I - S) V_d / friction_velocity_eps + tau_c / friction_torque_eps)``: the sum
    of both arguments, so the feed-forward leads a moving reference where the torque alone
    lags it, and is the torque's sign once the reference rests ('reference' alone can
    leave the goal stuck in the stiction band; a sharper 'torque' sign alone flips with
    the tracking error during motion and can destabilise a low-stiffness reproduction).
    ``friction_approach``: with 'reference' or 'blend', also along the approach of a force
    axis out of contact (:meth:`_approach_velocity`). ``reference_velocity_damping`` and
    ``acceleration_feedforward``: the tracking form of (24) (docs/controller.md).
    """

    def __init__(self, config=None, *, n_joints=7, selection=(0, 0, 0, 0, 0, 0),
                 q_nullspace=None, friction_coulomb=0.0, friction_viscous=0.0,
                 backend='auto', constraint_frame=None, **changes):
        cfg = LawConfig() if config is None else config
        if changes:
            unknown = sorted(set(changes) - set(LawConfig.__dataclass_fields__))
            if unknown:
                raise TypeError(f'HybridForceImpedanceLaw: unknown setting(s) {unknown}; '
                                f'LawConfig has {sorted(LawConfig.__dataclass_fields__)}')
            cfg = dataclasses.replace(cfg, **changes)
        self.config = cfg
        n = int(n_joints)
        self.reference_velocity_damping = cfg.reference_velocity_damping
        self.acceleration_feedforward = cfg.acceleration_feedforward
        self.n = n
        self.s = selection_matrix(selection)
        self.impedance_axes = 1.0 - self.s   # 1 - S: the impedance-controlled axes
        self.k = stiffness_matrix(cfg.stiffness)      # reached stiffness, constraint frame
        self.k_initial = self.k.copy()                  # base axes
        # the constraint frame (w, x, y, z), read by every tick (also through bind(): a
        # 1 kHz caller may write it in place), and the one of the previous tick (tank)
        self.frame = np.array([1.0, 0.0, 0.0, 0.0])
        self._frame_prev = self.frame.copy()
        self._r6 = np.zeros((6, 6))
        self._r6_prev = np.zeros((6, 6))
        if constraint_frame is not None:
            self.set_frame(constraint_frame)
            self._frame_prev[:] = self.frame
            self._stiffness_into_frame()
        self.zeta = cfg.damping_ratio
        self.force_damping = np.array(cfg.force_damping, float)
        self.force_pi = ForcePI(cfg.force_kp, cfg.force_ki, cfg.force_integral_limit,
                                cfg.force_contact_threshold)
        self.force_filter = LowPassFilter(6, cfg.force_filter_cutoff)
        self.kn = np.full(n, cfg.nullspace_stiffness)
        self.dn = np.full(n, cfg.nullspace_damping)
        self.q_null = (np.zeros(n) if q_nullspace is None
                       else np.asarray(q_nullspace, float).reshape(n).copy())
        limits = cfg.torque_limits or TORQUE_LIMITS_PANDA
        if len(limits) != n:
            raise ValueError(f'parameter torque_limits: {len(limits)} values for {n} joints')
        self.torque_limits = np.array(limits, float)
        if not np.all(self.torque_limits > 0.0):
            raise ValueError('parameter torque_limits: needs positive values')
        self.torque_rate_limit = cfg.torque_rate_limit
        self.coriolis_compensation = cfg.coriolis_compensation
        self.gravity_compensation = cfg.gravity_compensation
        self.tank = EnergyTank(cfg.tank_initial, cfg.tank_max, cfg.tank_min)
        self.regularization = cfg.regularization
        fs = cfg.friction_compensation
        self.fric_c = fs * np.broadcast_to(np.asarray(friction_coulomb, float), (n,)).copy()
        self.fric_v = fs * np.broadcast_to(np.asarray(friction_viscous, float), (n,)).copy()
        self.fric_eps = cfg.friction_torque_eps
        self.fric_sign = cfg.friction_sign
        self.fric_velocity_eps = cfg.friction_velocity_eps
        self.fric_approach = cfg.friction_approach
        self.approach_speed = np.full(6, cfg.approach_speed)
        # per-tick constants of _approach_velocity (the 1 kHz path allocates nothing)
        thr = self.force_pi.contact_threshold
        self._thr_inv = np.divide(1.0, thr, out=np.zeros(6), where=thr > 0.0)
        self._has_thr = (thr > 0.0).astype(float)
        self._df_floor = np.maximum(self.force_damping, 1.0)
        self._neg_speed = -self.approach_speed
        self._fric_tmp = np.zeros(n)
        self._lam_v = np.zeros(6)
        self._fric = np.zeros(n)
        # state
        self.tau_prev = np.zeros(n)
        self.has_prev = False
        self.last = ControlOutput()
        self.n_nonfinite = 0
        self.n_saturated = 0
        # buffers
        self.tau = np.zeros(n)
        self._tau_raw = np.zeros(n)
        self._err = np.zeros(6)
        self._vel = np.zeros(6)
        self._verr = np.zeros(6)
        self._ff = np.zeros(6)
        self._vref = np.zeros(6)
        self._free = np.zeros(6)
        self._vapp = np.zeros(6)
        self._wrench = np.zeros(6)
        self._tau0 = np.zeros(n)
        # constraint-frame copies of the inputs (only with a rotated frame)
        self._err_b = np.zeros(6)
        self._e_old = np.zeros(6)
        self._jac_c = np.zeros((6, n))
        self._wd_c = np.zeros(6)
        self._wm_c = np.zeros(6)
        self._tw_c = np.zeros(6)
        self._ac_c = np.zeros(6)
        self._fmeas = self.force_filter.y      # measured wrench of the tick, constraint frame
        self._kp = np.zeros((6, 6))
        self._pp = np.outer(self.impedance_axes, self.impedance_axes)
        self.damping = np.zeros((6, 6))   # last D (6,6), diagnostics
        if backend not in ('auto', 'c', 'numpy'):
            raise ValueError(f"backend must be 'auto', 'c' or 'numpy', got {backend!r}")
        if backend == 'c' and (_fastlaw is None or n != 7):
            raise ValueError('backend c: ' + (f'7 joints only, got {n}' if _fastlaw else
                                              FAST_REFUSED or 'lfd_ros.core.control._fastlaw '
                                              'is not built (reinstall with a C compiler)'))
        self._fast = _fastlaw if backend != 'numpy' and n == 7 else None
        self.backend = 'c' if self._fast is not None else 'numpy'
        self._sc = np.zeros(len(SC_SLOTS))     # scalar state slots of _fastlaw (SC_SLOTS)
        self._ws = None                        # _fastlaw.Workspace of bind()
        self._cfg = np.zeros(len(CFG_SLOTS))   # scalar configuration slots (CFG_SLOTS)
        self._sync_config()

    def _sync_config(self):
        """Scalar configuration of the compiled tick, in the order of :data:`CFG_SLOTS`."""
        self._cfg[:] = (self.zeta, self.force_filter.cutoff, self.torque_rate_limit,
                        self.fric_eps, self.fric_velocity_eps, self.tank.maximum,
                        self.tank.minimum, self.regularization, self.coriolis_compensation,
                        self.gravity_compensation, self.reference_velocity_damping,
                        self.acceleration_feedforward, self.fric_approach,
                        FRICTION_MODES.index(self.fric_sign), bool(self.s.any()),
                        bool(self.fric_c.any() or self.fric_v.any()))

    # -- configuration ------------------------------------------------------------------
    def set_selection(self, selection):
        self.s[:] = selection_matrix(selection)
        self.impedance_axes[:] = 1.0 - self.s
        self._pp[:] = np.outer(self.impedance_axes, self.impedance_axes)
        self.force_pi.reset()
        self.force_filter.reset()   # it only runs while an axis is selected: may be stale
        self._sync_config()

    def set_frame(self, quaternion):
        """Constraint frame in which S acts: rotation base-from-constraint-frame ``R_c``
        as a quaternion (w, x, y, z) (normalised here; ValueError if not finite or zero).

        Takes effect at the next tick, resets nothing: the force integral stays attached
        to the constraint axes (it rotates with the frame) and the tank pays for the
        rotation of the spring (docs/controller.md, "Constraint frame"). A 1 kHz caller may instead write a
        unit quaternion into :attr:`frame` in place (what lfd_controller does with its
        rendered frame; the compiled tick reads that array).
        """
        q = np.asarray(quaternion, dtype=float).ravel()
        if q.size != 4 or not np.all(np.isfinite(q)):
            raise ValueError(f'constraint frame: expected 4 finite values (w, x, y, z), '
                             f'got {quaternion!r}')
        n = float(np.linalg.norm(q))
        if n < 1e-9:
            raise ValueError('constraint frame: zero quaternion names no rotation')
        self.frame[:] = q / n

    def _stiffness_into_frame(self):
        """The reached stiffness ``k``, just set in base axes, into the constraint frame,
        where the law keeps it (``R6^T k R6``)."""
        if not is_identity_frame(self.frame):
            r6 = frame_rotation(self.frame)
            self.k[:] = r6.T @ self.k @ r6

    def reset(self, tau_init=None, stiffness=None):
        """Forget the force integral and filter; start the rate limiter from ``tau_init``
        (``stiffness``: the reached stiffness, base axes)."""
        self.force_pi.reset()
        self.force_filter.reset()
        self.tank.reset()
        self._frame_prev[:] = self.frame         # the tank's accounting starts again
        if stiffness is not None:
            self.k[:] = stiffness_matrix(stiffness)
            self._stiffness_into_frame()
        if tau_init is None:
            self.has_prev = False
        elif not self.gravity_compensation:
            self.tau_prev[:] = 0.0
            self.has_prev = True
        else:
            self.tau_prev[:] = tau_init
            self.has_prev = True

    # -- the law ------------------------------------------------------------------------
    def compute(self, q, dq, jacobian, mass_matrix, nonlinear, gravity, position, quaternion,
                position_d, quaternion_d, wrench_d, stiffness_d, wrench_meas, dt,
                twist_d=None, accel_d=None):
        """One control tick: joint torque command (25)-(26), limited.

        Parameters
        ----------
        q, dq : ndarray, shape (n,)
            Joint positions [rad] and velocities [rad/s].
        jacobian : ndarray, shape (6, n)
            TCP Jacobian, rows (v, omega), base axes (Pinocchio LOCAL_WORLD_ALIGNED).
        mass_matrix : ndarray, shape (n, n)
            M(q) [kg m^2].
        nonlinear : ndarray, shape (n,)
            ``C(q, dq) dq + g(q)`` [Nm].
        gravity : ndarray, shape (n,)
            ``g(q)`` [Nm].
        position, quaternion : ndarray, shape (3,), (4,)
            Current TCP pose in base [m], (w, x, y, z).
        position_d, quaternion_d : ndarray, shape (3,), (4,)
            Desired TCP pose.
        wrench_d : ndarray, shape (6,)
            Desired wrench the tool exerts on the environment [N, Nm] (used on S axes).
        stiffness_d : ndarray, shape (6, 6)
            Requested stiffness [N/m, Nm/rad], base axes; reached through the energy tank.
        wrench_meas : ndarray, shape (6,)
            Measured wrench, same convention as ``wrench_d`` [N, Nm].

            All of these in base axes; S acts in the constraint frame :attr:`frame`
            (:meth:`set_frame`).
        dt : float
            Time since the previous tick [s].
        twist_d, accel_d : ndarray, shape (6,), optional
            Twist [m/s, rad/s] and its derivative [m/s^2, rad/s^2] of the desired pose
            (base axes), used on the impedance axes if ``reference_velocity_damping`` /
            ``acceleration_feedforward``; None = reference at rest.

        Returns
        -------
        tau : ndarray, shape (n,)
            Joint torques [Nm], always finite; an internal buffer (copy to keep).
            Diagnostics of the tick are in :attr:`last`.
        """
        last = self.last
        last.nonfinite = False
        if self._fast is not None:
            if self._compute_fast(q, dq, jacobian, mass_matrix, nonlinear, gravity, position,
                                  quaternion, position_d, quaternion_d, wrench_d, stiffness_d,
                                  wrench_meas, twist_d, accel_d, dt):
                return self.tau
            ok = False                 # the fallback below, as the reference does
        else:
            try:
                self._compute_raw(q, dq, jacobian, mass_matrix, nonlinear, gravity, position,
                                  quaternion, position_d, quaternion_d, wrench_d,
                                  stiffness_d, wrench_meas, dt, twist_d, accel_d)
                ok = bool(np.all(np.isfinite(self._tau_raw)))
            except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                ok = False
        return self._finish(ok, gravity, dt)

    def _finish(self, ok, gravity, dt):
        """The reference's fallback (not ``ok``: a non-finite tick) and limiting."""
        last = self.last
        if not ok:
            # hold: gravity compensation only, else the previous command, else zero
            last.nonfinite = True
            self.n_nonfinite += 1
            self._sanitize_state()
            g = np.asarray(gravity, dtype=float)
            if not self.gravity_compensation:
                self._tau_raw[:] = 0.0                 # the arm compensates gravity itself
            elif g.shape == (self.n,) and np.all(np.isfinite(g)):
                self._tau_raw[:] = g
            else:
                self._tau_raw[:] = self.tau_prev if self.has_prev else 0.0
        if not self.has_prev:
            g = np.asarray(gravity, dtype=float)
            self.tau_prev[:] = g if self.gravity_compensation and np.all(np.isfinite(g)) \
                else 0.0
            self.has_prev = True
        step = self.torque_rate_limit * dt
        _, n_lim = limit_torque(self._tau_raw, self.tau_prev, self.torque_limits, step,
                                out=self.tau)
        last.n_limited = n_lim
        last.saturated = n_lim > 0
        if n_lim:
            self.n_saturated += 1
        self.tau_prev[:] = self.tau
        return self.tau

    def bind(self, q, dq, jacobian, mass_matrix, nonlinear, gravity, position, quaternion,
             position_d, quaternion_d, wrench_d, stiffness_d, wrench_meas, twist_d, accel_d):
        """Bind the input arrays of a 1 kHz caller whose arrays never move (the controller
        node's model and setpoint buffers, same meaning as in :meth:`compute`, all float64
        C-contiguous); then :meth:`compute_bound` runs a tick with no argument handling.
        Returns False (nothing bound) without the compiled backend."""
        if self._fast is None:
            return False
        inputs = dict(q=q, dq=dq, jacobian=jacobian, mass_matrix=mass_matrix,
                      nonlinear=nonlinear, gravity=gravity, position=position,
                      quaternion=quaternion, position_d=position_d, quaternion_d=quaternion_d,
                      wrench_d=wrench_d, stiffness_d=stiffness_d, wrench_meas=wrench_meas,
                      twist_d=twist_d, accel_d=accel_d)
        self._ws = self._fast.Workspace(*self._state_arrays(),
                                        *(inputs[name] for name in _ARG_INPUTS), self.tau)
        self._bound_gravity = gravity
        return True

    def _state_arrays(self):
        """The law's arrays of the compiled tick's arguments, in :data:`ARG_SLOTS` order."""
        pi = self.force_pi
        named = {'cfg': self._cfg, 'sc': self._sc, 'selection': self.s,
                 'force_damping': self.force_damping, 'kp': pi.kp, 'ki': pi.ki,
                 'integral_limit': pi.integral_limit, 'contact_threshold': pi.contact_threshold,
                 'kn': self.kn, 'dn': self.dn, 'q_null': self.q_null,
                 'torque_limits': self.torque_limits, 'fric_c': self.fric_c,
                 'fric_v': self.fric_v, 'approach_speed': self.approach_speed,
                 'df_floor': self._df_floor, 'k': self.k, 'integral': pi.integral,
                 'filter_y': self.force_filter.y, 'tau_prev': self.tau_prev,
                 'damping': self.damping, 'frame': self.frame, 'frame_prev': self._frame_prev}
        return tuple(named[name] for name in _ARG_HEAD)

    def compute_bound(self, dt, use_twist=True, use_accel=True):
        """:meth:`compute` on the arrays given to :meth:`bind` (``use_twist`` /
        ``use_accel`` False: as if ``twist_d`` / ``accel_d`` were None)."""
        self.last.nonfinite = False
        self.sync_state_slots()
        status = self._ws.compute(dt, use_twist, use_accel)
        if self._after_fast(status):
            return self.tau
        return self._finish(False, self._bound_gravity, dt)

    def sync_state_slots(self):
        """The scalar state (tank energy, filter and rate-limiter flags, the freeze) into the
        compiled tick's slots, before a compiled tick."""
        sc = self._sc
        sc[_SC_TANK], sc[_SC_FILTER_INITIALIZED] = self.tank.energy, self.force_filter.initialized
        sc[_SC_HAS_PREV], sc[_SC_FREEZE] = self.has_prev, self.last.saturated

    def _compute_fast(self, *args):
        """The tick in ``lfd_ros.core.control._fastlaw``; True if it produced the (limited) torque."""
        self.sync_state_slots()
        head = self._state_arrays()
        inputs, dt = list(args[:_N_IN]), float(args[_N_IN])            # ARG_SLOTS order
        try:
            status = self._fast.compute(*head, *inputs, self.tau, dt)
        except (ValueError, TypeError, BufferError):
            # array-likes that are not C-contiguous float64 (a test, a caller's list)
            inputs = [None if v is None else np.ascontiguousarray(v, dtype=float)
                      for v in inputs]
            status = self._fast.compute(*head, *inputs, self.tau, dt)
        return self._after_fast(status)

    def _after_fast(self, status):
        """State back from the compiled tick's scalar slots; True if it succeeded."""
        sc, last = self._sc, self.last
        self.tank.energy = float(sc[_SC_TANK])
        self.force_filter.initialized = bool(sc[_SC_FILTER_INITIALIZED])
        self.has_prev = bool(sc[_SC_HAS_PREV])
        last.tank_fraction = float(sc[_SC_TANK_FRACTION])
        last.frame_scale = float(sc[_SC_FRAME_SCALE])
        self.tank.n_scaled += int(sc[_SC_TANK_SCALED])       # 0, 1 or 2 (frame rotation, K change)
        if status:
            return False
        n_lim = int(sc[_SC_N_LIMITED])
        last.n_limited = n_lim
        last.saturated = n_lim > 0
        if n_lim:
            self.n_saturated += 1
        return True

    def _approach_velocity(self, wrench_d):
        """Twist error (6,) [m/s, rad/s] of the approach on force axes out of contact.

        Out of contact a force axis is pushed by ``F_d`` against the damping ``D_f``,
        towards the surface at ``F_d / D_f`` (``D_f`` floored at 1 Ns/m), here capped at
        ``approach_speed``; the Coulomb feed-forward of ``friction_sign`` 'reference' or
        'blend' runs along the difference between that speed and the measured one, so it
        frees the joints while the tool is slower and brakes it when it is faster: a
        guarded approach at a set speed. Without it the joints' stiction holds the tool
        where it is (on the simulated whiteboard a pen just off the board stays off it
        while F_d of a few N builds up: J^T F_d is below the joints' Coulomb friction),
        and without the cap it hits the board at F_d / D_f, with an impact peak that
        grows with that speed.
        The weight fades linearly from 1 at zero measured force to 0 at the contact
        threshold (no step in the torque at contact; in contact the axis does not move).
        """
        free = self._free
        np.abs(self._fmeas, out=free)
        free *= self._thr_inv
        np.subtract(1.0, free, out=free)
        np.clip(free, 0.0, 1.0, out=free)
        free *= self._has_thr                     # no threshold: no contact known, none
        free *= self.s
        v = self._vapp
        np.divide(wrench_d, self._df_floor, out=v)
        np.clip(v, self._neg_speed, self.approach_speed, out=v)
        v -= self._vel                            # the measured twist J dq
        v *= free
        return v

    def _sanitize_state(self):
        """After a non-finite tick: make sure no NaN survives in the law's memory."""
        self.force_pi.reset()
        if not np.all(np.isfinite(self.force_filter.y)):
            self.force_filter.reset()
        if not np.all(np.isfinite(self.k)):
            self.k[:] = self.k_initial * self._pp
        if not math.isfinite(self.tank.energy):
            self.tank.energy = self.tank.minimum

    def _compute_raw(self, q, dq, jacobian, mass_matrix, nonlinear, gravity, position,
                     quaternion, position_d, quaternion_d, wrench_d, stiffness_d, wrench_meas,
                     dt, twist_d=None, accel_d=None):
        err, vel, w = self._err, self._vel, self._wrench
        # (24): spring elongation (base axes)
        np.subtract(position_d, position, out=err[:3])
        orientation_error(quaternion_d, quaternion, out=err[3:])
        frame, prev = self.frame.tolist(), self._frame_prev.tolist()
        changed = frame != prev
        rot = not is_identity_frame(frame)
        if rot or changed:
            self._err_b[:] = err
        if rot:
            # every input into the constraint frame (docs/controller.md): J_c = R6^T J, ...;
            # tau = J_c^T W_c below is then J^T R6 W_c, the wrench back in base axes
            r6 = frame_rotation(frame, out=self._r6)
            r6t = r6.T
            np.dot(r6t, self._err_b, out=err)
            jacobian = np.dot(r6t, jacobian, out=self._jac_c)
            stiffness_d = r6t @ stiffness_d @ r6
            wrench_d = np.dot(r6t, wrench_d, out=self._wd_c)
            if twist_d is not None:
                twist_d = np.dot(r6t, twist_d, out=self._tw_c)
            if accel_d is not None:
                accel_d = np.dot(r6t, accel_d, out=self._ac_c)
        err *= self.impedance_axes
        np.dot(jacobian, dq, out=vel)             # the TCP twist J dq
        if changed:
            # the frame rotated since the last tick: the spring k (constraint frame) turned
            # with it; the tank pays for the energy that changes at this pose
            e_old = self._e_old
            if is_identity_frame(prev):
                e_old[:] = self._err_b
            else:
                np.dot(frame_rotation(prev, out=self._r6_prev).T, self._err_b, out=e_old)
            e_old *= self.impedance_axes
            self.last.frame_scale = self.tank.reframe(
                self.k, 0.5 * float(e_old @ (self.k @ e_old)), 0.5 * float(err @ (self.k @ err)))
            self._frame_prev[:] = frame
        else:
            self.last.frame_scale = 1.0
        # stiffness: requested K, masked to the impedance axes, reached through the tank
        np.multiply(stiffness_d, self._pp, out=self._kp)
        self.last.tank_fraction = self.tank.apply(self.k, self._kp, err)
        lam, minv_jt, r, r_inv = task_space_inertia(jacobian, mass_matrix,
                                                    self.regularization)
        d = critical_damping(self.k, r, r_inv, self.zeta)
        d *= self._pp
        self.damping[:] = d
        # F_imp on the impedance axes: K e - D v, or K e + D (v_d - v) + Lambda a_d
        # (tracking form; d and the product with p keep it off the S axes)
        np.dot(self.k, err, out=w)
        verr = self._verr
        if twist_d is not None and self.reference_velocity_damping:
            np.subtract(twist_d, vel, out=verr)
        else:
            np.negative(vel, out=verr)
        w += d @ verr
        if accel_d is not None and self.acceleration_feedforward:
            # Lambda (I - S) A_d: the reference acceleration lives on the impedance axes,
            # but the wrench it takes has all six components; Lambda couples the axes, so
            # the S-axis part (e.g. Lambda_xy a_y) is what keeps the force axis from being
            # accelerated by the motion (operational-space decoupling, Khatib 1987)
            np.multiply(self.impedance_axes, accel_d, out=self._ff)
            w += lam @ self._ff
        self.tank.harvest(dt * float(vel @ (d @ vel)))
        # (26): force feedback on S axes (measured wrench low-pass filtered)
        if np.any(self.s):
            f_meas = self.force_filter.update(wrench_meas, dt)      # base axes, then
            if rot:                                                  # constraint frame
                f_meas = np.dot(r6t, f_meas, out=self._wm_c)
            self._fmeas = f_meas
            f_f = self.force_pi.update(wrench_d, f_meas, self.s, dt,
                                       freeze=self.last.saturated)
            w += f_f
            w -= self.s * self.force_damping * vel
        # (25): tau = J^T W + N^T tau_0 + tau_comp (+ friction feed-forward)
        tau = self._tau_raw
        np.dot(jacobian.T, w, out=tau)
        # null space: K_n (q_n - q) - D_n N dq, N dq = dq - J# J dq the null-space velocity
        # (damping the null-space velocity only keeps the damper dissipative: with -D_n dq
        # the projected torque can feed power into the task-space motion)
        t0 = self._tau0
        np.subtract(self.q_null, q, out=t0)
        t0 *= self.kn
        dq_null = dq - minv_jt @ (lam @ vel)
        t0 -= self.dn * dq_null
        tau += nullspace_torque(t0, jacobian, minv_jt, lam)
        if self.fric_c.any() or self.fric_v.any():
            # Coulomb part along the torque the controller asks for (tau so far), or along
            # the joint velocity ('velocity'); viscous part from the joint velocity
            fr = self._fric
            if self.fric_sign == 'velocity':
                np.divide(dq, self.fric_velocity_eps, out=fr)
            elif self.fric_sign in ('reference', 'blend'):
                # joint velocity the reference asks for, through the dynamically consistent
                # inverse J# = M^-1 J^T Lambda: on the impedance axes the reference twist
                # (zero at rest), on a force axis the approach the law drives, see
                # _approach_velocity
                v = self._vref
                if twist_d is None:
                    v[:] = 0.0
                else:
                    np.multiply(self.impedance_axes, twist_d, out=v)
                if self.fric_approach and self.s.any():
                    v += self._approach_velocity(wrench_d)
                np.dot(lam, v, out=self._lam_v)
                np.dot(minv_jt, self._lam_v, out=fr)
                fr /= self.fric_velocity_eps
                if self.fric_sign == 'blend':         # + the commanded torque's sign
                    np.divide(tau, self.fric_eps, out=self._fric_tmp)
                    fr += self._fric_tmp
            else:
                np.divide(tau, self.fric_eps, out=fr)
            np.tanh(fr, out=fr)
            fr *= self.fric_c
            fr += self.fric_v * dq
            tau += fr
        if self.gravity_compensation:
            tau += nonlinear if self.coriolis_compensation else gravity
        elif self.coriolis_compensation:
            tau += nonlinear
            tau -= gravity
