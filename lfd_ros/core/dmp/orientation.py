"""The quaternion error of the orientation DMP (16) and its inverse, shared by the fit and
rollout (:mod:`lfd_ros.core.dmp.pose`) and the online stepper
(:mod:`lfd_ros.core.dmp.stepper`)."""
import numpy as np

from lfd_ros.core import quaternion as quat

__all__ = ['quaternion_error', 'quaternion_from_error']


def quaternion_error(q_goal, q):
    """Quaternion error (16) ``e_q = 2 log(q_g * conj(q))`` [rad], ``(..., 3)``.

    No shortest-arc flip: ``|e_q|`` lies in ``[0, 2 pi]`` and the sign of the quaternions
    matters (3.4.3).
    """
    return 2.0 * quat.log(quat.multiply(q_goal, quat.conjugate(q)))


def quaternion_from_error(e_q, q_goal):
    """Inverse of (16): ``q = exp(-e_q / 2) * q_g`` (the printed (19) lacks the minus)."""
    return quat.multiply(quat.exp(-0.5 * np.asarray(e_q, dtype=float)), q_goal)
