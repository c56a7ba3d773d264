"""Task-frame generalisation: a reproduction mapped onto a surface that has moved or
tilted since the demonstrations (thesis 6: "the trajectories should be expressed in a
frame aligned with the new geometry of the constraints").

The demonstrated surface has pose ``T_d`` (base from surface), the new one ``T_n``; the
rigid map ``T = T_n T_d^-1`` carries everything learned relative to the surface: the
DMP runs in the demonstration's coordinates (its start, e.g. the arm's current pose, and
any new goal go in through ``T^-1``) and every setpoint comes out through ``T``: pose,
wrench (force and torque rotated by ``R``), stiffness ``K' = R6 K R6^T`` with ``R6 =
blockdiag(R, R)``, and the frame S acts in (``R`` times the demonstrated one).

``T_d`` defaults to what the demonstrations themselves say
(:func:`demonstrated_surface_pose`): the identified constraint frame averaged over the
contact, at the centroid of the contact positions. A vision system that measured the
board in both sessions gives both poses instead. Pure numpy.
"""
import numpy as np

from lfd_ros.core import quaternion as Q
from lfd_ros.core.stiffness import as_matrix6

__all__ = ['TaskFrameMap', 'demonstrated_surface_pose']


def demonstrated_surface_pose(model):
    """(position (3,) [m], quaternion (4,) wxyz) of the demonstrated surface: the mean
    identified constraint frame over the contact samples of the mean demonstration, at
    their centroid; ValueError if the model has no constraint frame."""
    frames = model.constraint_frames()
    if frames is None or not frames.in_contact.any():
        raise ValueError('the model has no identified constraint frame (learned from '
                         'demonstrations without contact, or constraint.identify false): '
                         'give the demonstrated surface pose explicitly')
    c = frames.in_contact
    q = Q.markley_mean(frames.quaternion[c], weights=frames.confidence[c])
    return model.mean.position[c].mean(axis=0), Q.normalize(q)


class TaskFrameMap:
    """``T = T_new T_demo^-1`` (see the module docstring); poses are (position (3,) [m],
    quaternion (4,) wxyz) in base."""

    def __init__(self, demo_pose, new_pose):
        pd, qd = (np.asarray(v, dtype=float) for v in demo_pose)
        pn, qn = (np.asarray(v, dtype=float) for v in new_pose)
        self.quaternion = Q.normalize(Q.multiply(Q.normalize(qn),
                                                 Q.conjugate(Q.normalize(qd))))
        self.rotation = Q.matrix_from_quat(self.quaternion)
        self.translation = pn - self.rotation @ pd
        r6 = np.zeros((6, 6))
        r6[:3, :3] = r6[3:, 3:] = self.rotation
        self._r6 = r6
        #: the map changes nothing (no new surface pose): the setpoints pass unchanged
        self.is_identity = bool(np.allclose(self.rotation, np.eye(3), atol=1e-12)
                                and np.allclose(self.translation, 0.0, atol=1e-12))

    @classmethod
    def identity(cls):
        return cls((np.zeros(3), Q.IDENTITY), (np.zeros(3), Q.IDENTITY))

    @property
    def angle(self):
        """Rotation angle of the map [rad]."""
        return float(Q.rotation_angle(self.quaternion, Q.IDENTITY))

    def pose(self, position, quaternion):
        """A demonstration-coordinates pose in the new surface's place."""
        return (self.rotation @ np.asarray(position, dtype=float) + self.translation,
                Q.multiply(self.quaternion, quaternion))

    def inverse_pose(self, position, quaternion):
        """A base pose (e.g. the arm's) in the demonstration's coordinates."""
        p = self.rotation.T @ (np.asarray(position, dtype=float) - self.translation)
        return p, Q.multiply(Q.conjugate(self.quaternion), quaternion)

    def wrench(self, wrench):
        """Force and torque (6,) rotated with the surface."""
        return self._r6 @ np.asarray(wrench, dtype=float)

    def stiffness(self, k):
        """``R6 K R6^T`` (6, 6) of a stiffness (6,) diagonal or (6, 6)."""
        k = as_matrix6(k)
        return self._r6 @ k @ self._r6.T

    def frame(self, quaternion=None):
        """The frame S acts in: ``R`` times the demonstrated one (None: the base axes)."""
        return self.quaternion.copy() if quaternion is None else \
            Q.multiply(self.quaternion, quaternion)
