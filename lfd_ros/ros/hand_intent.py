"""The person's hand's intent as lfd_sim takes it: one writer for every hand.

lfd_sim's hand (``sim_bridge.sim.hand``) is a spring-damper above the F/T sensor driven by
a stamped stream: ``hand/pose`` (PoseStamped, the target), ``hand/twist`` (TwistStamped,
the target's velocity), ``hand/press`` (WrenchStamped, the pressing force) and
``hand/engaged`` (std_msgs/Bool, latched). The scripted teacher (lfd_demonstrator), the
teleop (lfd_teleop) and the mouse drag (lfd_view) all write it through
:class:`HandIntentWriter`, so there is one stream format and one rule for its stamps.
"""
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from std_msgs.msg import Bool

from lfd_ros.ros import qos
from lfd_ros.ros.conversions import fill_pose_msg

__all__ = ['HandIntentWriter']

_NS = 1_000_000_000


class HandIntentWriter:
    """Publishers of the hand's intent on ``node`` (relative names) with their messages
    prefilled (``frame_id``). :meth:`send` drops a sample not newer than the last one
    sent since the hand was engaged: the sim renders the intent by stamp."""

    def __init__(self, node, frame_id='base'):
        self.pub_pose = node.create_publisher(PoseStamped, 'hand/pose', qos.SETPOINT)
        self.pub_twist = node.create_publisher(TwistStamped, 'hand/twist', qos.SETPOINT)
        self.pub_press = node.create_publisher(WrenchStamped, 'hand/press', qos.SETPOINT)
        self.pub_engaged = node.create_publisher(Bool, 'hand/engaged', qos.LATCHED)
        self._pose, self._twist, self._press = PoseStamped(), TwistStamped(), WrenchStamped()
        for m in (self._pose, self._twist, self._press):
            m.header.frame_id = frame_id
        self.engaged = None          # what hand/engaged last said (None: nothing yet)
        self.sent_ns = -1            # stamp of the newest sample sent [ns]

    def matched(self):
        """Whether every one of the four streams has a subscriber (lfd_sim is there)."""
        return all(p.get_subscription_count() > 0 for p in
                   (self.pub_pose, self.pub_twist, self.pub_press, self.pub_engaged))

    def engage(self, on, always=False):
        """Publish ``hand/engaged`` when it changes (or ``always``); engaging starts a new
        stream (any stamp is newer than none). Returns whether it was published."""
        on = bool(on)
        if on == self.engaged and not always:
            return False
        if on and on != self.engaged:
            self.sent_ns = -1
        self.engaged = on
        self.pub_engaged.publish(Bool(data=on))
        return True

    def send(self, t_ns, position, quaternion, twist=None, force=None):
        """One intent sample stamped ``t_ns`` [ns]: target ``position`` [m] and
        ``quaternion`` (w, x, y, z), ``twist`` (6,) [m/s, rad/s] (None: zero) and the
        pressing ``force`` (3,) [N] (None: zero, guiding). Returns False (nothing sent)
        when ``t_ns`` is not newer than the last sample."""
        if t_ns <= self.sent_ns:
            return False
        self.sent_ns = t_ns
        sec, nsec = divmod(int(t_ns), _NS)
        tw, pr, po = self._twist, self._press, self._pose
        for m in (tw, pr, po):
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        lin, ang = tw.twist.linear, tw.twist.angular
        if twist is None:
            lin.x = lin.y = lin.z = ang.x = ang.y = ang.z = 0.0
        else:
            lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = (float(v) for v in twist)
        f = pr.wrench.force
        if force is None:
            f.x = f.y = f.z = 0.0
        else:
            f.x, f.y, f.z = (float(v) for v in force)
        fill_pose_msg(po, position, quaternion)
        # twist and press before the pose, the order the scripted teacher's bags were
        # recorded with (the sim waits for all three stamps either way)
        self.pub_twist.publish(tw)
        self.pub_press.publish(pr)
        self.pub_pose.publish(po)
        return True
