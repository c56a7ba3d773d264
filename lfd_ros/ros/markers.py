"""``visualization_msgs/MarkerArray`` of the shapes of :mod:`lfd_ros.core.visual`."""
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from lfd_ros.ros.conversions import fill_pose_msg

__all__ = ['marker_array']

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
