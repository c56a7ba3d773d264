"""Topic level: lfd_robot_adapter between the real lfd_sim (its raw, Bota-like F/T stream)
and lfd_controller pressing and drawing on the whiteboard through the adapter's wrench;
the adapter's pose and wrench against the simulator's own (compensated) streams, message
by message."""
import json
import threading

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from lfd_ros.core import quaternion as Q
from lfd_ros.core.ft.calibration import CalibrationResult, write_calibration
from lfd_ros.core.ft.compensation import ToolPayload
from lfd_ros.experiment.processes import wait_until
from lfd_ros.ros import qos
from lfd_ros.ros.conversions import pose_from_msg, stamp_to_ns, wrench_from_msg
from test_controller_topics import DRAWING_YAML, Rig, _press_and_draw

RAW_OFFSET = [0.8, -0.5, 1.5, 0.02, -0.015, 0.01]     # lfd_sim's default ft_raw_offset


class Streams:
    """Every message of two topics, keyed by stamp [ns]."""

    def __init__(self, node, pose_topic, wrench_topic):
        self.lock = threading.Lock()
        self.poses, self.wrenches = {}, {}
        deep = QoSProfile(depth=2000, reliability=ReliabilityPolicy.BEST_EFFORT)
        node.create_subscription(PoseStamped, pose_topic, self._on_pose, deep)
        node.create_subscription(WrenchStamped, wrench_topic, self._on_wrench, deep)

    def _on_pose(self, msg):
        with self.lock:
            self.poses[stamp_to_ns(msg.header.stamp)] = pose_from_msg(msg)

    def _on_wrench(self, msg):
        with self.lock:
            self.wrenches[stamp_to_ns(msg.header.stamp)] = wrench_from_msg(msg)


@pytest.fixture(scope='module')
def adapter_rig(tmp_path_factory):
    cal = tmp_path_factory.mktemp('cal') / 'pen.yaml'
    pen = ToolPayload.from_tool('pen')
    # the true payload (the calibration itself: test_ft_calibrate_node)
    write_calibration(cal, CalibrationResult(pen.mass, pen.com, np.array(RAW_OFFSET), 0.0,
                                             0.0, 1.0, 1.0, 8, 'ft_sensor0'))
    # the controller presses through the adapter's wrench (the real arm's chain), each
    # lockstep tick waiting for the previous step's reading (ft_sync_timeout); the sim's
    # own compensated stream is the reference
    rig = Rig('whiteboard', params_file=DRAWING_YAML,
              sim_params={'ft_output': 'both', 'ft_inertia_compensation': False},
              controller_params={'ft_sync_timeout': 0.05},
              controller_remap={'ft_sensor/wrench': 'adapter/wrench'})
    try:
        rig.adapter = rig.group.start('lfd_robot_adapter', params={
            'tool': 'pen', 'joint_states_topic': 'joint_states', 'calibration_file': str(cal),
            'sensor_frame_id': 'ft_sensor0', 'stats_period': 0.5},
            remap={'franka/ee_pose': 'adapter/ee_pose', 'ft_sensor/wrench': 'adapter/wrench'})
        c = rig.client
        rig.sim_streams = Streams(c.node, 'franka/ee_pose', 'ft_sensor/wrench')
        rig.ad_streams = Streams(c.node, 'adapter/ee_pose', 'adapter/wrench')
        rig.status = {}
        c.node.create_subscription(String, 'adapter/status',
                                   lambda m: rig.status.update(json.loads(m.data)), qos.LATCHED)
        yield rig
    finally:
        print(getattr(rig, 'adapter', rig.ctl).log_text()[-2000:])
        rig.close()


def _assert_covers(stamps_ns, t0_ns, t1_ns, what):
    """The pairs this test received (best effort: how many is the machine's matter)
    cover [t0, t1] with no gap over 0.5 s of simulated time."""
    gaps = np.diff(np.r_[t0_ns, stamps_ns, t1_ns]) * 1e-9
    assert len(stamps_ns) and gaps.max() < 0.5, (what, len(stamps_ns), gaps.max())


def test_adapter_matches_the_simulators_streams_while_pressing_and_drawing(adapter_rig):
    rig = adapter_rig
    c = rig.client
    assert wait_until(lambda: len(rig.ad_streams.poses) > 50, 60.0), 'no adapter/ee_pose'
    p0, q0 = c.current_pose()
    t0 = _press_and_draw(c, p0, q0, np.array([0.0, 1.0, 0.0]), approach=1.5, move=2.0)
    c.wait_sim(0.1)
    t0_ns = int(t0 * 1e9)
    with rig.sim_streams.lock, rig.ad_streams.lock:
        sim_w, ad_w = dict(rig.sim_streams.wrenches), dict(rig.ad_streams.wrenches)
        sim_p, ad_p = dict(rig.sim_streams.poses), dict(rig.ad_streams.poses)
    stamps = sorted(s for s in sim_w.keys() & ad_w.keys() if s >= t0_ns)
    # (up to the newest reading of both streams: the adapter's may lag the sim's)
    _assert_covers(stamps, t0_ns, min(max(sim_w), max(ad_w)), 'wrench pairs')
    # every reading the adapter passed carries a stamp the sim published (its 1 ms grid)
    assert all(s % 1_000_000 == 0 for s in ad_w), 'an adapter wrench off the sim grid'
    a = np.array([ad_w[s] for s in stamps])
    b = np.array([sim_w[s] for s in stamps])
    assert b[:, 0].mean() > 2.0                                  # pressing on the board
    rms = np.sqrt(np.mean((a - b) ** 2, axis=0))
    print(f'adapter vs sim wrench, {len(stamps)} pairs: RMS force {rms[:3]} N, torque '
          f'{rms[3:]} Nm; mean sim F_x {b[:, 0].mean():.2f} N')
    # not zero: the sensor's low-pass acts on the raw reading, which holds the rotating
    # weight of the pen, where the sim's compensated stream filters after compensation
    assert rms[:3].max() < 0.1 and rms[3:].max() < 0.01
    ps = sorted(s for s in sim_p.keys() & ad_p.keys() if s >= t0_ns)
    _assert_covers(ps, t0_ns, min(max(sim_p), max(ad_p)), 'pose pairs')
    dpos = max(np.linalg.norm(ad_p[s][0] - sim_p[s][0]) for s in ps)
    drot = max(Q.rotation_angle(ad_p[s][1], sim_p[s][1]) for s in ps)
    print(f'adapter vs sim TCP pose, {len(ps)} pairs: max {dpos * 1e3:.4f} mm, '
          f'{drot:.2e} rad')
    assert dpos < 1e-4 and drot < 1e-3
    assert wait_until(lambda: rig.status.get('calibrated') is True, 10.0)
    st = rig.status
    assert st['wrench_frame'] == st['wrench_non_finite'] == st['joint_names'] == 0
    print('adapter status:', st)
    # every tick had the previous step's F/T reading, as with the sim's own stream
    assert wait_until(lambda: c.stats is not None, 15.0), 'no lfd/controller/stats'
    cs = c.stats
    print('controller:', {k: cs.get(k) for k in ('stale_ft_ticks', 'ft_sync_waits',
                                                 'ft_sync_timeouts', 'ticks')})
    # (counters since the start; a reading the transport lost, or one later than the sync
    # waits for, makes one stale tick: how many is the machine's matter; a chain that
    # misses the previous step's reading by construction makes every tick stale)
    # (the ticks since the start: one per ms of simulated time)
    assert cs['ft_sync_waits'] > 0 and cs['stale_ft_ticks'] < 0.5 * c.t_sim * 1000, cs
