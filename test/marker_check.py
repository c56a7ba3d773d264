"""An independent check of a stiffness-ellipsoid marker against K (shared by the marker
tests of the learner, the playback and lfd_ros.core.visual)."""
import numpy as np

from lfd_ros.core import quaternion as Q


def ellipsoid_checked_axes(marker, k3, scale=5.0, r_min=0.002, r_max=0.1):
    """Assert the SPHERE ``marker`` is K's ellipsoid: K a_i = (scale / r_i) a_i for each
    of its axes a_i whose radius r_i is not clipped (to 1e-9), and the radii are
    scale / eig(K) clipped to [r_min, r_max]; returns how many axes were unclipped."""
    o = marker.pose.orientation
    axes = Q.matrix_from_quat(np.array([o.w, o.x, o.y, o.z]))
    radii = np.array([marker.scale.x, marker.scale.y, marker.scale.z]) / 2.0
    k3 = np.asarray(k3, dtype=float)
    checked = 0
    for i in range(3):
        if r_min < radii[i] < r_max:
            np.testing.assert_allclose(k3 @ axes[:, i], scale / radii[i] * axes[:, i],
                                       atol=1e-9)
            checked += 1
    lam = np.linalg.eigvalsh(0.5 * (k3 + k3.T))
    np.testing.assert_allclose(np.sort(np.clip(scale / lam, r_min, r_max)), np.sort(radii),
                               atol=1e-12)
    return checked
