"""lfd_teleop: teleoperate the simulated person's hand with twists from any ROS device.

    lfd_sim --ros-args -p teach_mode:=true &
    lfd_teleop &
    # then twists: ros2 run teleop_twist_keyboard teleop_twist_keyboard (cmd_vel, Twist),
    # spacenav (remap cmd_vel:=spacenav/twist), lfd_teleop_keyboard, TwistStamped on
    # teleop/twist in frame base or tcp, or a gamepad: ros2 run joy joy_node (joy)

Twists move a virtual hand: :class:`lfd_ros.core.teleop.TwistHand` integrates them into a
target pose (speeds scaled down to ``max_linear`` / ``max_angular``, refused above
``reject_linear`` / ``reject_angular`` or when not finite, a leash of ``max_lead`` /
``max_lead_rot`` to the measured TCP), and this node streams that target as the hand's
intent to lfd_sim at ``rate`` -- ``hand/pose``, ``hand/twist``, ``hand/press`` (zero: the
hand guides, it does not press) and ``hand/engaged`` (latched) -- the same input the
scripted teacher drives, so the hand's spring-damper acts above the F/T sensor and the
sensor measures only the tool's contact. The deadman: no twist for ``deadman`` s and
the hand lets go (``hand/engaged`` false); the next twist grips at the measured pose.

Inputs: ``teleop/twist`` (geometry_msgs/TwistStamped; ``header.frame_id`` ``base`` /
``base_frame`` or ``tcp`` / ``tcp_frame``, empty: ``twist_frame``) and ``cmd_vel``
(geometry_msgs/Twist, in ``twist_frame``), ``joy`` (sensor_msgs/Joy, from ``joy_node``:
:class:`lfd_ros.core.teleop.JoyMap` -- ``joy_linear_axes`` / ``joy_angular_axes`` scaled
by ``joy_scale_*``, only while ``joy_enable_button`` is held, in ``twist_frame``), all
remappable; ``franka/ee_pose`` (the measured TCP pose). The intent is stamped on the sim's clock: it advances with the wall clock, but stays
within ``lead`` ahead of the newest pose stamp, so in lockstep teach mode the sim steps
at the wall clock's pace (as long as it can) and in realtime mode it takes the newest
intent; the twists' hold and deadman count on that clock.

Outputs besides the intent: ``teleop/state`` (std_msgs/String, latched JSON: engaged,
``t`` (the intent clock's time [s]) and the counters ``twists``, ``clamped_twists``, ``rejected_twists``,
``deadman_releases``), republished when it changes and every second.
"""
import json
import time

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Joy
from std_msgs.msg import String

from lfd_ros.core.teleop import JoyMap, TeleopLimits, TwistHand
from lfd_ros.ros import qos
from lfd_ros.ros.conversions import LatestPose
from lfd_ros.ros.hand_intent import HandIntentWriter
from lfd_ros.ros.node import run_node
from lfd_ros.ros.parameters import ParamSpec, declare_parameters

__all__ = ['TeleopNode', 'main', 'PARAMS', 'NODE']

NODE = 'teleop'
_NS = 1_000_000_000
_LIM = TeleopLimits()
_JOY = JoyMap()

PARAMS = {
    'rate': ParamSpec(100.0, "rate of the hand's intent stream [Hz]", 10.0, 1000.0),
    'twist_frame': ParamSpec('base', 'frame of cmd_vel twists and of TwistStamped with an '
                             'empty frame_id', choices=('base', 'tcp')),
    'base_frame': ParamSpec('base', 'frame_id naming the base frame (besides "base")'),
    'tcp_frame': ParamSpec('tcp', 'frame_id naming the TCP frame (besides "tcp")'),
    'max_linear': ParamSpec(_LIM.max_linear, 'TCP speed limit: faster twists are scaled '
                            'down to it [m/s]', 0.0, 2.0),
    'max_angular': ParamSpec(_LIM.max_angular, 'angular speed limit [rad/s]', 0.0, 5.0),
    'reject_linear': ParamSpec(_LIM.reject_linear, 'a twist faster than this is refused '
                               '[m/s]', 0.0, 100.0),
    'reject_angular': ParamSpec(_LIM.reject_angular, 'refused above [rad/s]', 0.0, 100.0),
    'twist_hold': ParamSpec(_LIM.twist_hold, 'a twist moves the target this long after '
                            'it arrived [s]', 0.0, 5.0),
    'deadman': ParamSpec(_LIM.deadman, 'no twist for this long and the hand lets go [s]',
                         0.01, 10.0),
    'max_lead': ParamSpec(_LIM.max_lead, 'the target leads the measured TCP by at most '
                          '[m]', 0.0, 1.0),
    'max_lead_rot': ParamSpec(_LIM.max_lead_rot, 'and by at most [rad]', 0.0, 3.2),
    'joy_linear_axes': ParamSpec(list(_JOY.linear_axes), 'joy: axes (indices into '
                                 'Joy.axes) of vx, vy, vz; -1 = none', -1, 63, size=3),
    'joy_angular_axes': ParamSpec(list(_JOY.angular_axes), 'joy: axes of wx, wy, wz; -1 = '
                                  'none', -1, 63, size=3),
    'joy_scale_linear': ParamSpec(_JOY.scale_linear, 'joy: speed at full deflection [m/s] '
                                  '(negative flips the axes)', -2.0, 2.0),
    'joy_scale_angular': ParamSpec(_JOY.scale_angular, 'joy: angular speed at full '
                                   'deflection [rad/s]', -5.0, 5.0),
    'joy_enable_button': ParamSpec(_JOY.enable_button, 'joy: the button that must be held '
                                   'for the stick to move the hand (the deadman); -1 = none',
                                   -1, 63),
    'lead': ParamSpec(0.02, 'the intent is stamped at most this far ahead of the newest '
                      'franka/ee_pose [s, simulated time]', 0.0, 1.0),
}


class TeleopNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE, **kwargs)
        p = self.p = declare_parameters(self, PARAMS)
        limits = TeleopLimits(**{k: p[k] for k in TeleopLimits.__dataclass_fields__})
        self.hand = TwistHand(limits)
        self.joy = JoyMap(tuple(p['joy_linear_axes']), tuple(p['joy_angular_axes']),
                          p['joy_scale_linear'], p['joy_scale_angular'],
                          p['joy_enable_button'])
        self._tcp_names = {'tcp', p['tcp_frame']}
        self._base_names = {'base', p['base_frame']}
        self._pose = None            # (position, quaternion, stamp ns) of the newest pose
        self._t_int_ns = None        # stamp of the newest intent [ns]
        self._t_wall = 0.0
        self._pose_in = LatestPose('franka/ee_pose', self.get_logger())
        self._state_wall = 0.0
        self.intent = HandIntentWriter(self, 'base')
        self.pub_state = self.create_publisher(String, 'teleop/state', qos.LATCHED)
        self.create_subscription(TwistStamped, 'teleop/twist', self._on_twist_stamped,
                                 qos.INPUT)
        self.create_subscription(Twist, 'cmd_vel', self._on_twist, qos.INPUT)
        self.create_subscription(Joy, 'joy', self._on_joy, qos.INPUT)
        # serialized: a 1 kHz stream of which only the newest pose is kept
        self.create_subscription(PoseStamped, 'franka/ee_pose', self._on_pose, qos.STATE,
                                 raw=True)
        self.create_timer(1.0 / p['rate'], self._tick,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish_state()
        self.get_logger().info(
            f"ready: teleop/twist (TwistStamped) + cmd_vel (Twist) + joy (Joy, button "
            f"{p['joy_enable_button']} enables; {p['twist_frame']} frame) "
            f"-> hand/* at {p['rate']:g} Hz; speed <= {p['max_linear']:g} m/s, "
            f"{p['max_angular']:g} rad/s; deadman {p['deadman']:g} s")

    # ------------------------------------------------------------------ inputs
    def _on_pose(self, data):
        pose = self._pose_in
        if pose(data):
            self._pose = (pose.position, pose.quaternion, pose.stamp_ns)

    def _on_twist_stamped(self, msg):
        frame = msg.header.frame_id.strip()
        if not frame:
            in_tcp = self.p['twist_frame'] == 'tcp'
        elif frame in self._tcp_names:
            in_tcp = True
        elif frame in self._base_names:
            in_tcp = False
        else:
            self.hand.counts['rejected_twists'] += 1
            self._refused('teleop/twist', f'header.frame_id {frame!r}: expected one of '
                          f'{sorted(self._base_names | self._tcp_names)} or empty')
            return
        self._command('teleop/twist', msg.twist, in_tcp)

    def _on_twist(self, msg):
        self._command('cmd_vel', msg, self.p['twist_frame'] == 'tcp')

    def _on_joy(self, msg):
        try:
            twist = self.joy.twist(msg.axes, msg.buttons)
        except ValueError as exc:
            self.hand.counts['rejected_twists'] += 1
            self._refused('joy', str(exc))
            return
        if twist is not None:                 # enable button released: nothing sent
            self._apply('joy', twist[0], twist[1], self.p['twist_frame'] == 'tcp')

    def _command(self, topic, twist, in_tcp):
        self._apply(topic, (twist.linear.x, twist.linear.y, twist.linear.z),
                    (twist.angular.x, twist.angular.y, twist.angular.z), in_tcp)

    def _apply(self, topic, lin, ang, in_tcp):
        t = (self._t_int_ns or 0) / _NS     # on the intent's clock (see _tick)
        try:
            self.hand.command(t, lin, ang, in_tcp)
        except ValueError as exc:
            self._refused(topic, str(exc))

    def _refused(self, topic, why):
        self.get_logger().warning(f'{topic}: twist refused ({why}); '
                                  f"{self.hand.counts['rejected_twists']} so far",
                                  throttle_duration_sec=1.0)
        self._publish_state()

    # ------------------------------------------------------------------ the stream
    def _tick(self):
        now = time.monotonic()
        if self._pose is None:
            return
        pos, quat, stamp_ns = self._pose
        # the intent's clock (simulated time): on with the wall clock, within [newest pose,
        # newest pose + lead]; the hand's target, hold and deadman run on it too, so a
        # simulation slower than real time is not pulled ahead of itself
        if self._t_int_ns is None:
            t_ns = stamp_ns
        else:
            t_ns = self._t_int_ns + int((now - self._t_wall) * _NS)
        t_ns = min(max(t_ns, stamp_ns), stamp_ns + int(self.p['lead'] * _NS))
        self._t_wall = now
        self._t_int_ns = t_ns
        engaged, p_t, q_t, twist = self.hand.step(t_ns / _NS, pos, quat)
        if self.intent.engage(engaged):
            self._publish_state()
        if engaged:                              # (stamps strictly increasing)
            self.intent.send(t_ns, p_t, q_t, twist)
        if now - self._state_wall > 1.0:
            self._publish_state()

    def _publish_state(self):
        state = json.dumps({'engaged': bool(self.hand.engaged),
                            't': (self._t_int_ns or 0) / _NS, **self.hand.counts},
                           sort_keys=True)
        self._state_wall = time.monotonic()
        self.pub_state.publish(String(data=state))

    def on_exit(self):
        """At shutdown: let go of the arm."""
        self.intent.engage(False, always=True)


def main(args=None):
    run_node(TeleopNode, args, name=NODE)


if __name__ == '__main__':
    main()
