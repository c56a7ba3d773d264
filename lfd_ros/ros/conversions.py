"""Message <-> numpy at the ROS boundary (the only place quaternions become x, y, z, w).

Every reader validates and raises ``ValueError`` naming the field, so a node can log
and drop a malformed message instead of dying on it. Writers fill preallocated
messages in place (no allocation in 1 kHz loops). Node parameters:
:mod:`lfd_ros.ros.parameters`; the node main: :mod:`lfd_ros.ros.node`.
"""
import math

import numpy as np

__all__ = ['pose_from_msg', 'fill_pose_msg', 'wrench_from_msg', 'fill_wrench_msg',
           'stamp_to_sec', 'fill_stamp', 'float_array_from_msg',
           'stamp_to_ns', 'pose_from_ros_list', 'quaternion_from_msg',
           'quaternion_from_ros_list', 'LatestPose']


def stamp_to_sec(stamp):
    """builtin_interfaces/Time -> seconds (float)."""
    return stamp.sec + 1e-9 * stamp.nanosec


def fill_stamp(stamp, t_sec):
    """Write ``t_sec`` [s] into a builtin_interfaces/Time in place."""
    sec = math.floor(t_sec)
    stamp.sec = int(sec)
    stamp.nanosec = min(int(round((t_sec - sec) * 1e9)), 999_999_999)
    return stamp


def pose_from_msg(msg, normalize_tol=1e-3):
    """geometry_msgs/PoseStamped or Pose -> (position (3,) [m], quaternion (4,) wxyz).

    Raises ValueError on a non-finite field or a zero quaternion; a quaternion whose
    norm is off by more than ``normalize_tol`` is rejected too (a sender bug), smaller
    deviations are renormalised.
    """
    pose = getattr(msg, 'pose', msg)
    p, o = pose.position, pose.orientation
    pos = np.array([p.x, p.y, p.z])
    quat = np.array([o.w, o.x, o.y, o.z])
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
        raise ValueError('pose: non-finite position or orientation')
    return pos, _unit_quaternion(quat, 'pose.orientation', normalize_tol)


def pose_from_values(values, normalize_tol=1e-3):
    """(px, py, pz, qx, qy, qz, qw) as on the wire (:func:`lfd_ros.ros.cdr.read_pose_stamped`)
    -> (position (3,) [m], quaternion (4,) wxyz), checked as :func:`pose_from_msg`."""
    pos = np.array(values[:3], dtype=float)
    quat = np.array((values[6], values[3], values[4], values[5]), dtype=float)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
        raise ValueError('pose: non-finite position or orientation')
    return pos, _unit_quaternion(quat, 'pose.orientation', normalize_tol)


def wrench_from_values(values):
    """(fx, fy, fz, tx, ty, tz) -> (6,) [N, Nm], checked as :func:`wrench_from_msg`."""
    out = np.array(values, dtype=float)
    if out.shape != (6,) or not np.all(np.isfinite(out)):
        raise ValueError('wrench: non-finite value')
    return out


def _unit_quaternion(quat, what, normalize_tol):
    """A finite (w, x, y, z) quaternion of a message, normalised; ValueError naming
    ``what`` if it is zero or its norm is off by more than ``normalize_tol``."""
    n = float(np.linalg.norm(quat))
    if n < 1e-9:
        raise ValueError(f'{what}: zero quaternion')
    if abs(n - 1.0) > normalize_tol:
        raise ValueError(f'{what}: quaternion norm {n:.4f}, expected 1')
    return quat / n


def _finite_values(values, size, what, layout):
    """A parameter's list of numbers as an array; ValueError naming ``what`` unless it
    holds ``size`` finite values (``layout`` names them)."""
    vals = np.asarray(list(values), dtype=float)
    if vals.size != size:
        raise ValueError(f'{what}: {vals.size} values, expected {size} ({layout})')
    if not np.all(np.isfinite(vals)):
        raise ValueError(f'{what}: non-finite value')
    return vals


def quaternion_from_msg(msg, normalize_tol=1e-3):
    """geometry_msgs/QuaternionStamped or Quaternion -> (4,) quaternion (w, x, y, z).

    Raises ValueError on a non-finite or zero quaternion, or one whose norm is off by
    more than ``normalize_tol`` (a sender bug); smaller deviations are renormalised.
    """
    o = getattr(msg, 'quaternion', msg)
    quat = np.array([o.w, o.x, o.y, o.z])
    if not np.all(np.isfinite(quat)):
        raise ValueError('quaternion: non-finite value')
    return _unit_quaternion(quat, 'quaternion', normalize_tol)


def quaternion_from_ros_list(values, what='quaternion', warn=None):
    """4 numbers ``qx, qy, qz, qw`` (ROS order) -> (4,) quaternion (w, x, y, z).

    Raises ValueError naming ``what`` for a wrong length, a non-finite value or a zero
    quaternion; a non-unit one is normalised (a parameter typed by hand), and
    ``warn(message)`` is told so if given.
    """
    vals = _finite_values(values, 4, what, 'qx,qy,qz,qw')
    quat = np.array([vals[3], vals[0], vals[1], vals[2]])
    n = float(np.linalg.norm(quat))
    if n < 1e-9:
        raise ValueError(f'{what}: zero quaternion names no rotation')
    if warn is not None and abs(n - 1.0) > 1e-6:
        warn(f'{what}: quaternion norm {n:.6f}, normalised')
    return quat / n


def fill_pose_msg(msg, position, quat_wxyz):
    """Write position [m] and (w, x, y, z) quaternion into a Pose(Stamped) in place."""
    pose = getattr(msg, 'pose', msg)
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    o = pose.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in quat_wxyz)
    return msg


def wrench_from_msg(msg):
    """geometry_msgs/WrenchStamped or Wrench -> (6,) [fx, fy, fz N, tx, ty, tz Nm]."""
    w = getattr(msg, 'wrench', msg)
    out = np.array([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z])
    if not np.all(np.isfinite(out)):
        raise ValueError('wrench: non-finite value')
    return out


def fill_wrench_msg(msg, wrench):
    """Write a (6,) wrench [N, Nm] into a Wrench(Stamped) in place."""
    w = getattr(msg, 'wrench', msg)
    w.force.x, w.force.y, w.force.z = float(wrench[0]), float(wrench[1]), float(wrench[2])
    w.torque.x, w.torque.y, w.torque.z = float(wrench[3]), float(wrench[4]), float(wrench[5])
    return msg


def float_array_from_msg(msg, sizes, field='data'):
    """std_msgs/Float64MultiArray -> ndarray, checking len(data) is one of ``sizes``."""
    data = np.asarray(getattr(msg, field), dtype=float)
    if data.size not in sizes:
        raise ValueError(f'{field}: {data.size} values, expected {" or ".join(map(str, sizes))}')
    if not np.all(np.isfinite(data)):
        raise ValueError(f'{field}: non-finite value')
    return data


def stamp_to_ns(stamp):
    """builtin_interfaces/Time -> integer nanoseconds (exact, no float rounding)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def pose_from_ros_list(values, what='pose', warn=None):
    """7 numbers ``x, y, z, qx, qy, qz, qw`` (ROS order) -> (position (3,), quaternion wxyz (4,)).

    Raises ValueError naming ``what`` for a wrong length, a non-finite value or a zero
    quaternion; a non-unit quaternion is normalised (a parameter typed by hand), and
    ``warn(message)`` is told so if given.
    """
    vals = _finite_values(values, 7, what, 'x,y,z,qx,qy,qz,qw')
    return vals[:3].copy(), quaternion_from_ros_list(vals[3:], what, warn)


class LatestPose:
    """The newest valid pose of a serialized ``PoseStamped`` stream (the 1 kHz
    ``franka/ee_pose`` a node keeps only the newest of): call it with the message bytes
    (a ``raw=True`` subscription); it returns whether the message was valid. A malformed
    one is dropped, counted (``n_bad``) and warned about through ``logger`` at most once
    a second. Fields: ``position`` [m], ``quaternion`` (w, x, y, z), ``stamp_ns``,
    ``rx_monotonic`` (when it arrived [s]); None before the first."""

    def __init__(self, topic, logger):
        self.topic, self.logger = topic, logger
        self.position = self.quaternion = self.stamp_ns = self.rx_monotonic = None
        self.n_bad = 0

    def __call__(self, data):
        import time
        from lfd_ros.ros.cdr import read_pose_stamped
        try:
            sec, nsec, _, values = read_pose_stamped(data)
            pos, quat = pose_from_values(values)
        except (ValueError, TypeError) as exc:
            self.n_bad += 1
            self.logger.warning(f'{self.topic}: malformed message dropped ({exc}); '
                                f'{self.n_bad} so far', throttle_duration_sec=1.0)
            return False
        self.position, self.quaternion = pos, quat
        self.stamp_ns = sec * 1_000_000_000 + nsec
        self.rx_monotonic = time.monotonic()
        return True
