"""What a learned model looks like: the shapes RViz or Foxglove draw for it.

:func:`model_shapes` turns a model into plain shape records (no ROS types; the
conversion to ``visualization_msgs/MarkerArray`` is ``lfd_ros.ros.markers``):

* ``mean`` -- the learned mean path (a line);
* ``sigma`` -- the demonstrations' spread: spheres along the mean with diameters 2 sigma
  per base axis (a tube in RViz);
* ``stiffness`` -- the translational stiffness K (3x3 block, base axes) as ellipsoids
  along the path: axes the eigenvectors of K, radii ``ellipsoid_scale / lambda`` (a
  compliant direction is long), :func:`stiffness_ellipsoid`;
* ``force`` -- on contact tasks, the demonstrated force as arrows along the path
  (``force_scale`` m per N), where S selects force control or the force is > 0.5 N;
* ``frame`` -- the identified constraint frames (three axis arrows), when the model has
  them.

:func:`setpoint_shapes` draws one setpoint live (lfd_playback's ``lfd/live_markers``):
the desired pose as three axis arrows, its stiffness ellipsoid, the desired force.

Pure numpy (no rclpy).
"""
from dataclasses import dataclass

import numpy as np

from lfd_ros.core import quaternion as Q

__all__ = ['Shape', 'stiffness_ellipsoid', 'model_shapes', 'setpoint_shapes']

#: colours (r, g, b, a) per namespace
COLORS = {'mean': (0.1, 0.4, 1.0, 1.0), 'sigma': (0.3, 0.6, 1.0, 0.25),
          'stiffness': (1.0, 0.5, 0.0, 0.5), 'force': (0.9, 0.1, 0.1, 1.0),
          'frame': (0.2, 0.8, 0.2, 1.0), 'desired_stiffness': (1.0, 0.5, 0.0, 0.35),
          'desired_force': (0.9, 0.1, 0.1, 1.0)}
#: the desired pose's axis arrows: x red, y green, z blue
AXIS_COLORS = ((1.0, 0.0, 0.0, 1.0), (0.0, 0.8, 0.0, 1.0), (0.0, 0.2, 1.0, 1.0))


@dataclass
class Shape:
    ns: str
    id: int
    kind: str                      # 'line', 'sphere' (an ellipsoid), 'arrow'
    position: np.ndarray = None    # centre [m] (sphere) or arrow tail
    quaternion: np.ndarray = None  # (w, x, y, z) of the sphere's axes
    size: np.ndarray = None        # sphere: its three diameters [m]; line: width;
    #                                arrow: (shaft diameter, head diameter, head length)
    points: np.ndarray = None      # line: (n, 3); arrow: (2, 3) tail and tip
    color: tuple = (1.0, 1.0, 1.0, 1.0)


def stiffness_ellipsoid(k3, scale=5.0, r_min=0.002, r_max=0.1):
    """(quaternion (w, x, y, z), radii (3,) [m]) of the ellipsoid of a symmetric 3x3
    stiffness ``k3`` [N/m]: its axes are K's eigenvectors (columns of the rotation,
    right-handed), radius i = ``scale`` [N] / lambda_i, clipped to [r_min, r_max]."""
    k3 = np.asarray(k3, dtype=float)
    lam, vec = np.linalg.eigh(0.5 * (k3 + k3.T))
    if np.linalg.det(vec) < 0.0:
        vec[:, 2] = -vec[:, 2]
    radii = np.clip(scale / np.maximum(lam, 1e-9), r_min, r_max)
    return Q.quat_from_matrix(vec), radii


def model_shapes(model, every=0.25, ellipsoid_scale=5.0, force_scale=0.01):
    """Shapes of ``model`` (an ``LfDModel``), one along-path item every ``every`` s of
    the mean's time."""
    mean = model.mean
    t, pos = mean.t, mean.position
    step = max(1, int(round(every / max(float(np.median(np.diff(t))), 1e-9)))) \
        if len(t) > 1 else 1
    idx = np.arange(0, len(t), step)
    shapes = [Shape('mean', 0, 'line', points=pos.copy(), size=np.array([0.003]),
                    color=COLORS['mean'])]
    if model.sigma is not None:
        sig = np.clip(model.sigma[:, :3], 1e-4, None)
        shapes += [Shape('sigma', i, 'sphere', pos[k].copy(), np.array([1.0, 0, 0, 0]),
                         2.0 * sig[k], color=COLORS['sigma']) for i, k in enumerate(idx)]
    k6 = model.stiffness_matrices(model.sigma, 'K_var', model.covariance)
    if len(k6) == 1:
        k6 = np.repeat(k6, len(t), axis=0)
    for i, k in enumerate(idx):
        q, r = stiffness_ellipsoid(k6[k, :3, :3], ellipsoid_scale)
        shapes.append(Shape('stiffness', i, 'sphere', pos[k].copy(), q, 2.0 * r,
                            color=COLORS['stiffness']))
    f = mean.wrench[:, :3]
    pressing = np.any(np.asarray(model.selection)[:3] > 0) or np.abs(f).max() > 0.5
    if pressing:
        for i, k in enumerate(idx):
            tip = pos[k] + force_scale * f[k]
            shapes.append(Shape('force', i, 'arrow', size=np.array([0.004, 0.008, 0.01]),
                                points=np.array([pos[k], tip]), color=COLORS['force']))
    frames = model.constraint_frames()
    if frames is not None:
        for i, k in enumerate(idx[::2]):
            rot = Q.matrix_from_quat(frames.quaternion[k])
            for a in range(3):
                shapes.append(Shape('frame', 3 * i + a, 'arrow',
                                    size=np.array([0.003, 0.006, 0.008]),
                                    points=np.array([pos[k], pos[k] + 0.04 * rot[:, a]]),
                                    color=COLORS['frame']))
    return shapes


def setpoint_shapes(position, quaternion, k3, force, ellipsoid_scale=5.0, force_scale=0.01,
                    axis_length=0.06):
    """Shapes of one setpoint: position [m] and quaternion (w, x, y, z) as three axis
    arrows of ``axis_length`` [m] (ns ``desired``, ids 0-2), the 3x3 translational
    stiffness ``k3`` [N/m] as its ellipsoid (``desired_stiffness``), the force [N] as an
    arrow of ``force_scale`` m per N from the position (``desired_force``; zero length
    when no force is desired). The same ids every time: each publication replaces the
    last one's markers."""
    p = np.asarray(position, dtype=float)
    rot = Q.matrix_from_quat(np.asarray(quaternion, dtype=float))
    shapes = [Shape('desired', a, 'arrow', size=np.array([0.004, 0.008, 0.01]),
                    points=np.array([p, p + axis_length * rot[:, a]]), color=AXIS_COLORS[a])
              for a in range(3)]
    q, r = stiffness_ellipsoid(k3, ellipsoid_scale)
    shapes.append(Shape('desired_stiffness', 0, 'sphere', p.copy(), q, 2.0 * r,
                        color=COLORS['desired_stiffness']))
    f = np.asarray(force, dtype=float).reshape(3)
    shapes.append(Shape('desired_force', 0, 'arrow', size=np.array([0.004, 0.008, 0.01]),
                        points=np.array([p, p + force_scale * f]),
                        color=COLORS['desired_force']))
    return shapes
