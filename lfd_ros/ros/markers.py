"""``visualization_msgs/MarkerArray`` of the shapes of :mod:`lfd_ros.core.visual`, and a
path as ``nav_msgs/Path``."""
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from rclpy.duration import Duration
from visualization_msgs.msg import Marker, MarkerArray

from lfd_ros.ros.conversions import fill_pose_msg

__all__ = ['marker_array', 'path_msg']

_KINDS = {'line': Marker.LINE_STRIP, 'sphere': Marker.SPHERE, 'arrow': Marker.ARROW}


def marker_array(shapes, frame_id, stamp, clear=True):
    """A MarkerArray (frame ``frame_id``, header ``stamp``): with ``clear`` first a
    DELETEALL, so a new model's markers replace the old ones, then one marker per shape."""
    out = MarkerArray()
    if clear:
        m = Marker()
        m.action = Marker.DELETEALL
        out.markers.append(m)
    for s in shapes:
        m = Marker()
        m.header.frame_id = frame_id
        m.header.stamp = stamp
        m.ns, m.id, m.type, m.action = s.ns, int(s.id), _KINDS[s.kind], Marker.ADD
        m.pose.orientation.w = 1.0
        if s.kind == 'sphere':
            fill_pose_msg(m.pose, s.position, s.quaternion)
            m.scale.x, m.scale.y, m.scale.z = (float(v) for v in s.size)
        elif s.kind == 'line':
            m.scale.x = float(s.size[0])
        else:
            m.scale.x, m.scale.y, m.scale.z = (float(v) for v in s.size)
        if s.points is not None:
            m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in s.points]
        m.color.r, m.color.g, m.color.b, m.color.a = (float(v) for v in s.color)
        out.markers.append(m)
    return out


def path_msg(t, position, quaternion, frame_id, stamp):
    """nav_msgs/Path of poses at times ``t`` (n,) [s] from ``stamp`` (rclpy.time.Time),
    ``position`` (n, 3) [m], ``quaternion`` (n, 4) (w, x, y, z); pose i stamped
    ``stamp + t_i``."""
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp.to_msg()
    for ti, p, q in zip(t, position, quaternion):
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ps.header.stamp = (stamp + Duration(nanoseconds=int(round(ti * 1e9)))).to_msg()
        fill_pose_msg(ps, p, q)
        msg.poses.append(ps)
    return msg
