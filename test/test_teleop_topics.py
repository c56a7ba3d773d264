"""lfd_teleop driving lfd_sim's hand in teach mode (lockstep: the sim steps at the pace of
the intent, so the motion does not depend on how busy the machine is)."""
import json
import threading
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Joy
from std_msgs.msg import String

from lfd_ros.core import quaternion as Q
from lfd_ros.experiment.processes import wait_until
from lfd_ros.ros import qos
from lfd_ros.ros.conversions import pose_from_msg, stamp_to_sec, wrench_from_msg
from rclpy_harness import ros_session

V = 0.1          # [m/s]
T_CMD = 2.0      # [s] of twists at 50 Hz


class _Rig:
    def __init__(self, h):
        self.lock = threading.Lock()
        self.poses, self.forces, self.states = [], [], []
        be = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        h.node.create_subscription(PoseStamped, '/franka/ee_pose', self._on_pose, be)
        h.node.create_subscription(WrenchStamped, '/ft_sensor/wrench', self._on_wrench, be)
        h.node.create_subscription(String, '/teleop/state',
                                   lambda m: self.states.append(json.loads(m.data)),
                                   qos.LATCHED)
        self.t_sim = None       # newest /clock [s] (depth 1: the poses' deep queue may lag)
        h.node.create_subscription(Clock, '/clock', self._on_clock, qos.CLOCK)
        self.pub = h.node.create_publisher(TwistStamped, '/teleop/twist', qos.INPUT)
        self.pub_hand = h.node.create_publisher(WrenchStamped, '/sim/hand_wrench', qos.INPUT)
        self.pub_joy = h.node.create_publisher(Joy, '/joy', qos.INPUT)

    def _on_pose(self, msg):
        p, q = pose_from_msg(msg)
        with self.lock:
            self.poses.append((stamp_to_sec(msg.header.stamp), p, q))

    def _on_clock(self, msg):
        self.t_sim = stamp_to_sec(msg.clock)

    def _on_wrench(self, msg):
        with self.lock:
            self.forces.append((stamp_to_sec(msg.header.stamp), wrench_from_msg(msg)))

    def latest(self):
        with self.lock:
            return self.poses[-1]

    def twist(self, lin, ang=(0.0, 0.0, 0.0), frame='base'):
        m = TwistStamped()
        m.header.frame_id = frame
        m.twist.linear.x, m.twist.linear.y, m.twist.linear.z = (float(v) for v in lin)
        m.twist.angular.x, m.twist.angular.y, m.twist.angular.z = (float(v) for v in ang)
        self.pub.publish(m)

    def joy(self, axes, buttons):
        self.pub_joy.publish(Joy(axes=[float(a) for a in axes], buttons=list(buttons)))

    def stream(self, lin, seconds, frame='base', rate=50.0, send=None):
        """Twists (or ``send()``) at ``rate`` for ``seconds``, both on the sim's clock (the
        newest pose's stamp): a sim slower than real time under load gets them all the
        same."""
        t0 = self.t_sim
        k = 0
        deadline = time.monotonic() + 30.0 * seconds
        while k < round(seconds * rate):
            assert time.monotonic() < deadline, 'the simulation did not follow the twists'
            if self.t_sim >= t0 + k / rate:
                if send is None:
                    self.twist(lin, frame=frame)
                else:
                    send()
                k += 1
            time.sleep(0.001)

    def settle(self, seconds=1.0):
        """Wait until the hand let go (the deadman) and ``seconds`` of simulated time more
        passed; returns the pose at the release and the last one."""
        assert wait_until(lambda: self.states and not self.states[-1]['engaged'], 10.0)
        # (the state's clock is the sim's: this test's best-effort pose reader may lag)
        states = list(self.states)
        i = max(k for k, st in enumerate(states) if st['engaged'])
        t_release = states[i + 1]['t']      # published at the change
        # lockstep: with the hand gone nothing steps the sim; a zero sim/hand_wrench (no
        # one touches the arm) makes one step each
        zero = WrenchStamped()
        deadline = time.monotonic() + 60.0
        while self.t_sim < t_release + seconds:
            assert time.monotonic() < deadline, 'the simulation did not step'
            for _ in range(5):
                self.pub_hand.publish(zero)
            time.sleep(0.002)
        assert wait_until(lambda: self.latest()[0] >= t_release + seconds, 30.0)
        return self.pose_at(t_release), self.latest()

    def pose_at(self, t):
        with self.lock:
            return min(self.poses, key=lambda r: abs(r[0] - t))


def test_twists_move_the_tcp_along_base_y_and_along_the_tool_axis_and_a_gamepad_too():
    with ros_session() as (group, h, _):
        rig = _Rig(h)
        group.start('lfd_sim', params={'scene': 'empty', 'mode': 'lockstep',
                                       'teach_mode': True, 'lockstep_timeout': 0.05})
        # a deadman longer than the default 0.2 s: this test's Python reader of the poses
        # paces the twists and may stall on a busy machine
        group.start('lfd_teleop', params={'deadman': 0.5})
        assert wait_until(lambda: rig.poses and rig.states and rig.t_sim is not None, 60.0), \
            'no pose, /clock or teleop state'
        assert wait_until(lambda: h.node.count_subscribers('/teleop/twist') > 0, 30.0)
        time.sleep(0.5)
        t0, p0, q0 = rig.latest()
        # refused: not finite, too fast, an unknown frame (the arm stays where it is)
        rig.twist([float('nan'), 0.0, 0.0])
        rig.twist([3.0, 0.0, 0.0])
        rig.twist([0.0, 0.1, 0.0], frame='camera')
        assert wait_until(lambda: rig.states[-1]['rejected_twists'] == 3, 10.0), rig.states
        assert rig.states[-1]['twists'] == 0 and not rig.states[-1]['engaged']

        # 0.1 m/s along base y for 2 s
        rig.stream([0.0, V, 0.0], T_CMD)
        (t_rel, p_rel, _), (t_end, p_end, q_end) = rig.settle()
        d = p_end - p0
        st = rig.states[-1]
        print(f'\nbase y: moved {d * 1e3} mm; at the release {(p_rel - p0) * 1e3} mm; '
              f'state {st}')
        # 2 s of twists plus the twist_hold (0.1 s) of the last one: 0.21 m
        assert d[1] == pytest.approx(V * T_CMD, rel=0.10)
        assert np.hypot(d[0], d[2]) < 0.005
        assert np.linalg.norm(p_end - p_rel) < 0.01          # stopped after the deadman
        assert st['deadman_releases'] == 1 and st['clamped_twists'] == 0
        # nothing touches the tool: the sensor (below the hand) reads no contact
        with rig.lock:
            f = np.array([w[:3] for t, w in rig.forces if t0 < t < t_end])
        assert len(f) > 100
        print(f'F/T while guided: mean |F| {np.linalg.norm(f, axis=1).mean():.3f} N, '
              f'max {np.linalg.norm(f, axis=1).max():.3f} N')
        assert np.linalg.norm(f.mean(axis=0)) < 0.1

        # along the tool's z axis, commanded in the TCP frame
        _, p1, q1 = rig.latest()
        rig.stream([0.0, 0.0, 0.05], 1.0, frame='tcp')
        _, (_, p2, _) = rig.settle()
        d = p2 - p1
        axis = Q.matrix_from_quat(q1)[:, 2]
        print(f'tcp z: moved {d * 1e3} mm, tool axis {axis}')
        # (the direction is the point here; the distance loosely: this test's reader of
        # /clock paces the twists, and on a busy machine it lags: 61 and 70 mm seen)
        assert 0.03 < np.linalg.norm(d) < 0.1
        assert np.degrees(np.arccos(d @ axis / np.linalg.norm(d))) < 5.0

        # a gamepad (sensor_msgs/Joy, joy_node's Xbox layout): left stick fully left is
        # +y at joy_scale_linear (0.1 m/s), only while button 0 is held
        n_twists = rig.states[-1]['twists']
        axes = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        rig.joy(axes, [0] * 8)                                   # not enabled: nothing
        rig.joy(axes[:3], [1] * 8)                               # too few axes: refused
        assert wait_until(lambda: rig.states[-1]['rejected_twists'] == 4, 10.0), rig.states[-1]
        assert rig.states[-1]['twists'] == n_twists
        _, p3, _ = rig.latest()
        rig.stream(None, 1.0, send=lambda: rig.joy(axes, [1] + [0] * 7))
        _, (_, p4, _) = rig.settle()
        d = p4 - p3
        print(f'joy: moved {d * 1e3} mm')
        assert d[1] == pytest.approx(0.1 * (1.0 + 0.1), rel=0.10)    # + the twist_hold
        assert np.hypot(d[0], d[2]) < 0.005
