r"""F/T sensor payload compensation: from a raw Bota-style reading to lfd_ros's wrench.

A 6-axis F/T sensor between flange and tool (a Bota SensONE) reports, through its ROS
driver, the **raw** wrench: the wrench *acting on the sensor* (exerted by the tool side
onto the sensor's measurement face), in the sensor frame, torque about the sensor's
measurement origin, plus a constant offset (bias). Besides any contact, that reading
contains the tool's weight and, while moving, its inertial wrench. lfd_ros's convention
(README "Conventions", :mod:`sim_bridge.sim.ft_sensor`) is the **contact wrench the tool
exerts on the environment**, at the TCP point, axes aligned with ``base``, the tool's
own weight (and optionally inertia) removed. This module converts between the two.

Frames and symbols (``robot_model``'s frames; all vectors in metres, N, Nm):

- sensor frame S: origin :math:`s` = the sensor's tool-side face = origin of frame
  ``tool`` (MuJoCo's ``ft_site``); axes :math:`R = R_{base,S}` = the flange axes
  (frames ``ft_sensor`` and ``tool`` have the same axes; note that the *origin* of
  frame ``ft_sensor`` is the flange face, 25 mm behind :math:`s`).
- payload (:class:`ToolPayload`): mass :math:`m`, centre of mass :math:`c_S` (in S,
  relative to :math:`s`), inertia :math:`I_S` about the centre of mass in S axes,
  bias :math:`b = (b_F, b_\tau)` in S.
- :math:`g` gravity in base ((0, 0, -9.81) m/s²); :math:`a_s` the (classical)
  linear acceleration of the point :math:`s`, :math:`\omega, \alpha` the tool's angular
  velocity and acceleration, all in base axes; a prefix :math:`{}_S` means "in S axes",
  e.g. :math:`g_S = R^T g`.
- :math:`W = (F, \tau_{tcp})`: the contact wrench, tool on environment, at the TCP
  :math:`p_{tcp}`, base axes.

**Model.** Newton-Euler of the rigid tool (everything below the measurement face),
with :math:`(f_p, \tau_p)` the wrench the sensor exerts on the tool at :math:`s`, the
environment's wrench on the tool :math:`-W` and :math:`a_c` the acceleration of the
centre of mass:

.. math::

    m a_c = f_p + m g - F, \qquad
    \dot h_c = I_c \alpha + \omega \times I_c \omega
             = \tau_p + (s - c) \times f_p - \tau_{c}

(:math:`\tau_c` the contact torque about :math:`c`). The sensor feels the opposite of
what it exerts, :math:`f = -f_p`, :math:`\tau = -\tau_p` (same point :math:`s`). Solving
for it, with the contact torque moved to :math:`s`,
:math:`\tau_{C,s} = \tau_{tcp} + (p_{tcp} - s) \times F`:

.. math::

    f &= m (g - a_c) - F \\
    \tau &= (c - s) \times m (g - a_c) - \dot h_c - \tau_{C,s}

i.e. *raw = load - contact (at s) + bias*, where the **load wrench** at :math:`s` is what
the tool's own weight and inertia put on the sensor; in S axes, with
:math:`a_{c,S} = a_{s,S} + \alpha_S \times c_S + \omega_S \times (\omega_S \times c_S)`:

.. math::

    L_F = m (g_S - a_{c,S}), \qquad
    L_\tau = c_S \times L_F - (I_S \alpha_S + \omega_S \times I_S \omega_S)

At rest (gravity-only compensation, the default) :math:`a_c = \omega = \alpha = 0`:
:math:`L = (m R^T g,\; c_S \times m R^T g)`, the standard payload model that
:mod:`ft_calibration` identifies.

**Compensation** (:func:`compensate`) and its inverse (:func:`raw_from_contact`):

.. math::

    F = R (L_F - f_{raw} + b_F), \qquad
    \tau_{tcp} = R (L_\tau - \tau_{raw} + b_\tau) + (s - p_{tcp}) \times F

.. math::

    f_{raw} = L_F - R^T F + b_F, \qquad
    \tau_{raw} = L_\tau - R^T (\tau_{tcp} + (p_{tcp} - s) \times F) + b_\tau

Sign check: a tool hanging from a downward flange (S z axis = base -z) reads
:math:`f_{raw,z} = +m |g|` (its weight pulls the face along S +z); pushing the tool
into a surface lying in base +x reads :math:`F_x > 0` after compensation.
:mod:`sim_bridge.sim.ft_sensor` computes the same :math:`W` directly from MuJoCo's sensor
(which gives :math:`(f_p, \tau_p)` in S, i.e. minus the raw reading without bias).

Pure numpy. Public functions validate their inputs (``check=False`` skips that for a
1 kHz loop that passes float arrays of the documented shapes) and broadcast over
leading dimensions: a single reading (6,) with (3, 3)/(3,) kinematics, or a batch
(N, 6) with (N, 3, 3)/(N, 3) (or shared (3, 3)/(3,)) kinematics.
"""
from dataclasses import dataclass, field

import numpy as np

__all__ = ['GRAVITY', 'ToolPayload', 'load_wrench', 'compensate', 'compensate1',
           'raw_from_contact', 'estimate_bias', 'check_rotation', 'cross']

#: Gravity in ``base`` [m/s^2] (MuJoCo's default, the simulation's value).
GRAVITY = (0.0, 0.0, -9.81)
_ORTHO_TOL = 1e-6


# --------------------------------------------------------------------------- validation
def _finite_array(value, shape_tail, name):
    """float ndarray whose trailing dims are ``shape_tail``; ValueError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a numeric array of shape (..., '
                         f'{", ".join(map(str, shape_tail))}); got {value!r}') from None
    k = len(shape_tail)
    if arr.ndim < k or arr.shape[arr.ndim - k:] != tuple(shape_tail):
        raise ValueError(f'{name} must have shape {tuple(shape_tail)} or (N, '
                         f'{", ".join(map(str, shape_tail))}); got shape {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} contains non-finite values (NaN or inf)')
    return arr


def check_rotation(value, name='rotation', atol=_ORTHO_TOL):
    """Validated rotation matrices ``(..., 3, 3)`` as a float ndarray.

    Parameters
    ----------
    value : array-like, shape (3, 3) or (N, 3, 3)
    name : str
        Used in the error message.
    atol : float
        Tolerance on ``max |R^T R - I|`` and on ``|det R - 1|``.

    Raises
    ------
    ValueError
        Wrong shape, non-finite entries, not orthonormal or a reflection; the message
        names the (first) offending matrix and its error.
    """
    rot = _finite_array(value, (3, 3), name)
    err = np.abs(np.einsum('...ji,...jk->...ik', rot, rot) - np.eye(3)).max(axis=(-2, -1))
    det = np.linalg.det(rot)
    bad = (err > atol) | (np.abs(det - 1.0) > atol)
    if np.any(bad):
        idx = np.argwhere(np.atleast_1d(bad))[0]
        where = '' if rot.ndim == 2 else f' (index {tuple(int(i) for i in idx)})'
        e, d = np.atleast_1d(err)[tuple(idx)], np.atleast_1d(det)[tuple(idx)]
        raise ValueError(f'{name}{where} is not a rotation matrix: max|R^T R - I| = {e:.2e}, '
                         f'det = {d:.6f}; expected orthonormal with det +1 (tolerance '
                         f'{atol:g})')
    return rot


def _gravity(value):
    g = _finite_array(value, (3,), 'gravity')
    if g.ndim != 1:
        raise ValueError(f'gravity must have shape (3,); got {g.shape}')
    return g


# --------------------------------------------------------------------------- payload
@dataclass(frozen=True, eq=False)
class ToolPayload:
    """What hangs on the F/T sensor: inertial parameters of the tool and the sensor bias.

    Parameters
    ----------
    mass : float
        Tool mass [kg] (>= 0; everything below the measurement face).
    com : array-like, shape (3,)
        Centre of mass [m] in the sensor frame, relative to the measurement origin.
    inertia : array-like, shape (3, 3), optional
        Inertia [kg m^2] about the centre of mass, sensor axes (symmetric, positive
        semi-definite). Only used by the inertial (moving) compensation; None treats
        the tool as a point mass there.
    bias : array-like, shape (6,), optional
        Sensor offset (b_F [N], b_tau [Nm]) in the sensor frame, added to every raw
        reading (default zeros).

    Arrays are stored read-only; use :meth:`with_bias` to get a re-tared copy.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray = None
    bias: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self):
        try:
            mass = float(self.mass)
        except (TypeError, ValueError):
            raise ValueError(f'payload mass must be a number [kg]; got {self.mass!r}') from None
        if not np.isfinite(mass) or mass < 0.0:
            raise ValueError(f'payload mass must be finite and >= 0 [kg]; got {mass}')
        com = _finite_array(self.com, (3,), 'payload com')
        bias = _finite_array(self.bias, (6,), 'payload bias')
        if com.ndim != 1 or bias.ndim != 1:
            raise ValueError(f'payload com must have shape (3,) and bias (6,); got '
                             f'{com.shape} and {bias.shape}')
        inertia = self.inertia
        if inertia is not None:
            inertia = _finite_array(inertia, (3, 3), 'payload inertia')
            if inertia.ndim != 2:
                raise ValueError(f'payload inertia must have shape (3, 3); got {inertia.shape}')
            scale = max(float(np.abs(inertia).max()), 1e-12)
            if np.abs(inertia - inertia.T).max() > 1e-9 * scale:
                raise ValueError('payload inertia must be symmetric [kg m^2]')
            if np.linalg.eigvalsh(inertia).min() < -1e-9 * scale:
                raise ValueError('payload inertia must be positive semi-definite [kg m^2]')
            inertia = inertia.copy()
            inertia.setflags(write=False)
        com, bias = com.copy(), bias.copy()
        com.setflags(write=False)
        bias.setflags(write=False)
        object.__setattr__(self, 'mass', mass)
        object.__setattr__(self, 'com', com)
        object.__setattr__(self, 'inertia', inertia)
        object.__setattr__(self, 'bias', bias)

    def with_bias(self, bias):
        """Copy with another bias (6,) [N, Nm] (e.g. from :func:`estimate_bias`)."""
        return ToolPayload(self.mass, self.com, self.inertia, bias)

    def to_dict(self):
        """Plain-Python mapping for YAML: ``mass_kg``, ``com_m``, ``bias``, ``inertia_kgm2``."""
        out = {'mass_kg': self.mass, 'com_m': [float(v) for v in self.com],
               'bias': [float(v) for v in self.bias]}
        if self.inertia is not None:
            out['inertia_kgm2'] = [[float(v) for v in row] for row in self.inertia]
        return out

    @classmethod
    def from_dict(cls, mapping, source='payload'):
        """Inverse of :meth:`to_dict`; extra keys are ignored (a calibration file works).

        ``bias`` and ``inertia_kgm2`` are optional. ``source`` (a file name, say) is named
        in the ValueError raised for a missing or invalid field.
        """
        if not isinstance(mapping, dict):
            raise ValueError(f'{source}: expected a mapping with mass_kg, com_m[, bias, '
                             f'inertia_kgm2]; got {type(mapping).__name__}')
        for key in ('mass_kg', 'com_m'):
            if key not in mapping:
                raise ValueError(f'{source}: missing field {key!r}')
        fields = {'mass_kg': 'mass', 'com_m': 'com', 'inertia_kgm2': 'inertia',
                  'bias': 'bias'}
        kwargs = {attr: mapping[key] for key, attr in fields.items()
                  if key in mapping and mapping[key] is not None}
        try:
            return cls(**kwargs)
        except ValueError as exc:
            raise ValueError(f'{source}: invalid field: {exc}') from None

    @classmethod
    def from_tool(cls, name, bias=None):
        """The nominal payload of a ``robot_model.TOOLS`` entry (its URDF inertia).

        Imports :mod:`lfd_ros.core.robot_model` (Pinocchio) lazily; the tool frame of the URDF
        is the sensor frame (origin at the measurement face, flange axes).
        """
        from lfd_ros.core.robot_model import TOOLS, tool_inertia
        if name not in TOOLS:
            raise ValueError(f'unknown tool {name!r}; known: {sorted(TOOLS)}')
        mass, com, inertia = tool_inertia(TOOLS[name])
        return cls(mass, com, inertia, np.zeros(6) if bias is None else bias)


# --------------------------------------------------------------------------- kernels
def cross(a, b):
    """a x b over leading dims (unchecked). ``np.cross`` costs ~50 us per call on
    3-vectors (axis handling); this is a few, which matters at 1 kHz."""
    a, b = np.asarray(a), np.asarray(b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _rt(rot, v):
    """R^T v over leading dims (unchecked)."""
    return np.einsum('...ji,...j->...i', rot, v)


def _r(rot, v):
    """R v over leading dims (unchecked)."""
    return np.einsum('...ij,...j->...i', rot, v)


def _load(rot, mass, com, inertia, gravity, accel, omega, alpha):
    """Load wrench (..., 6) at s in S axes (unchecked; accel/omega/alpha may be None)."""
    acc_c = -_rt(rot, gravity)                         # -(g_S), then + a_c,S
    if accel is not None:
        acc_c = acc_c + _rt(rot, accel)
    w_s = a_s = None
    if omega is not None:
        w_s = _rt(rot, omega)
        acc_c = acc_c + cross(w_s, cross(w_s, com))
    if alpha is not None:
        a_s = _rt(rot, alpha)
        acc_c = acc_c + cross(a_s, com)
    force = -mass * acc_c                              # m (g_S - a_c,S)
    torque = cross(com, force)
    if inertia is not None:
        if a_s is not None:
            torque = torque - _r(inertia, a_s)
        if w_s is not None:
            torque = torque - cross(w_s, _r(inertia, w_s))
    shape = np.broadcast_shapes(force.shape, torque.shape)
    out = np.empty(shape[:-1] + (6,))
    out[..., :3] = force
    out[..., 3:] = torque
    return out


def _compensate(raw, rot, p_s, p_tcp, mass, com, inertia, bias, gravity, accel, omega,
                alpha):
    """Contact wrench (..., 6) at the TCP in base axes (unchecked)."""
    at_s = _load(rot, mass, com, inertia, gravity, accel, omega, alpha) - (raw - bias)
    force = _r(rot, at_s[..., :3])
    torque = _r(rot, at_s[..., 3:]) + cross(p_s - p_tcp, force)
    shape = np.broadcast_shapes(force.shape, torque.shape)
    out = np.empty(shape[:-1] + (6,))
    out[..., :3] = force
    out[..., 3:] = torque
    return out


def _raw_from_contact(contact, rot, p_s, p_tcp, mass, com, inertia, bias, gravity, accel,
                      omega, alpha):
    """Raw reading (..., 6) in S (unchecked)."""
    force = contact[..., :3]
    torque_s = contact[..., 3:] + cross(p_tcp - p_s, force)
    load = _load(rot, mass, com, inertia, gravity, accel, omega, alpha)
    f_raw = load[..., :3] - _rt(rot, force)
    t_raw = load[..., 3:] - _rt(rot, torque_s)
    shape = np.broadcast_shapes(f_raw.shape, t_raw.shape)
    out = np.empty(shape[:-1] + (6,))
    out[..., :3] = f_raw
    out[..., 3:] = t_raw
    return out + bias


def _checked_common(rot, p_s, p_tcp, payload, gravity, accel, omega, alpha, batch):
    """Validate the kinematic inputs; returns them as arrays (None stays None)."""
    if not isinstance(payload, ToolPayload):
        raise TypeError(f'payload must be a ToolPayload; got {type(payload).__name__}')
    rot = check_rotation(rot, 'R_base_sensor')
    p_s = _finite_array(p_s, (3,), 'p_base_sensor')
    p_tcp = _finite_array(p_tcp, (3,), 'p_base_tcp')
    gravity = _gravity(gravity)
    opt = [None if v is None else _finite_array(v, (3,), n)
           for v, n in ((accel, 'accel'), (omega, 'omega'), (alpha, 'alpha'))]
    lead = [batch, rot.shape[:-2], p_s.shape[:-1], p_tcp.shape[:-1]]
    lead += [v.shape[:-1] for v in opt if v is not None]
    try:
        np.broadcast_shapes(*lead)
    except ValueError:
        raise ValueError(f'batch shapes do not match: wrench {batch}, R_base_sensor '
                         f'{rot.shape[:-2]}, p_base_sensor {p_s.shape[:-1]}, p_base_tcp '
                         f'{p_tcp.shape[:-1]} (and accel/omega/alpha); expected one '
                         f'reading with (3, 3)/(3,) or N readings with (N, 3, 3)/(N, 3) '
                         f'or shared (3, 3)/(3,)') from None
    return (rot, p_s, p_tcp, gravity, *opt)


# --------------------------------------------------------------------------- public API
def load_wrench(R_base_sensor, payload, gravity=GRAVITY, accel=None, omega=None, alpha=None,
                *, check=True):
    r"""Wrench the tool's own weight and inertia put on the sensor, at its origin, in S.

    :math:`L_F = m (R^T g - a_{c,S})`, :math:`L_\tau = c_S \times L_F - (I_S \alpha_S +
    \omega_S \times I_S \omega_S)` (module docstring); the raw reading without contact
    is ``load_wrench + payload.bias``.

    Parameters
    ----------
    R_base_sensor : array-like, shape (3, 3) or (N, 3, 3)
        Sensor orientation in ``base``.
    payload : ToolPayload
    gravity : array-like, shape (3,)
        [m/s^2] in base.
    accel : array-like, shape (3,) or (N, 3), optional
        Classical linear acceleration [m/s^2] of the sensor origin in base axes (e.g.
        Pinocchio ``getFrameClassicalAcceleration(model, data, tool_frame,
        LOCAL_WORLD_ALIGNED).linear``; not the spatial ``getFrameAcceleration``).
        None = at rest.
    omega, alpha : array-like, shape (3,) or (N, 3), optional
        Angular velocity [rad/s] and acceleration [rad/s^2] in base axes. None = 0.
    check : bool
        Validate the inputs (default).

    Returns
    -------
    ndarray, shape (6,) or (N, 6)
        (f [N], tau [Nm]) in the sensor frame, torque about the sensor origin.
    """
    if check:
        rot, _, _, gravity, accel, omega, alpha = _checked_common(
            R_base_sensor, np.zeros(3), np.zeros(3), payload, gravity, accel, omega, alpha,
            ())
    else:
        rot, gravity = R_base_sensor, np.asarray(gravity, dtype=float)
    return _load(rot, payload.mass, payload.com, payload.inertia, gravity, accel, omega,
                 alpha)


def compensate(raw_sensor, R_base_sensor, p_base_sensor, p_base_tcp, payload, gravity=GRAVITY,
               accel=None, omega=None, alpha=None, *, check=True):
    r"""Contact wrench (tool on environment, at the TCP, base axes) from a raw reading.

    .. math::

        F = R (L_F - f_{raw} + b_F), \qquad
        \tau_{tcp} = R (L_\tau - \tau_{raw} + b_\tau) + (s - p_{tcp}) \times F

    with the load wrench :math:`L` of :func:`load_wrench` (gravity only when ``accel``,
    ``omega`` and ``alpha`` are None: the realistic compensation of a driver that does
    not know the tool's acceleration).

    Parameters
    ----------
    raw_sensor : array-like, shape (6,) or (N, 6)
        Raw reading (f [N], tau [Nm]): the wrench acting on the sensor, in the sensor
        frame, torque about its measurement origin, bias included.
    R_base_sensor : array-like, shape (3, 3) or (N, 3, 3)
        Sensor axes in ``base`` (Pinocchio frame ``tool`` or ``ft_sensor``).
    p_base_sensor : array-like, shape (3,) or (N, 3)
        Sensor measurement origin [m] in base (origin of Pinocchio frame ``tool``, *not*
        of ``ft_sensor``).
    p_base_tcp : array-like, shape (3,) or (N, 3)
        TCP [m] in base (frame ``tcp``).
    payload : ToolPayload
        Tool mass, centre of mass (sensor frame), inertia, bias.
    gravity : array-like, shape (3,)
        [m/s^2] in base.
    accel, omega, alpha : array-like, shape (3,) or (N, 3), optional
        Inertial compensation: classical linear acceleration of the sensor origin
        [m/s^2], angular velocity [rad/s], angular acceleration [rad/s^2], base axes
        (see :func:`load_wrench`).
    check : bool
        Validate the inputs (default). ``False`` for a real-time loop that passes float
        ndarrays of the documented shapes and a valid payload.

    Returns
    -------
    ndarray, shape (6,) or (N, 6)
        (F_x, F_y, F_z [N], tau_x, tau_y, tau_z [Nm]): the wrench the tool exerts on
        the environment, at the TCP, base axes (lfd_ros's convention).
    """
    if check:
        raw = _finite_array(raw_sensor, (6,), 'raw_sensor')
        rot, p_s, p_tcp, gravity, accel, omega, alpha = _checked_common(
            R_base_sensor, p_base_sensor, p_base_tcp, payload, gravity, accel, omega, alpha,
            raw.shape[:-1])
    else:
        raw, rot, p_s, p_tcp = raw_sensor, R_base_sensor, p_base_sensor, p_base_tcp
        gravity = np.asarray(gravity, dtype=float)
    return _compensate(raw, rot, p_s, p_tcp, payload.mass, payload.com, payload.inertia,
                       payload.bias, gravity, accel, omega, alpha)


def _cross1(a, b):
    """a x b of two 3-sequences of floats, as a tuple."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def compensate1(raw, rot, p_s, p_tcp, payload, gravity=GRAVITY, accel=None, omega=None,
                alpha=None):
    """:func:`compensate` of one reading, unchecked, on Python floats: the formula of
    :func:`_compensate` written out for 3-vectors, because numpy's per-call overhead on
    them is most of the cost at 1 kHz (a test compares the two). Arguments as there
    (``rot`` a (3, 3) ndarray, vectors 3-sequences); returns a (6,) ndarray."""
    r = rot.tolist()
    rt = list(zip(*r))                                  # R^T rows

    def rt_mul(v):
        return [rt[i][0] * v[0] + rt[i][1] * v[1] + rt[i][2] * v[2] for i in range(3)]

    def r_mul(v):
        return [r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2] for i in range(3)]

    m, c = payload.mass, payload.com.tolist()
    g_s = rt_mul(gravity)
    acc_c = [-g_s[0], -g_s[1], -g_s[2]]
    if accel is not None:
        a_s = rt_mul(accel)
        acc_c = [acc_c[i] + a_s[i] for i in range(3)]
    w_s = al_s = None
    if omega is not None:
        w_s = rt_mul(omega)
        wwc = _cross1(w_s, _cross1(w_s, c))
        acc_c = [acc_c[i] + wwc[i] for i in range(3)]
    if alpha is not None:
        al_s = rt_mul(alpha)
        ac = _cross1(al_s, c)
        acc_c = [acc_c[i] + ac[i] for i in range(3)]
    f_load = [-m * a for a in acc_c]
    t_load = list(_cross1(c, f_load))
    inertia = payload.inertia
    if inertia is not None:
        ii = inertia.tolist()
        for v, cross_w in ((al_s, False), (w_s, True)):
            if v is None:
                continue
            iv = [ii[i][0] * v[0] + ii[i][1] * v[1] + ii[i][2] * v[2] for i in range(3)]
            d = _cross1(v, iv) if cross_w else iv
            t_load = [t_load[i] - d[i] for i in range(3)]
    raw, bias = list(raw), payload.bias.tolist()
    force = r_mul([f_load[i] - raw[i] + bias[i] for i in range(3)])
    torque = r_mul([t_load[i] - raw[3 + i] + bias[3 + i] for i in range(3)])
    lever = [p_s[i] - p_tcp[i] for i in range(3)]
    lf = _cross1(lever, force)
    return np.array(force + [torque[i] + lf[i] for i in range(3)])


def raw_from_contact(contact, R_base_sensor, p_base_sensor, p_base_tcp, payload,
                     gravity=GRAVITY, accel=None, omega=None, alpha=None, *, check=True):
    r"""What the sensor reads (raw, bias included) for a given contact wrench.

    The inverse of :func:`compensate` (same parameters and conventions):

    .. math::

        f_{raw} = L_F - R^T F + b_F, \qquad
        \tau_{raw} = L_\tau - R^T (\tau_{tcp} + (p_{tcp} - s) \times F) + b_\tau

    Parameters
    ----------
    contact : array-like, shape (6,) or (N, 6)
        Wrench the tool exerts on the environment (F [N], tau [Nm]), at the TCP, base axes.
    R_base_sensor, p_base_sensor, p_base_tcp, payload, gravity, accel, omega, alpha, check
        As in :func:`compensate`.

    Returns
    -------
    ndarray, shape (6,) or (N, 6)
        Raw reading (f [N], tau [Nm]): wrench on the sensor, sensor frame, about its origin.
    """
    if check:
        contact = _finite_array(contact, (6,), 'contact')
        rot, p_s, p_tcp, gravity, accel, omega, alpha = _checked_common(
            R_base_sensor, p_base_sensor, p_base_tcp, payload, gravity, accel, omega, alpha,
            contact.shape[:-1])
    else:
        rot, p_s, p_tcp = R_base_sensor, p_base_sensor, p_base_tcp
        gravity = np.asarray(gravity, dtype=float)
    return _raw_from_contact(contact, rot, p_s, p_tcp, payload.mass, payload.com,
                             payload.inertia, payload.bias, gravity, accel, omega, alpha)


def estimate_bias(raw_sensor, R_base_sensor, payload, gravity=GRAVITY):
    """Sensor bias (6,) from readings without contact, at rest, with a known tool (tare).

    ``b = mean_i (raw_i - L_i)`` with the static load wrench :math:`L_i` of
    :func:`load_wrench`: re-zeroes a drifting sensor at a free pose without a full
    :mod:`ft_calibration` (use ``payload.with_bias(b)``).

    Parameters
    ----------
    raw_sensor : array-like, shape (6,) or (N, 6)
        Raw readings [N, Nm] (sensor frame), no contact, arm at rest.
    R_base_sensor : array-like, shape (3, 3) or (N, 3, 3)
    payload : ToolPayload (its bias is ignored)
    gravity : array-like, shape (3,)

    Returns
    -------
    ndarray, shape (6,)
    """
    raw = _finite_array(raw_sensor, (6,), 'raw_sensor')
    rot, _, _, gravity, _, _, _ = _checked_common(R_base_sensor, np.zeros(3), np.zeros(3),
                                                  payload, gravity, None, None, None,
                                                  raw.shape[:-1])
    diff = raw - _load(rot, payload.mass, payload.com, None, gravity, None, None, None)
    return diff.reshape(-1, 6).mean(axis=0)
