"""lfd_ros.ros.cdr against rclpy's own (de)serializer: the independent reference."""
import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from lfd_ros.ros.cdr import JointStateReader, LayoutMismatch, MessageWriter, read_float64_array

NAMES = [f'panda_joint{i}' for i in range(1, 8)]


def joint_state(rng, names, frame='', effort=True):
    m = JointState()
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31)), int(
        rng.integers(0, 10**9))
    m.name = list(names)
    m.position = rng.standard_normal(len(names)).tolist()
    m.velocity = rng.standard_normal(len(names)).tolist()
    m.effort = rng.standard_normal(len(names)).tolist() if effort else []
    return m


@pytest.mark.parametrize('case', range(12))
def test_joint_state_reader_matches_rclpy(case):
    rng = np.random.default_rng(case)
    names = list(rng.permutation(NAMES)) if case % 2 else list(NAMES)
    if case % 3 == 0:
        names.insert(int(rng.integers(0, 8)), 'panda_finger_joint1')   # extra joints
    m = joint_state(rng, names, frame=('', 'base', 'a_long_frame_name')[case % 3],
                    effort=case % 4 != 0)
    raw = serialize_message(m)
    r = JointStateReader(NAMES)
    r.learn(raw, deserialize_message(raw, JointState).name)
    for _ in range(3):                  # later messages of the same layout, new values
        m2 = joint_state(rng, names, frame=m.header.frame_id, effort=case % 4 != 0)
        sec, nsec, pos, vel = r.read(serialize_message(m2))
        idx = [names.index(n) for n in NAMES]
        assert (sec, nsec) == (m2.header.stamp.sec, m2.header.stamp.nanosec)
        np.testing.assert_array_equal(pos, np.asarray(m2.position)[idx])
        np.testing.assert_array_equal(vel, np.asarray(m2.velocity)[idx])


def test_joint_state_reader_detects_another_layout():
    rng = np.random.default_rng(0)
    m = joint_state(rng, NAMES)
    r = JointStateReader(NAMES)
    raw = serialize_message(m)
    with pytest.raises(LayoutMismatch):
        r.read(raw)                                        # nothing learned yet
    r.learn(raw, NAMES)
    for change in ('name', 'frame', 'length'):
        m2 = joint_state(rng, NAMES)
        if change == 'name':                               # same lengths, other joint
            m2.name = NAMES[:-1] + ['panda_joint0']
        elif change == 'frame':
            m2.header.frame_id = 'x'
        else:
            m2.velocity = list(m2.velocity) + [1.0]
        with pytest.raises(LayoutMismatch):
            r.read(serialize_message(m2))
    with pytest.raises(ValueError, match='missing joint'):
        r.learn(raw, NAMES[1:] + ['other'])


def test_message_writer_round_trips_through_rclpy():
    rng = np.random.default_rng(1)
    w = MessageWriter.float64_array(Float64MultiArray, 7, serialize_message)
    v = rng.standard_normal(7)
    np.testing.assert_array_equal(deserialize_message(w.write(v), Float64MultiArray).data, v)
    pose = PoseStamped()
    pose.header.frame_id = 'base'
    fields = [(None, lambda m, x, a=a: setattr(m.pose.position, a, x)) for a in 'xyz'] + \
        [(None, lambda m, x, a=a: setattr(m.pose.orientation, a, x)) for a in 'xyzw']
    pw = MessageWriter(pose, fields, serialize_message, stamp=lambda m: m.header.stamp)
    v = rng.standard_normal(7)
    out = deserialize_message(pw.write(v, 12_345_678_901), PoseStamped)
    p, o = out.pose.position, out.pose.orientation
    np.testing.assert_array_equal([p.x, p.y, p.z, o.x, o.y, o.z, o.w], v)
    assert (out.header.stamp.sec, out.header.stamp.nanosec, out.header.frame_id) == (
        12, 345_678_901, 'base')
    cw = MessageWriter(Clock(), [], serialize_message, stamp=lambda m: m.clock)
    c = deserialize_message(cw.write((), 7_000_000_005), Clock)
    assert (c.clock.sec, c.clock.nanosec) == (7, 5)


def test_read_float64_array_with_layouts_and_bad_buffers():
    m = Float64MultiArray(data=[1.0, -2.5, 3.0])
    m.layout.dim = [MultiArrayDimension(label='joints', size=3, stride=3),
                    MultiArrayDimension(label='', size=1, stride=1)]
    m.layout.data_offset = 0
    np.testing.assert_array_equal(read_float64_array(serialize_message(m)), m.data)
    raw = serialize_message(Float64MultiArray(data=[0.5] * 7))
    np.testing.assert_array_equal(read_float64_array(raw), [0.5] * 7)
    for bad in (raw[:20], b'\x01\x00\x00\x00' + raw[4:], b''):
        with pytest.raises(ValueError):
            read_float64_array(bad)


@pytest.mark.parametrize('frame_id', ['', 'a', 'ft_sensor0', 'bota_driver_node_wrench'])
def test_wrench_stamped_read_and_written_as_rclpy_does(frame_id):
    from geometry_msgs.msg import WrenchStamped
    from lfd_ros.ros.cdr import read_wrench_stamped
    values = [1.5, -2.25, 3.0, 0.125, -0.5, 7.75]
    w = MessageWriter.wrench_stamped(WrenchStamped, frame_id, serialize_message)
    raw = w.write(values, 12_345_678_901)
    msg = deserialize_message(raw, WrenchStamped)
    assert msg.header.frame_id == frame_id
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345_678_901)
    f, t = msg.wrench.force, msg.wrench.torque
    assert [f.x, f.y, f.z, t.x, t.y, t.z] == values
    assert read_wrench_stamped(serialize_message(msg)) == (12, 345_678_901, frame_id,
                                                           tuple(values))
    with pytest.raises(ValueError, match='truncated'):
        read_wrench_stamped(raw[:-8])
    p = MessageWriter.pose_stamped(PoseStamped, frame_id, serialize_message)
    pm = deserialize_message(p.write([1, 2, 3, 0, 0, 0.6, 0.8], 5), PoseStamped)
    o = pm.pose.orientation
    assert (pm.pose.position.z, o.z, o.w, pm.header.stamp.nanosec) == (3, 0.6, 0.8, 5)


@pytest.mark.parametrize('frame_id', ['', 'base', 'fr3_link0'])
def test_pose_stamped_read_as_rclpy_writes_it(frame_id):
    """read_pose_stamped (the recorder's and the playback's 1 kHz franka/ee_pose) against
    rclpy's own serializer, ROS (x, y, z, w) order kept; truncated and foreign buffers
    raise ValueError."""
    from lfd_ros.ros.cdr import read_pose_stamped
    from lfd_ros.ros.conversions import pose_from_values
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = 7, 999_999_999
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = 0.5, -0.125, 0.75
    o.x, o.y, o.z, o.w = 0.0, 0.6, 0.0, 0.8
    raw = serialize_message(msg)
    assert read_pose_stamped(raw) == (7, 999_999_999, frame_id,
                                      (0.5, -0.125, 0.75, 0.0, 0.6, 0.0, 0.8))
    pos, quat = pose_from_values(read_pose_stamped(raw)[3])
    assert pos.tolist() == [0.5, -0.125, 0.75] and quat.tolist() == [0.8, 0.0, 0.6, 0.0]
    with pytest.raises(ValueError, match='truncated'):
        read_pose_stamped(raw[:-8])
    with pytest.raises(ValueError, match='little-endian'):
        read_pose_stamped(b'\x00\x00' + raw[2:])
    o.w = 0.9                                          # off the unit sphere: rejected
    with pytest.raises(ValueError, match='norm'):
        pose_from_values(read_pose_stamped(serialize_message(msg))[3])
    o.w = float('nan')
    with pytest.raises(ValueError, match='non-finite'):
        pose_from_values(read_pose_stamped(serialize_message(msg))[3])
