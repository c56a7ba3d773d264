"""Impedance behaviour modulation (thesis 3.6): stiffness from the demonstrations' spread.

Per axis (27), linear in sigma between ``K_max`` (sigma <= sigma_min) and ``K_min``
(sigma >= sigma_max):

.. math::

    K_{imp}(\\sigma) = \\begin{cases} K_{min}, & \\sigma > \\sigma_{max} \\\\
        K_{max}, & \\sigma < \\sigma_{min} \\\\
        \\frac{(\\sigma - \\sigma_{min})(K_{min} - K_{max})}{\\sigma_{max} - \\sigma_{min}}
        + K_{max}, & \\text{otherwise} \\end{cases}   (27)

The three translational axes use the ``pos`` parameters [m -> N/m], the three rotational
axes the ``rot`` ones [rad -> Nm/rad]. Defaults are the thesis' values (4.2.2, Appendix B),
also in ``config/learner.yaml`` (``stiffness.*``). Pure numpy.

(27) per base axis (the thesis, ``stiffness.model: diagonal``) reads a spread along a
diagonal as the same spread on two axes. ``full`` takes the principal axes of the 3x3
covariance of the position and of the rotation vector instead (as Enayati et al., the
thesis' related work): ``C = V diag(lambda) V^T``, (27) on ``sqrt(lambda)`` per principal
axis, ``K = V diag(k) V^T`` per block. With uncorrelated axes both are the same.
"""
import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ['as_matrix6', 'StiffnessParams', 'stiffness_from_sigma', 'constant_stiffness',
           'CONSTANT_MODES',
           'STIFFNESS_MODELS', 'COVARIANCE_PAIRS', 'covariance_blocks', 'covariance_pairs',
           'stiffness_full', 'diagonal_matrices']

#: How the learner maps the spread to stiffness: per base axis (27), or per principal axis
#: of the covariance.
STIFFNESS_MODELS = ('diagonal', 'full')
#: The off-diagonal entries of a 3x3 block kept in a covariance profile, in this order:
#: xy, xz, yz (the same for the rotation vector: rx ry, rx rz, ry rz).
COVARIANCE_PAIRS = ((0, 1), (0, 2), (1, 2))

#: Constant-stiffness levels (Table 1 comparison and single-demonstration runs).
CONSTANT_MODES = ('K_min', 'K_max', 'K_const')


@dataclass
class StiffnessParams:
    """Parameters of (27) and the constant levels.

    Attributes
    ----------
    k_pos_min, k_pos_max, k_pos_const : float
        Translational stiffness [N/m].
    sigma_pos_min, sigma_pos_max : float
        Translational standard-deviation thresholds [m].
    k_rot_min, k_rot_max, k_rot_const : float
        Rotational stiffness [Nm/rad].
    sigma_rot_min, sigma_rot_max : float
        Rotational standard-deviation thresholds [rad].
    """

    k_pos_min: float = 40.0
    k_pos_max: float = 600.0
    sigma_pos_min: float = 0.0025
    sigma_pos_max: float = 0.05
    k_rot_min: float = 3.0
    k_rot_max: float = 15.0
    sigma_rot_min: float = math.pi / 90.0
    sigma_rot_max: float = math.pi / 6.0
    k_pos_const: float = 400.0
    k_rot_const: float = 12.0

    def __post_init__(self):
        for f in fields(self):
            v = float(getattr(self, f.name))
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f'stiffness.{f.name} must be finite and > 0 (27), got {v}')
            setattr(self, f.name, v)
        for kind in ('pos', 'rot'):
            lo, hi = getattr(self, f'sigma_{kind}_min'), getattr(self, f'sigma_{kind}_max')
            if not lo < hi:
                raise ValueError(f'stiffness.sigma_{kind}_min ({lo}) must be < '
                                 f'stiffness.sigma_{kind}_max ({hi})')

    @classmethod
    def from_params(cls, params, prefix='stiffness.'):
        """From flattened params (``stiffness.k_pos_min`` ...); missing keys keep defaults."""
        kw = {f.name: params[prefix + f.name] for f in fields(cls) if prefix + f.name in params}
        return cls(**kw)

    def per_axis(self):
        """``(k_min, k_max, sigma_min, sigma_max)``, each shape (6,) [x, y, z, rx, ry, rz]."""
        def rep(a, b):
            return np.array([a] * 3 + [b] * 3)
        return (rep(self.k_pos_min, self.k_rot_min), rep(self.k_pos_max, self.k_rot_max),
                rep(self.sigma_pos_min, self.sigma_rot_min),
                rep(self.sigma_pos_max, self.sigma_rot_max))


def stiffness_from_sigma(sigma, params=None):
    """Stiffness per axis from standard deviations, (27).

    Parameters
    ----------
    sigma : array-like, shape (..., 6)
        Standard deviations [m x3, rad x3] in the order x, y, z, rx, ry, rz.
    params : StiffnessParams, optional

    Returns
    -------
    k : ndarray, shape (..., 6)
        Diagonal stiffness [N/m x3, Nm/rad x3].
    """
    params = StiffnessParams() if params is None else params
    sigma = np.asarray(sigma, dtype=float)
    if sigma.shape[-1:] != (6,):
        raise ValueError(f'sigma: expected shape (..., 6), got {sigma.shape}')
    if not np.all(np.isfinite(sigma)):
        raise ValueError('sigma: contains NaN or inf')
    k_min, k_max, s_min, s_max = params.per_axis()
    s = np.clip(sigma, s_min, s_max)  # the saturations of (27); both branches meet at the ends
    return k_max + (s - s_min) * (k_min - k_max) / (s_max - s_min)


def constant_stiffness(mode, params=None):
    """Constant stiffness (6,) [N/m x3, Nm/rad x3]: ``'K_min'``, ``'K_max'`` or ``'K_const'``."""
    params = StiffnessParams() if params is None else params
    levels = {
        'K_min': (params.k_pos_min, params.k_rot_min),
        'K_max': (params.k_pos_max, params.k_rot_max),
        'K_const': (params.k_pos_const, params.k_rot_const),
    }
    if mode not in levels:
        raise ValueError(f'stiffness mode {mode!r}, expected one of {CONSTANT_MODES}')
    kp, kr = levels[mode]
    return np.array([kp] * 3 + [kr] * 3)


def covariance_pairs(cov):
    """The off-diagonal entries (..., 6) of position and rotation covariances (..., 2, 3, 3)
    [m^2 x3, rad^2 x3], in :data:`COVARIANCE_PAIRS` order per block."""
    cov = np.asarray(cov, dtype=float)
    return np.concatenate([cov[..., b, i, j][..., None] for b in (0, 1)
                           for i, j in COVARIANCE_PAIRS], axis=-1)


def covariance_blocks(sigma, pairs):
    """Position and rotation covariances (..., 2, 3, 3) from the standard deviations
    (..., >= 6; x, y, z [m], rx, ry, rz [rad]) and the off-diagonal entries (..., 6)
    (:func:`covariance_pairs`); the diagonal is sigma^2."""
    sigma = np.asarray(sigma, dtype=float)[..., :6]
    pairs = np.asarray(pairs, dtype=float)
    if pairs.shape[-1:] != (6,):
        raise ValueError(f'covariance pairs: expected shape (..., 6), got {pairs.shape}')
    cov = np.zeros(sigma.shape[:-1] + (2, 3, 3))
    for b in (0, 1):
        for a in range(3):
            cov[..., b, a, a] = sigma[..., 3 * b + a] ** 2
        for m, (i, j) in enumerate(COVARIANCE_PAIRS):
            cov[..., b, i, j] = cov[..., b, j, i] = pairs[..., 3 * b + m]
    return cov


def stiffness_full(cov, params=None):
    """Stiffness matrices (..., 6, 6) from covariances (..., 2, 3, 3): per block, (27) on
    the standard deviation along each principal axis, ``K = V diag(k) V^T``; no coupling
    between the translational and rotational block. A covariance that smoothing left
    slightly indefinite counts as zero spread along that axis (sigma clipped to >= 0)."""
    params = StiffnessParams() if params is None else params
    cov = np.asarray(cov, dtype=float)
    if cov.shape[-3:] != (2, 3, 3):
        raise ValueError(f'covariance: expected shape (..., 2, 3, 3), got {cov.shape}')
    if not np.all(np.isfinite(cov)):
        raise ValueError('covariance: contains NaN or inf')
    lam, vec = np.linalg.eigh(0.5 * (cov + np.swapaxes(cov, -1, -2)))   # (..., 2, 3)
    sig = np.sqrt(np.clip(lam, 0.0, None))
    k_min, k_max, s_min, s_max = (a.reshape(2, 3) for a in params.per_axis())
    s = np.clip(sig, s_min, s_max)
    k = k_max + (s - s_min) * (k_min - k_max) / (s_max - s_min)          # (27) per axis
    blocks = np.einsum('...ij,...j,...kj->...ik', vec, k, vec)           # (..., 2, 3, 3)
    out = np.zeros(cov.shape[:-3] + (6, 6))
    out[..., :3, :3] = blocks[..., 0, :, :]
    out[..., 3:, 3:] = blocks[..., 1, :, :]
    return out


def diagonal_matrices(k):
    """(..., 6, 6) diagonal matrices of per-axis stiffness (..., 6)."""
    k = np.asarray(k, dtype=float)
    out = np.zeros(k.shape + (6,))
    idx = np.arange(6)
    out[..., idx, idx] = k
    return out


def as_matrix6(k):
    """A stiffness as its (6, 6) matrix [N/m, Nm/rad]: 6 values are its diagonal, 36 the
    matrix row major (the two forms a setpoint or a model carries)."""
    k = np.asarray(k, dtype=float)
    return np.diag(k.ravel()) if k.size == 6 else k.reshape(6, 6)
