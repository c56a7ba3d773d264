"""Phase stopping on the watering task over topics: lfd_sim (lockstep) + lfd_controller +
lfd_playback with the model learned from the bundled demonstrations; a hand (lfd_sim's
``push/hold``: a 3000 N/m spring-damper on the TCP body) holds the can where it is for
2 s of simulated time mid-motion (at 0.25 tau, where the unheld reference goes on by
~6 cm in those 2 s). With ``phase_stop.alpha_err`` on, the reference stays
near the arm during the hold, the task resumes and ends where the unheld run ends; with
it off, the reference runs ahead and the arm jumps after it at release (both printed).
"""
import os
import threading

import numpy as np

from lfd_ros.core.dmp import tracking_error  # noqa: F401  (the node's error, documented)
from lfd_ros.experiment.processes import wait_until
from lfd_ros.io.model_file import LfDModel
from lfd_ros.io.params import config_dir

ALPHA_ERR = 3e5          # [1/m^2]: 1 cm beyond the deadband slows the DMP to 1/31
DEADBAND = 0.005         # [m]: the steady tracking error of the unheld run stays under it
HOLD = 2.0               # [s] simulated


class _Recorder:
    def __init__(self, node):
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String
        from lfd_ros.ros import qos
        self.lock = threading.Lock()
        self.t = None
        self.poses, self.refs, self.states, self.stats = [], [], [], None
        deep = QoSProfile(depth=500, reliability=ReliabilityPolicy.BEST_EFFORT)
        node.create_subscription(Clock, '/clock', self._clock, qos.CLOCK)
        node.create_subscription(PoseStamped, '/franka/ee_pose', self._pose, deep)
        node.create_subscription(PoseStamped, '/lfd/desired_pose', self._ref, qos.SETPOINT)
        node.create_subscription(String, '/lfd/playback/state',
                                 lambda m: self.states.append(m.data), qos.LATCHED)
        node.create_subscription(String, '/lfd/playback/stats', self._stats, qos.LATCHED)

    @staticmethod
    def _sec(stamp):
        return stamp.sec + 1e-9 * stamp.nanosec

    def _clock(self, m):
        self.t = self._sec(m.clock)

    def _pose(self, m):
        p = m.pose.position
        with self.lock:
            self.poses.append((self._sec(m.header.stamp), p.x, p.y, p.z))

    def _ref(self, m):
        p = m.pose.position
        with self.lock:
            self.refs.append((self._sec(m.header.stamp), p.x, p.y, p.z))

    def _stats(self, m):
        import json
        self.stats = json.loads(m.data)

    def arrays(self):
        with self.lock:
            return np.array(self.poses), np.array(sorted(set(self.refs)))


def _run(model_path, alpha_err, hold):
    from geometry_msgs.msg import PointStamped
    from lfd_ros.ros import qos
    from rclpy_harness import ros_session

    with ros_session() as (group, h, _):
        group.start('lfd_sim', params={'mode': 'lockstep', 'scene': 'watering',
                                       'clock_rate': 200.0, 'ee_pose_rate': 200.0,
                                       'stats_period': 5.0})
        group.start('lfd_controller', params_file=[
            os.path.join(config_dir(), 'controller_lockstep.yaml')], params={
            'task': 'watering', 'thread_priority': 0, 'lock_memory': False})
        rec = _Recorder(h.node)
        group.start('lfd_playback', params={
            'model_path': model_path, 'use_sim_time': True, 'hold_after': 1.5,
            'min_subscribers': 2, 'phase_stop.alpha_err': float(alpha_err),
            'phase_stop.deadband': DEADBAND})
        pub = h.node.create_publisher(PointStamped, '/push/hold', qos.INPUT)
        assert wait_until(lambda: rec.t is not None and len(rec.poses) > 5, 60.0), 'no sim'
        resp = h.start_playback()
        assert resp.success, resp.message
        t_start = rec.t
        tau = LfDModel.load(model_path).dmp.tau_
        out = {'t_start': t_start}
        if hold:
            t_grab = t_start + 0.25 * tau     # the reference then moves ~6 cm in 2 s
            assert wait_until(lambda: rec.t >= t_grab, 300.0), 'simulated time stuck'
            msg = PointStamped()
            msg.header.frame_id = 'tcp'
            x = rec.arrays()[0][-1, 1:]
            msg.point.x, msg.point.y, msg.point.z = map(float, x)
            pub.publish(msg)
            out['t_grab'] = rec.t
            assert wait_until(lambda: rec.t >= out['t_grab'] + HOLD, 300.0)
            msg.point.x = msg.point.y = msg.point.z = float('nan')
            pub.publish(msg)
            out['t_release'] = rec.t
        assert wait_until(lambda: rec.states[-1:] == ['done'], 600.0), rec.states[-5:]
        assert wait_until(lambda: rec.stats is not None, 10.0), 'no playback stats'
        out['stats'] = rec.stats
        out['states'] = list(rec.states)
        out['poses'], out['refs'] = rec.arrays()
        return out


def _ref_at(refs, t):
    return np.array([np.interp(t, refs[:, 0], refs[:, i]) for i in (1, 2, 3)]).T


def test_a_held_can_pauses_the_task_and_it_resumes_without_a_jump(model_path):
    goal = LfDModel.load(model_path).dmp.goal_position_
    free = _run(model_path, ALPHA_ERR, hold=False)
    on = _run(model_path, ALPHA_ERR, hold=True)
    off = _run(model_path, 0.0, hold=True)
    rows = {}
    for name, r in (('on', on), ('off', off)):
        poses, refs = r['poses'], r['refs']
        t = poses[:, 0]
        during = (t >= r['t_grab'] + 0.2) & (t <= r['t_release'])
        gap = np.linalg.norm(poses[during, 1:] - _ref_at(refs, t[during]), axis=1)
        after = (t >= r['t_release']) & (t <= r['t_release'] + 1.5)
        v = np.linalg.norm(np.diff(poses[after, 1:], axis=0), axis=1) / np.diff(t[after])
        # how far the reference went on while the can was held (along its path)
        travel = np.linalg.norm(_ref_at(refs, r['t_release']) - _ref_at(refs, r['t_grab']))
        rows[name] = dict(gap=gap.max(), speed=v.max(), travel=travel,
                          final=np.linalg.norm(poses[-1, 1:] - goal),
                          held=r['stats'].get('held_time', 0.0))
    e_free = float(np.linalg.norm(free['poses'][-1, 1:] - goal))
    print(f"\nphase stopping, watering, the can held {HOLD:g} s mid-motion:\n"
          f"  alpha_err {ALPHA_ERR:g}, deadband {DEADBAND * 1e3:g} mm: reference-arm gap "
          f"during the hold max "
          f"{rows['on']['gap'] * 1e3:.1f} mm, reference moved {rows['on']['travel'] * 1e3:.1f} mm, "
          f"peak TCP speed after release "
          f"{rows['on']['speed']:.3f} m/s, final error {rows['on']['final'] * 1e3:.2f} mm "
          f"(unheld {e_free * 1e3:.2f} mm, max tracking error "
          f"{free['stats'].get('max_tracking_error', 0.0) * 1e3:.1f} mm, held "
          f"{free['stats'].get('held_time', 0.0):.3f} s), held "
          f"{rows['on']['held']:.2f} s\n"
          f"  alpha_err 0:   reference-arm gap during the hold max {rows['off']['gap'] * 1e3:.1f} mm, "
          f"reference moved {rows['off']['travel'] * 1e3:.1f} mm, "
          f"peak TCP speed after release {rows['off']['speed']:.3f} m/s, final error "
          f"{rows['off']['final'] * 1e3:.2f} mm")
    assert 'held' in on['states'] and 'held' not in off['states']
    assert rows['on']['gap'] < 0.02
    assert abs(rows['on']['final'] - e_free) < 0.001
    assert rows['on']['held'] > 1.0
    # and it can fail: without phase stopping the reference runs away from the held arm
    assert rows['off']['travel'] > 3.0 * rows['on']['travel']
    assert rows['off']['gap'] > 2.0 * rows['on']['gap']
