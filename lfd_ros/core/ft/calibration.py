r"""F/T sensor payload calibration: tool mass, centre of mass and sensor bias from static poses.

With the arm at rest at N orientations :math:`R_i = R_{base,S}` of the sensor and no
contact, the raw reading (wrench on the sensor, sensor frame S, about its origin; see
:mod:`lfd_ros.core.ft.compensation`) is the tool's weight plus the sensor offset:

.. math::

    f_i = m R_i^T g + b_F, \qquad
    \tau_i = c \times (m R_i^T g) + b_\tau

(:math:`m` [kg], :math:`c` [m] the centre of mass in S, :math:`b = (b_F, b_\tau)`, g
gravity in base). Both are linear in the unknowns. With the unit gravity direction in
the sensor frame :math:`u_i = R_i^T g / |g|` and :math:`[u]_\times` the cross-product
matrix (:math:`c \times u = -[u]_\times c`), stacking the poses gives two independent
least-squares problems whose unknowns each share one unit (so that the condition
numbers are dimensionless):

.. math::

    \begin{bmatrix} f_1 \\ \vdots \\ f_N \end{bmatrix} =
    \underbrace{\begin{bmatrix} u_1 & I_3 \\ \vdots & \vdots \\ u_N & I_3 \end{bmatrix}}_{A_F
    \in \mathbb{R}^{3N \times 4}}
    \begin{bmatrix} m |g| \\ b_F \end{bmatrix}, \qquad
    \begin{bmatrix} \tau_1 \\ \vdots \\ \tau_N \end{bmatrix} =
    \underbrace{\begin{bmatrix} -[u_1]_\times & I_3 \\ \vdots & \vdots \\
    -[u_N]_\times & I_3 \end{bmatrix}}_{A_\tau \in \mathbb{R}^{3N \times 6}}
    \begin{bmatrix} m |g| c \\ b_\tau \end{bmatrix}

and :math:`c = (m |g| c) / (m |g|)`.

Identifiability: :math:`A_F` has full rank iff the :math:`u_i` are not all equal;
:math:`A_\tau` iff their differences span at least 2 dimensions (:math:`[d]_\times` has
rank 2, null space :math:`d`): poses that differ only by a rotation about the gravity
axis all have the *same* :math:`u_i` and identify nothing. :func:`calibrate` refuses
pose sets whose design matrices have a condition number above ``condition_limit``;
:func:`suggest_orientations` gives ≤ 8 orientations with condition numbers of 2-4.

Pure numpy (+ pyyaml for :func:`write_calibration` / :func:`read_calibration`).
"""
from dataclasses import dataclass
import datetime
import math

import numpy as np

from lfd_ros.core.ft.compensation import GRAVITY, ToolPayload, _finite_array, check_rotation

__all__ = ['CONDITION_LIMIT', 'MIN_POSES', 'CalibrationResult', 'StaticPoseCollector', 'calibrate',
           'design_matrices', 'gravity_span', 'suggest_orientations', 'write_calibration',
           'read_calibration']

#: Largest accepted condition number of either design matrix. The estimate's error is
#: about cond x noise / sqrt(3N): at 30 and the SensONE's 0.03 N noise with 8 poses that
#: is <= 0.2 N, i.e. 2 % of a 1 kg tool's weight in the worst direction (typ. much less);
#: a pose set tilted by only ~5 deg reaches it.
CONDITION_LIMIT = 30.0
#: Fewest poses accepted (3 poses = 9 equations for the 6 torque unknowns).
MIN_POSES = 3
_SPAN_TOL = 1e-6   # RMS spread of u_i along a direction below this counts as none
_HINT = "add poses tilted about the sensor's x and y axes"
_STILL_ANGLE = math.radians(0.2)   # turning more ends a still window


# --------------------------------------------------------------------------- helpers
def _skew(u):
    """Cross-product matrices (..., 3, 3) of vectors (..., 3) (unchecked)."""
    out = np.zeros(u.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -u[..., 2], u[..., 1]
    out[..., 1, 0], out[..., 1, 2] = u[..., 2], -u[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -u[..., 1], u[..., 0]
    return out


def _directions(rotations, gravity):
    """Unit gravity directions u_i (N, 3) in the sensor frame and |g| (unchecked)."""
    g0 = float(np.linalg.norm(gravity))
    return np.einsum('nji,j->ni', rotations, gravity / g0), g0


def _design(u):
    """A_F (3N, 4), A_tau (3N, 6) from unit directions u (N, 3) (unchecked)."""
    n = u.shape[0]
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    a_f = np.concatenate([u[:, :, None], eye], axis=2).reshape(3 * n, 4)
    a_t = np.concatenate([-_skew(u), eye], axis=2).reshape(3 * n, 6)
    return a_f, a_t


def _span(u):
    """Number of directions (0..3) along which the u_i spread by more than _SPAN_TOL."""
    sv = np.linalg.svd(u - u.mean(axis=0), compute_uv=False) / math.sqrt(u.shape[0])
    return int(np.count_nonzero(sv > _SPAN_TOL))


def _check_gravity(gravity):
    g = _finite_array(gravity, (3,), 'gravity')
    if g.ndim != 1 or np.linalg.norm(g) < 1e-6:
        raise ValueError(f'gravity must be a non-zero vector of shape (3,) [m/s^2]; got {g}')
    return g


def _check_rotations(rotations):
    rot = check_rotation(rotations, 'rotations')
    if rot.ndim != 3:
        raise ValueError(f'rotations must have shape (N, 3, 3), one sensor orientation '
                         f'R_base_sensor per pose; got {rot.shape}')
    return rot


# --------------------------------------------------------------------------- public API
@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Estimated payload of an F/T sensor (output of :func:`calibrate`).

    Attributes
    ----------
    mass : float
        Tool mass [kg].
    com : ndarray, shape (3,)
        Centre of mass [m] in the sensor frame, relative to the measurement origin.
    bias : ndarray, shape (6,)
        Sensor offset (b_F [N], b_tau [Nm]) of the raw reading, sensor frame.
    force_rms, torque_rms : float
        RMS over all 3N components of the fit residuals [N], [Nm] (noise plus model
        error; about ``sqrt((3N - p) / 3N)`` times the noise std, p = 4 resp. 6).
    force_condition, torque_condition : float
        2-norm condition numbers of :math:`A_F` and :math:`A_\\tau` (dimensionless).
    n_poses : int
    frame : str
        Name of the sensor frame the parameters are expressed in.
    date : str
        ISO 8601 time of the calibration (UTC).
    residuals : ndarray, shape (N, 6), optional
        Per-pose residuals (fit - reading) [N, Nm]; a pose with an unnoticed contact
        (cable pull, a touch) stands out here. Not stored in the YAML file.
    """

    mass: float
    com: np.ndarray
    bias: np.ndarray
    force_rms: float
    torque_rms: float
    force_condition: float
    torque_condition: float
    n_poses: int
    frame: str = 'tool'
    date: str = ''
    residuals: np.ndarray = None

    def to_payload(self, inertia=None):
        """:class:`~lfd_ros.core.ft.compensation.ToolPayload` with this mass, com and bias.

        ``inertia`` (3, 3) [kg m^2] about the com, sensor axes, e.g. from CAD; a static
        calibration cannot identify it.
        """
        return ToolPayload(self.mass, self.com, inertia, self.bias)

    def to_dict(self):
        """The YAML layout (plain Python types); see :func:`write_calibration`."""
        return {
            'mass_kg': float(self.mass),
            'com_m': [float(v) for v in self.com],
            'bias': [float(v) for v in self.bias],
            'frame': str(self.frame),
            'residuals': {'force_rms_n': float(self.force_rms),
                          'torque_rms_nm': float(self.torque_rms)},
            'condition': {'force': float(self.force_condition),
                          'torque': float(self.torque_condition)},
            'n_poses': int(self.n_poses),
            'date': str(self.date),
        }

    @classmethod
    def from_dict(cls, mapping, source='calibration'):
        """Validated inverse of :meth:`to_dict`; ValueError names ``source`` and the field."""
        if not isinstance(mapping, dict):
            raise ValueError(f'{source}: expected a mapping with fields {", ".join(_FIELDS)}; '
                             f'got {type(mapping).__name__}')
        missing = [k for k in _FIELDS if k not in mapping]
        if missing:
            raise ValueError(f'{source}: missing field {missing[0]!r} (a calibration file '
                             f'has {", ".join(_FIELDS)})')

        def number(value, name, lower=-math.inf, strict=False, what=''):
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if ok:
                value = float(value)
                ok = math.isfinite(value) and (value > lower if strict else value >= lower)
            if not ok:
                bound = ('' if lower == -math.inf
                         else f' {">" if strict else ">="} {lower:g}')
                raise ValueError(f'{source}: field {name!r} must be a finite number{bound}'
                                 f'{what}; got {value!r}')
            return value

        def vector(value, name, n, unit):
            if not isinstance(value, (list, tuple)) or len(value) != n:
                raise ValueError(f'{source}: field {name!r} must be a list of {n} numbers '
                                 f'{unit}; got {value!r}')
            return np.array([number(v, f'{name}[{i}]') for i, v in enumerate(value)])

        def sub(name, keys):
            value = mapping[name]
            if not isinstance(value, dict) or any(k not in value for k in keys):
                raise ValueError(f'{source}: field {name!r} must be a mapping with '
                                 f'{", ".join(keys)}; got {value!r}')
            return value

        mass = number(mapping['mass_kg'], 'mass_kg', 0.0, strict=True, what=' [kg]')
        com = vector(mapping['com_m'], 'com_m', 3, '[m] (x, y, z in the sensor frame)')
        bias = vector(mapping['bias'], 'bias', 6, '(f_x, f_y, f_z [N], tau_x, tau_y, '
                                                  'tau_z [Nm])')
        frame = mapping['frame']
        if not isinstance(frame, str) or not frame:
            raise ValueError(f'{source}: field \'frame\' must be a non-empty frame name; '
                             f'got {frame!r}')
        res = sub('residuals', ('force_rms_n', 'torque_rms_nm'))
        cond = sub('condition', ('force', 'torque'))
        n_poses = mapping['n_poses']
        if not isinstance(n_poses, int) or isinstance(n_poses, bool) or n_poses < MIN_POSES:
            raise ValueError(f'{source}: field \'n_poses\' must be an integer >= {MIN_POSES}; '
                             f'got {n_poses!r}')
        date = mapping['date']
        if isinstance(date, (datetime.date, datetime.datetime)):
            date = date.isoformat()
        if not isinstance(date, str):
            raise ValueError(f'{source}: field \'date\' must be an ISO 8601 string; '
                             f'got {date!r}')
        return cls(mass=mass, com=com, bias=bias,
                   force_rms=number(res['force_rms_n'], 'residuals.force_rms_n', 0.0),
                   torque_rms=number(res['torque_rms_nm'], 'residuals.torque_rms_nm', 0.0),
                   force_condition=number(cond['force'], 'condition.force', 1.0),
                   torque_condition=number(cond['torque'], 'condition.torque', 1.0),
                   n_poses=n_poses, frame=frame, date=date)


_FIELDS = ('mass_kg', 'com_m', 'bias', 'frame', 'residuals', 'condition', 'n_poses', 'date')


def gravity_span(rotations, gravity=GRAVITY):
    """How many directions (0-3) the gravity direction in the sensor frame varies along.

    0: all poses see gravity alike (identical poses, or poses differing by rotations
    about the gravity axis); 1: the force parameters are identifiable but not the
    centre of mass; >= 2 needed for :func:`calibrate`.

    Parameters
    ----------
    rotations : array-like, shape (N, 3, 3)
        Sensor orientations R_base_sensor.
    gravity : array-like, shape (3,) [m/s^2]

    Returns
    -------
    int
    """
    u, _ = _directions(_check_rotations(rotations), _check_gravity(gravity))
    return _span(u)


def design_matrices(rotations, gravity=GRAVITY):
    """The design matrices A_F (3N, 4) and A_tau (3N, 6) of the module docstring.

    Parameters
    ----------
    rotations : array-like, shape (N, 3, 3)
        Sensor orientations R_base_sensor.
    gravity : array-like, shape (3,) [m/s^2]

    Returns
    -------
    a_force : ndarray, shape (3N, 4)
        Unknowns (m |g| [N], b_F [N]).
    a_torque : ndarray, shape (3N, 6)
        Unknowns (m |g| c [Nm], b_tau [Nm]).
    """
    u, _ = _directions(_check_rotations(rotations), _check_gravity(gravity))
    return _design(u)


def calibrate(raw_wrenches, rotations, gravity=GRAVITY, *, frame='tool',
              condition_limit=CONDITION_LIMIT, date=None):
    r"""Tool mass, centre of mass and sensor bias from raw readings at static poses.

    Solves the two linear least-squares problems of the module docstring.

    Parameters
    ----------
    raw_wrenches : array-like, shape (N, 6)
        Raw readings (f [N], tau [Nm]): wrench on the sensor, sensor frame, torque about
        its measurement origin; arm at rest, no contact (average a second of samples
        per pose).
    rotations : array-like, shape (N, 3, 3)
        Sensor orientation R_base_sensor at each pose (Pinocchio frame ``tool``).
    gravity : array-like, shape (3,)
        [m/s^2] in base.
    frame : str
        Sensor frame name stored with the result.
    condition_limit : float
        Largest accepted condition number of :math:`A_F` and :math:`A_\tau`.
    date : str, optional
        ISO 8601 time stored with the result (default: now, UTC).

    Returns
    -------
    CalibrationResult

    Raises
    ------
    ValueError
        Fewer than :data:`MIN_POSES` poses, mismatched shapes, non-finite data,
        non-orthonormal rotations, a degenerate pose set (gravity direction spanning
        fewer than 2 dimensions in the sensor frame, or a condition number above
        ``condition_limit``), or a non-positive estimated mass (the reading's sign
        convention or the gravity vector is wrong).
    """
    raw = _finite_array(raw_wrenches, (6,), 'raw_wrenches')
    if raw.ndim != 2:
        raise ValueError(f'raw_wrenches must have shape (N, 6), one reading per pose; '
                         f'got {raw.shape}')
    rot = _check_rotations(rotations)
    n = raw.shape[0]
    if rot.shape[0] != n:
        raise ValueError(f'raw_wrenches has {n} poses but rotations has {rot.shape[0]}; '
                         f'expected one sensor orientation per reading')
    if n < MIN_POSES:
        raise ValueError(f'calibration needs at least {MIN_POSES} poses; got {n} ({_HINT})')
    gravity = _check_gravity(gravity)
    limit = float(condition_limit)
    if not limit >= 1.0:
        raise ValueError(f'condition_limit must be >= 1; got {condition_limit!r}')

    u, g0 = _directions(rot, gravity)
    a_f, a_t = _design(u)
    cond_f, cond_t = float(np.linalg.cond(a_f)), float(np.linalg.cond(a_t))
    span = _span(u)
    if span < 2 or not (cond_f <= limit and cond_t <= limit):
        which = [name for name, c, need in (('force', cond_f, 1), ('torque', cond_t, 2))
                 if span < need or not c <= limit]
        spread = math.degrees(float(np.arccos(np.clip(u @ u.T, -1.0, 1.0)).max()))
        how = (f'spans only {span} dimension(s) (2 needed)' if span < 2 else
               f'spans {span} dimension(s) but varies by only {spread:.3g} deg between poses')
        raise ValueError(
            f'pose set is degenerate ({" and ".join(which)} parameters not '
            f'{"identifiable" if span < 2 else "well identified"}): the gravity direction '
            f'in the sensor frame {how} / condition number {max(cond_f, cond_t):.3g} > '
            f'limit {limit:g}; {_HINT}')

    x_f, *_ = np.linalg.lstsq(a_f, raw[:, :3].reshape(-1), rcond=None)
    x_t, *_ = np.linalg.lstsq(a_t, raw[:, 3:].reshape(-1), rcond=None)
    weight = float(x_f[0])                        # m |g| [N]
    mass = weight / g0
    if not mass > 0.0:
        raise ValueError(
            f'estimated tool mass {mass:.4g} kg is not positive: the readings must be the '
            f'wrench acting ON the sensor (a hanging tool pulls along the gravity direction '
            f'of the sensor frame), rotations R_base_sensor (not their transpose), gravity '
            f'{gravity.tolist()} m/s^2 in base')
    com = x_t[:3] / weight
    r_f = (a_f @ x_f).reshape(n, 3) - raw[:, :3]
    r_t = (a_t @ x_t).reshape(n, 3) - raw[:, 3:]
    if date is None:
        date = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')
    return CalibrationResult(
        mass=mass, com=com, bias=np.concatenate([x_f[1:], x_t[3:]]),
        force_rms=float(np.sqrt(np.mean(r_f ** 2))),
        torque_rms=float(np.sqrt(np.mean(r_t ** 2))),
        force_condition=cond_f, torque_condition=cond_t, n_poses=n, frame=str(frame),
        date=str(date), residuals=np.concatenate([r_f, r_t], axis=1))


class StaticPoseCollector:
    """Picks the static poses of a calibration out of a stream of readings.

    Feed it every raw reading with the sensor rotation and the joint speed at that time
    (:meth:`add`). A pose is taken when the arm has been still (every joint slower than
    ``max_speed``, the sensor turned by less than 0.2 deg) for ``still_time`` and its gravity direction in the sensor frame is at
    least ``min_angle`` from every pose taken so far: the mean raw reading and the mean
    rotation of the still window's last ``still_time`` become one pose. Move the arm
    (hand-guided, or by a joint-space controller) to the next orientation and hold it.

    Parameters
    ----------
    still_time : float
        [s] of stillness per pose (the mean over it reduces the noise).
    max_speed : float
        [rad/s] largest joint speed counted as still.
    min_angle : float
        [rad] least angle between the gravity directions of two poses.
    gravity : array-like (3,)
        [m/s^2] in base.
    """

    def __init__(self, still_time=1.0, max_speed=0.005, min_angle=math.radians(15.0),
                 gravity=GRAVITY):
        self.still_time = float(still_time)
        self.max_speed = float(max_speed)
        self.min_angle = float(min_angle)
        g = _check_gravity(gravity)
        self._g_unit = g / np.linalg.norm(g)
        self.raws, self.rotations = [], []       # the poses taken
        self._window = []                        # (t, raw, R) since the arm came to rest
        self.last_rejected_angle = None          # [rad] of the last still pose not taken

    def add(self, t, raw, rotation, speed):
        """One reading (6,) at time ``t`` [s] with R_base_sensor (3, 3) and the largest
        joint speed [rad/s]. Returns True when it completed a new pose."""
        rotation = np.asarray(rotation)
        if self._window:       # a slow drift (or a jump) also ends the still window
            r0 = self._window[0][2]
            turned = float(np.trace(r0.T @ rotation)) < 1.0 + 2.0 * math.cos(_STILL_ANGLE)
        if not speed <= self.max_speed or (self._window and turned):
            self._window.clear()
            if not speed <= self.max_speed:
                return False
        self._window.append((t, np.asarray(raw, dtype=float), rotation))
        if self._window[-1][0] - self._window[0][0] < self.still_time:
            return False
        raws = np.array([w[1] for w in self._window])
        rots = np.array([w[2] for w in self._window])
        self._window.clear()
        u, s, vt = np.linalg.svd(rots.mean(axis=0))     # the mean rotation (chordal)
        rot = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
        g_s = rot.T @ self._g_unit
        for r in self.rotations:
            angle = math.acos(min(1.0, max(-1.0, float(g_s @ (r.T @ self._g_unit)))))
            if angle < self.min_angle:
                self.last_rejected_angle = angle
                return False
        self.raws.append(raws.mean(axis=0))
        self.rotations.append(rot)
        return True

    def calibrate(self, **kwargs):
        """:func:`calibrate` on the poses taken."""
        return calibrate(np.array(self.raws), np.array(self.rotations), **kwargs)


def suggest_orientations(n_poses=8, tilt=math.radians(45.0), R_start=None):
    r"""Sensor orientations for :func:`calibrate`: the start and a ring of tilts around it.

    Pose 0 is ``R_start``; pose k = 1..n-1 is ``R_start`` tilted by ``tilt`` about the
    sensor-frame axis :math:`(\cos\psi_k, \sin\psi_k, 0)`, :math:`\psi_k = 2\pi (k-1)/(n-1)`,
    so that (with the sensor z axis vertical at the start) the gravity direction in the
    sensor frame sweeps a cone of half-angle ``tilt``. Condition numbers of
    :math:`(A_F, A_\tau)` for 8 poses: 60 deg (1.9, 2.4), 45 deg (2.6, 3.4),
    30 deg (4.0, 5.5). The default 45 deg is reachable by the Panda about the TCP of
    ``HOME_Q['empty']`` (60 deg is too, with joint 4 within 0.1 rad of its limit). No
    rotation about the sensor's own z axis is involved (the cable stays put); positions
    are the caller's choice (e.g. keep the TCP fixed).

    Parameters
    ----------
    n_poses : int
        3 <= n_poses (8 is plenty).
    tilt : float
        Tilt angle [rad], 0 < tilt <= pi/2 (default 45 deg).
    R_start : array-like, shape (3, 3), optional
        Start orientation R_base_sensor; default the flange pointing down with its x
        axis along base x (``diag(1, -1, -1)``, the TCP axes = base axes pose of
        ``lfd_ros.tasks.HOME_Q``).

    Returns
    -------
    ndarray, shape (n_poses, 3, 3)
        R_base_sensor of each pose.
    """
    if isinstance(n_poses, bool) or not isinstance(n_poses, (int, np.integer)) \
            or n_poses < MIN_POSES:
        raise ValueError(f'n_poses must be an integer >= {MIN_POSES}; got {n_poses!r}')
    tilt = float(tilt)
    if not 0.0 < tilt <= math.pi / 2 + 1e-12:
        raise ValueError(f'tilt must be in (0, pi/2] rad; got {tilt}')
    start = (np.diag([1.0, -1.0, -1.0]) if R_start is None
             else check_rotation(R_start, 'R_start'))
    if start.ndim != 2:
        raise ValueError(f'R_start must have shape (3, 3); got {start.shape}')
    out = np.empty((n_poses, 3, 3))
    out[0] = start
    c, s = math.cos(tilt), math.sin(tilt)
    for k in range(1, n_poses):
        psi = 2.0 * math.pi * (k - 1) / (n_poses - 1)
        axis = np.array([math.cos(psi), math.sin(psi), 0.0])
        kx = _skew(axis)
        out[k] = start @ (np.eye(3) + s * kx + (1.0 - c) * kx @ kx)   # Rodrigues
    return out


def write_calibration(path, result):
    """Write a :class:`CalibrationResult` as YAML (layout of :meth:`~CalibrationResult.to_dict`).

    ::

        mass_kg: 0.98
        com_m: [x, y, z]          # sensor frame, from the measurement origin
        bias: [fx, fy, fz, tx, ty, tz]   # raw-reading offset [N, Nm]
        frame: tool
        residuals: {force_rms_n: ..., torque_rms_nm: ...}
        condition: {force: ..., torque: ...}
        n_poses: 8
        date: '2025-01-01T12:00:00+00:00'
    """
    import yaml
    if not isinstance(result, CalibrationResult):
        raise TypeError(f'result must be a CalibrationResult; got {type(result).__name__}')
    header = ('# F/T sensor payload calibration (ft_calibration.calibrate). mass_kg [kg]; '
              'com_m [m] in frame `frame`,\n# from the measurement origin; bias = offset of '
              'the raw reading (wrench on the sensor): f [N], tau [Nm].\n')
    text = yaml.safe_dump(result.to_dict(), sort_keys=False, default_flow_style=None)
    with open(path, 'w', encoding='utf-8') as f:
        f.write(header + text)


def read_calibration(path):
    """Read a file written by :func:`write_calibration`.

    Returns
    -------
    CalibrationResult (``residuals`` None).

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        Not YAML, not a mapping, or a missing or invalid field; the message names the
        file and the field.
    """
    import yaml
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except FileNotFoundError:
        raise FileNotFoundError(f'F/T calibration file {path} not found') from None
    except yaml.YAMLError as exc:
        raise ValueError(f'{path}: not valid YAML: {exc}') from None
    return CalibrationResult.from_dict(data, source=str(path))
