"""lfd_view under Xvfb: the window shows the mirrored arm and follows it; the drag's hand
target (pure)."""
import os
import subprocess
import time

import numpy as np
import pytest

from desktop import missing, screenshot, xvfb
from sim_bridge.nodes.view import drag_intent


def test_the_drag_moves_the_hand_target_by_the_drags_offset_within_the_leash():
    tcp = np.array([0.4, 0.1, 0.5])
    np.testing.assert_allclose(drag_intent(tcp, [0.3, 0.0, 0.6], [0.32, 0.01, 0.6], 0.05),
                               tcp + [0.02, 0.01, 0.0])
    far = drag_intent(tcp, [0.3, 0.0, 0.6], [0.3, 0.3, 0.6], 0.05)     # 0.3 m: leashed
    np.testing.assert_allclose(far, tcp + [0.0, 0.05, 0.0])


_TOOLS = ('Xvfb', 'xwd', 'convert')


@pytest.mark.skipif(bool(missing(*_TOOLS)),
                    reason='needs Xvfb, xwd and ImageMagick (scripts/ci_system_deps.sh)')
def test_the_window_shows_the_arm_and_changes_when_it_moves(tmp_path):
    import json
    from geometry_msgs.msg import TwistStamped
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from lfd_ros.experiment.processes import wait_until
    from lfd_ros.ros import qos
    from lfd_ros.ros.conversions import stamp_to_sec
    from rclpy_harness import ros_session
    with xvfb(base=50) as display:
        with ros_session() as (group, h, _):
            group.env['DISPLAY'] = display
            group.env.pop('MUJOCO_GL', None)
            clock, states = [None], []
            h.node.create_subscription(Clock, '/clock',
                                       lambda m: clock.__setitem__(0, stamp_to_sec(m.clock)),
                                       qos.CLOCK)
            h.node.create_subscription(String, '/teleop/state',
                                       lambda m: states.append(json.loads(m.data)), qos.LATCHED)
            pub = h.node.create_publisher(TwistStamped, '/teleop/twist', qos.INPUT)
            group.start('lfd_sim', params={'scene': 'empty', 'mode': 'lockstep',
                                           'teach_mode': True, 'lockstep_timeout': 0.05})
            group.start('lfd_teleop', params={'deadman': 0.5})
            view = group.start('lfd_view', params={'scene': 'empty', 'stats_period': 1.0})
            assert wait_until(lambda: 'frames/s' in view.log_text(), 90.0), view.log_text()
            assert wait_until(lambda: clock[0] is not None and states, 30.0)
            time.sleep(1.0)
            a = screenshot(display, tmp_path / 'before.png')
            win = a[:400, :600]              # the window (GLFW: top left, no manager)
            assert win.std() > 20.0, 'the view is blank'
            # move the arm 0.15 m along y (twists paced by the sim's clock)
            t0, k = clock[0], 0
            msg = TwistStamped()
            msg.header.frame_id = 'base'
            msg.twist.linear.y = 0.1
            deadline = time.monotonic() + 60.0
            while k < 75 and time.monotonic() < deadline:
                if clock[0] >= t0 + k * 0.02:
                    pub.publish(msg)
                    k += 1
                time.sleep(0.002)
            assert wait_until(lambda: states and not states[-1]['engaged'], 20.0)
            time.sleep(1.5)                  # a few frames of the new pose
            b = screenshot(display, tmp_path / 'after.png')
            changed = np.abs(b[:400, :600] - win).max(axis=2) > 30.0
            fps = [float(line.split('view: ')[1].split()[0]) for line in
                   view.log_text().splitlines() if 'frames/s' in line]
            print(f'\nview: {np.mean(changed) * 100:.1f} % of the window changed; frames/s '
                  f'{fps}')
            assert np.mean(changed) > 0.005, 'the view did not follow the arm'
            assert view.alive()


@pytest.mark.skipif(bool(missing(*_TOOLS, 'xdotool')),
                    reason='needs Xvfb, xwd, ImageMagick and xdotool '
                    '(scripts/ci_system_deps.sh)')
def test_a_mouse_drag_guides_the_arm_in_teach_mode_and_the_sensor_reads_no_contact():
    """As a person does it: double-click the hand to select it, Ctrl + right-drag 60 px
    (xdotool in Xvfb): the TCP follows the mouse's point, pulled by the person's hand
    above the F/T sensor, which reads no contact."""
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Bool
    from lfd_ros.experiment.processes import wait_until
    from lfd_ros.ros import qos
    from lfd_ros.ros.conversions import pose_from_msg, stamp_to_sec, wrench_from_msg
    from rclpy_harness import ros_session
    with xvfb(base=10) as display:
        env = dict(os.environ, DISPLAY=display)

        def xdo(*args):
            subprocess.run(['xdotool', *map(str, args)], env=env, check=True)
        with ros_session() as (group, h, _):
            group.env['DISPLAY'] = display
            group.env.pop('MUJOCO_GL', None)
            be = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
            poses, forces, engaged = [], [], []
            h.node.create_subscription(PoseStamped, '/franka/ee_pose',
                                       lambda m: poses.append(pose_from_msg(m)[0]), be)
            h.node.create_subscription(
                WrenchStamped, '/ft_sensor/wrench', lambda m: forces.append(
                    (stamp_to_sec(m.header.stamp), wrench_from_msg(m)[:3])), be)
            h.node.create_subscription(Bool, '/hand/engaged',
                                       lambda m: engaged.append(m.data), qos.LATCHED)
            group.start('lfd_sim', params={'scene': 'empty', 'mode': 'lockstep',
                                           'teach_mode': True, 'lockstep_timeout': 0.05})
            view = group.start('lfd_view', params={'scene': 'empty', 'stats_period': 1.0})
            assert wait_until(lambda: 'frames/s' in view.log_text() and poses, 90.0), \
                view.log_text()
            time.sleep(1.0)
            p0 = poses[-1].copy()
            # where the TCP is on the screen: lfd_view's camera (lookat, distance, azimuth,
            # elevation), MuJoCo's free camera, fovy 45 deg, the 682 x 512 window
            az, el = np.radians(60.0), np.radians(-25.0)
            fwd = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            up = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
            cam = np.array([0.4, 0.0, 0.35]) - 1.8 * fwd
            v = p0 - cam
            focal = 256.0 / np.tan(np.radians(22.5))
            px = 341.0 + focal * (v @ np.cross(fwd, up)) / (v @ fwd)
            py = 256.0 - focal * (v @ up) / (v @ fwd)
            xdo('mousemove', int(px), int(py) - 25)          # on the hand, above the TCP
            time.sleep(0.3)
            xdo('click', '--repeat', 2, '--delay', 80, 1)      # select it
            time.sleep(0.5)
            xdo('keydown', 'ctrl')
            xdo('mousedown', 3)
            for _ in range(20):
                xdo('mousemove_relative', '--', 3, 0)
                time.sleep(0.05)
            t_drag = time.monotonic()
            assert wait_until(lambda: np.linalg.norm(poses[-1] - p0) > 0.05, 60.0), \
                (poses[-1] - p0, view.log_text()[-600:])
            xdo('mouseup', 3)
            xdo('keyup', 'ctrl')
            assert wait_until(lambda: engaged and engaged[-1] is False, 10.0), engaged
            d = poses[-1] - p0
            f = np.array([w for _, w in forces[-500:]])
            print(f'\ndrag: TCP moved {d * 1e3} mm in {time.monotonic() - t_drag:.1f} s; '
                  f'F/T mean |F| {np.linalg.norm(f, axis=1).mean():.3f} N')
            assert True in engaged and '(dragging)' in view.log_text()
            assert np.linalg.norm(f.mean(axis=0)) < 0.1
