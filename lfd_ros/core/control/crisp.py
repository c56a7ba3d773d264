"""lfd_ros setpoints in the form crisp_controllers' CartesianController reads (pure numpy).

crisp_controllers (utiasDSL/crisp_controllers, ``src/cartesian_controller.cpp``) computes,
at 1 kHz, ``tau = J^T (K e - D J dq) + J^T w + ...`` with J the frame Jacobian of its
``end_effector_frame`` in ``LOCAL_WORLD_ALIGNED`` (base axes at the end-effector point;
``use_local_jacobian: false``, its default) or ``LOCAL`` (end-effector axes,
``use_local_jacobian: true``), from three latched topics: ``target_pose``,
``target_wrench`` (the wrench "to be applied by the robot") and ``target_stiffness`` (6
diagonal or 36 row-major values; a 36-value K that is not symmetric to 1e-6 is ignored,
the entries are clamped one by one: diagonal to [0, 900] N/m, [0, 60] Nm/rad, the
translation-rotation cross terms to +-500). docs/crisp.md gives the mapping in full.

What this module does to an lfd_ros setpoint (pose of the TCP in ``base``; the wrench the
tool exerts on the environment at the TCP, base axes; diagonal K in base axes; the task's
selection S, 1 = force-controlled axis):

* wrench: the same sign convention as crisp's target_wrench (both are the wrench the
  robot exerts on the environment; lfd_ros README "Conventions", law.py's ``J^T S F_f``)
  and the same frame when crisp's ``end_effector_frame`` is lfd_ros's TCP: no sign flip.
  Only its force-controlled components are kept (``S w``: lfd_controller applies only
  those, crisp would apply all six), and with ``frame='end_effector'`` force and torque
  are rotated into the end-effector axes.
* stiffness: crisp has no selection matrix, its wrench is a feed-forward *added* to the
  impedance; so, as lfd_controller's ``(I - S) F_imp``, the force-controlled axes get no
  spring (or ``force_axis_stiffness``): ``K' = (I - S) K (I - S) + k_f S``. Rotated into
  the end-effector axes if asked (``R^T K R`` per block: a full 6x6), then clamped by
  :func:`clamp_stiffness` to crisp's limits, so that crisp's entry-wise clamp changes
  nothing and the K it uses is the symmetric positive semi-definite one sent.
"""
import numpy as np

from lfd_ros.core.stiffness import as_matrix6

__all__ = ['CRISP_MAX_TRANSLATIONAL', 'CRISP_MAX_ROTATIONAL', 'CRISP_MAX_CROSS',
           'clamp_stiffness', 'crisp_stiffness', 'crisp_wrench']

#: crisp_controllers' defaults of ``variable_max_stiffness.{translational, rotational,
#: cross}`` [N/m], [Nm/rad], [N/rad]
CRISP_MAX_TRANSLATIONAL = 900.0
CRISP_MAX_ROTATIONAL = 60.0
CRISP_MAX_CROSS = 500.0


def _eig_clamp_factor(block, high):
    """``T`` (symmetric, 3x3) with ``T A T`` = A with its eigenvalues clamped to [0, high]
    (same eigenvectors), and the clamped block itself."""
    lam, v = np.linalg.eigh(block)
    lam = np.maximum(lam, 0.0)
    lam_c = np.minimum(lam, high)
    with np.errstate(divide='ignore', invalid='ignore'):
        f = np.where(lam > 0.0, np.sqrt(lam_c / np.where(lam > 0.0, lam, 1.0)), 0.0)
    return (v * f) @ v.T, (v * lam_c) @ v.T


def clamp_stiffness(k, max_translational=CRISP_MAX_TRANSLATIONAL,
                    max_rotational=CRISP_MAX_ROTATIONAL, max_cross=CRISP_MAX_CROSS):
    """A 6x6 stiffness clamped to crisp's limits, symmetric positive semi-definite.

    1. symmetrised, projected onto the PSD cone (negative eigenvalues set to 0);
    2. each 3x3 diagonal block (translation, rotation) gets its eigenvalues clamped to
       ``[0, max]``, eigenvectors kept, by the congruence ``K' = T K T`` with
       ``T = blkdiag(T_t, T_r)``, ``T_b = V_b diag(sqrt(lam_clamped / lam)) V_b^T``:
       a congruence keeps K' PSD, and the cross block is scaled consistently. For a
       diagonal K this is crisp's per-entry clamp exactly; for a rotated one it is the
       same clamp in any axes (an entry-wise clamp is not: it depends on the frame and can
       make K indefinite);
    3. if a cross entry is still above ``max_cross`` (PSD bounds it by
       ``sqrt(K_ii K_jj) <= sqrt(max_translational max_rotational)``, 232 with crisp's
       defaults, so only for a lower ``max_cross``), the cross blocks are scaled down:
       a convex combination of K' and its block diagonal, PSD again.

    Every diagonal entry of the result is then within [0, max] (a diagonal entry is a
    convex combination of the block's eigenvalues) and every block entry within +-max;
    a final clip removes what rounding leaves above a limit (1e-15 relative).

    Parameters
    ----------
    k : array-like, (6, 6) or (36,) or (6,)
        [N/m, N/rad, Nm/rad]; 6 values are a diagonal.
    max_translational, max_rotational, max_cross : float

    Returns
    -------
    ndarray (6, 6), exactly symmetric.
    """
    k = np.asarray(k, dtype=float)
    k = as_matrix6(k)
    if not np.all(np.isfinite(k)):
        raise ValueError('stiffness: non-finite value')
    k = 0.5 * (k + k.T)
    lam, v = np.linalg.eigh(k)
    k = (v * np.maximum(lam, 0.0)) @ v.T
    t_t, a = _eig_clamp_factor(k[:3, :3], max_translational)
    t_r, b = _eig_clamp_factor(k[3:, 3:], max_rotational)
    c = t_t @ k[:3, 3:] @ t_r
    peak = float(np.max(np.abs(c)))
    if peak > max_cross:
        c *= max_cross / peak
    out = np.block([[a, c], [c.T, b]])
    out = 0.5 * (out + out.T)
    # rounding can leave an entry 1e-15 above its limit: crisp would clamp it (and warn)
    lim = np.block([[np.full((3, 3), max_translational), np.full((3, 3), max_cross)],
                    [np.full((3, 3), max_cross), np.full((3, 3), max_rotational)]])
    out = np.clip(out, -lim, lim)
    np.fill_diagonal(out, np.maximum(np.diag(out), 0.0))
    return out


def crisp_stiffness(k, selection, rotation=None, force_axis_stiffness=0.0,
                    max_translational=CRISP_MAX_TRANSLATIONAL,
                    max_rotational=CRISP_MAX_ROTATIONAL, max_cross=CRISP_MAX_CROSS):
    """lfd_ros's stiffness setpoint as crisp's target_stiffness (see the module docstring).

    Parameters
    ----------
    k : array-like (6,) diagonal or (6, 6), base axes
    selection : array-like (6,)
        S flags, 1 = force-controlled (base axes).
    rotation : (3, 3) or None
        Base-from-end-effector rotation (``quaternion.matrix_from_quat`` of the desired
        orientation): K is expressed in the end-effector axes
        (crisp's ``use_local_jacobian: true``); None = base axes.
    force_axis_stiffness : float
        Spring kept on the force-controlled axes [N/m or Nm/rad] (0: none, as lfd_controller).

    Returns
    -------
    ndarray (6, 6), symmetric PSD within the limits.
    """
    k = np.asarray(k, dtype=float)
    k = as_matrix6(k)
    s = np.asarray(selection, dtype=float).ravel()
    if s.size != 6:
        raise ValueError(f'selection: {s.size} values, expected 6')
    p = 1.0 - s
    k = p[:, None] * k * p[None, :] + np.diag(float(force_axis_stiffness) * s)
    if rotation is not None:
        r6 = np.zeros((6, 6))
        r6[:3, :3] = r6[3:, 3:] = np.asarray(rotation, dtype=float)
        k = r6.T @ k @ r6
    return clamp_stiffness(k, max_translational, max_rotational, max_cross)


def crisp_wrench(wrench, selection, rotation=None):
    """lfd_ros's desired wrench as crisp's target_wrench: ``S w`` (the force-controlled
    components; same sign), in base axes, or in the end-effector axes with ``rotation``
    (base-from-end-effector, (3, 3)). [N, Nm], (6,)."""
    w = np.asarray(wrench, dtype=float).ravel() * np.asarray(selection, dtype=float).ravel()
    if rotation is not None:
        r = np.asarray(rotation, dtype=float)
        w = np.concatenate([r.T @ w[:3], r.T @ w[3:]])
    return w
