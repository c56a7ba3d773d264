"""Argument checks shared by the pure code, the task registry and the nodes' parameters:
one helper each, one argument order (``what``, ``value``, then what is expected)."""
import numpy as np

from lfd_ros.core import quaternion as quat

__all__ = ['finite_array', 'unit_quaternions']


def finite_array(what, value, shape):
    """``value`` as a float ndarray of ``shape`` (an int ``n``: ``(n,)``) with finite entries.

    ValueError naming ``what`` otherwise: for a vector ``"<what>: expected n finite
    numbers, got <value>"``; for other shapes ``"<what>: expected shape ..., got ..."`` or
    ``"<what>: contains NaN or inf"``.
    """
    shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
    vector_msg = f'{what}: expected {shape[0]} finite numbers, got {value!r}' \
        if len(shape) == 1 else None
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(vector_msg or f'{what}: expected numbers of shape {shape}, '
                         f'got {value!r}') from None
    if a.shape != shape:
        raise ValueError(vector_msg or f'{what}: expected shape {shape}, got {a.shape}')
    if not np.all(np.isfinite(a)):
        raise ValueError(vector_msg or f'{what}: contains NaN or inf')
    return a


def unit_quaternions(what, value, shape, atol=1e-6):
    """``value`` as unit quaternions (w, x, y, z) of ``shape`` (last axis 4), normalised;
    ValueError naming ``what`` if not finite, of another shape, or not of unit norm
    within ``atol``."""
    q = finite_array(what, value, shape)
    bad = ~quat.check_unit(q, atol=atol)
    if np.any(bad):
        n = np.linalg.norm(q, axis=-1)
        first = np.ravel(n)[np.ravel(bad)][0]
        raise ValueError(f'{what}: not a unit quaternion (norm {first:.6g}); normalise it first')
    return quat.normalize(q)
