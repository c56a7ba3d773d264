"""lfd_sim (lockstep), lfd_playback and lfd_controller as processes in the namespace /arm1.

Every topic and service of the nodes is a relative name (only /clock is absolute, as ROS
requires), so ``--ros-args -r __ns:=/arm1`` moves the whole loop under /arm1: the
playback's setpoints reach the controller, which tracks them, and nothing appears on the
un-namespaced names. The model is learned from the bundled watering demonstrations.
"""
import json
import os
import re

import numpy as np
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, String

from lfd_ros.experiment.processes import wait_until
from lfd_ros.io.params import config_dir
from lfd_ros.ros import qos

from rclpy_harness import NS, ros_session

ARM = '/arm1'
#: ROS's own names, not the nodes': the clock and the infrastructure topics.
GLOBAL_OK = ('/clock', '/rosout', '/parameter_events')


def _stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec / NS


def test_playback_drives_the_controller_in_a_namespace(model_path):
    with ros_session() as (group, h, _):
        remap = {'__ns': ARM}
        group.start('lfd_sim', params={'mode': 'lockstep', 'scene': 'watering',
                                       'clock_rate': 200.0, 'ee_pose_rate': 200.0,
                                       'stats_period': 5.0}, remap=remap)
        # lockstep: normal scheduling, as lfd-experiment's lockstep runs
        ctl = group.start('lfd_controller', params={
            'task': 'watering', 'thread_priority': 0, 'lock_memory': False,
            'stats_period': 1.0, 'watchdog_timeout': 0.5}, remap=remap,
            params_file=os.path.join(config_dir(), 'controller_lockstep.yaml'))
        playback = group.start('lfd_playback', params={
            'model_path': model_path, 'use_sim_time': True, 'hold_after': 1.0,
            'min_subscribers': 2}, remap=remap)   # the controller and this test
        desired = h.collect(PoseStamped, f'{ARM}/lfd/desired_pose', qos.SETPOINT)
        # best effort as published, but deep: a test process not scheduled for a while
        # keeps what arrived meanwhile (qos.STATE keeps only the newest)
        measured = h.collect(PoseStamped, f'{ARM}/franka/ee_pose',
                             QoSProfile(depth=2000, reliability=ReliabilityPolicy.BEST_EFFORT))
        state = h.collect(String, f'{ARM}/lfd/playback/state', qos.LATCHED)
        stats = h.collect(String, f'{ARM}/lfd/controller/stats', qos.LATCHED)
        root = {name: h.collect(mtype, name, prof) for name, mtype, prof in (
            ('/lfd/desired_pose', PoseStamped, qos.SETPOINT),
            ('/lfd/stiffness', Float64MultiArray, qos.SETPOINT),
            ('/franka/ee_pose', PoseStamped, qos.STATE),
            ('/joint_states', JointState, qos.STATE),
            ('/franka/effort_command', Float64MultiArray, qos.COMMAND))}
        # this test's best-effort pose reader matched before the motion starts (else the
        # poses of the motion's first second can be lost to discovery, not to the machine)
        assert wait_until(lambda: len(measured) > 0, 60.0), 'no franka/ee_pose reached the test'
        # the fresh nodes: clock, pose and subscribers first
        resp = h.start_playback(ARM, timeout=60.0, wait_for=None)
        assert resp.success, resp.message + '\n' + playback.log_text()[-2000:]
        assert wait_until(lambda: any(m.data == 'done' for _, m in list(state)), 600.0), \
            playback.log_text()[-2000:]
        assert wait_until(lambda: stats and json.loads(stats[-1][1].data)['setpoints_pose']
                          >= len(desired) - 5, 30.0), ctl.log_text()[-2000:]
        final = json.loads(stats[-1][1].data)
        if final['watchdog_trips']:
            wait_until(lambda: 'watchdog: setpoints stale' in ctl.log_text(), 10.0)
        ctl_log = ctl.log_text()

        # the graph: every topic and service of the three nodes under /arm1
        g = h.node
        nodes = {(ns, n) for n, ns in g.get_node_names_and_namespaces()}
        outside = set()
        for name in ('lfd_sim', 'controller', 'playback'):
            for query in (g.get_publisher_names_and_types_by_node,
                          g.get_subscriber_names_and_types_by_node,
                          g.get_service_names_and_types_by_node):
                try:
                    found = query(name, ARM)
                except Exception:  # noqa: BLE001 - a node not (yet) in the graph
                    found = []
                outside |= {f'{name}: {topic}' for topic, _ in found
                            if not topic.startswith(ARM + '/') and topic not in GLOBAL_OK}
    assert {(ARM, 'lfd_sim'), (ARM, 'controller'), (ARM, 'playback')} <= nodes, nodes
    assert not outside, f'names outside {ARM}: {sorted(outside)}'
    assert {k: len(v) for k, v in root.items()} == {k: 0 for k in root}

    # the controller got the setpoints and tracked them (the stamped reference it renders)
    assert len(desired) > 500 and final['setpoints_pose'] > 500, final
    assert final['rejected_pose'] == 0, final
    t_d = np.array([_stamp(m) for _, m in desired])
    # no watchdog trip while the stream ran: only after its end (the lockstep sim runs on)
    trips = [float(v) for v in re.findall(r'watchdog: setpoints stale: t = (\S+) s', ctl_log)]
    assert final['watchdog_trips'] <= len(trips) <= 1, (trips, final)
    assert all(t >= t_d.max() + 0.5 for t in trips), (trips, t_d.max(), ctl_log[-2000:])
    p_d = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                    for _, m in desired])
    order = np.argsort(t_d)
    t_d, p_d = t_d[order], p_d[order]
    t_m = np.array([_stamp(m) for _, m in measured])
    p_m = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                    for _, m in measured])
    inside = (t_m >= t_d[0]) & (t_m <= t_d[-1])
    ref = np.column_stack([np.interp(t_m[inside], t_d, p_d[:, i]) for i in range(3)])
    err = np.linalg.norm(p_m[inside] - ref, axis=1)
    travel = np.linalg.norm(p_d - p_d[0], axis=1).max()
    print(f'{ARM}: {final["setpoints_pose"]} setpoints, {inside.sum()} poses over '
          f'{t_d[-1] - t_d[0]:.2f} s, travel {travel * 1e3:.0f} mm; tracking RMS '
          f'{np.sqrt(np.mean(err ** 2)) * 1e3:.2f} mm, max {err.max() * 1e3:.2f} mm')
    # 200 Hz poses, best effort: how many this test's node receives is the machine's
    # matter; those it did are on the sim's 5 ms grid and cover the whole motion, no gap
    # longer than 0.5 s of simulated time, so the tracking error below sees all of it
    k = t_m[inside] * 200
    gaps = np.diff(np.r_[t_d[0], np.sort(t_m[inside]), t_d[-1]])
    assert np.all(np.abs(k - np.round(k)) < 1e-6)
    assert gaps.max() < 0.5, (gaps.max(), inside.sum())
    assert travel > 0.1                                          # it really moved
    assert np.sqrt(np.mean(err ** 2)) < 0.008 and err.max() < 0.02
