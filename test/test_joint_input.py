"""lfd_ros/ros/joint_input.py: joint states read by name, serialized or decoded."""
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from lfd_ros.ros.joint_input import JointStateInput, stamp_of

NAMES = [f'j{i}' for i in range(1, 4)]


def state(names, pos, vel, sec=12, nsec=250_000_000):
    m = JointState(name=list(names), position=list(pos), velocity=list(vel))
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
    return m


@pytest.mark.parametrize('raw', [True, False])
def test_reads_by_name_in_the_configured_order(raw):
    """A message listing the joints in another order, with an extra one: q, dq come out in
    joint_names order, the stamp in seconds."""
    msg = state(['j3', 'extra', 'j1', 'j2'], [3.0, 9.0, 1.0, 2.0], [-3.0, -9.0, -1.0, -2.0])
    inp = JointStateInput(NAMES, '/arm1/joint_states')
    data = serialize_message(msg) if raw else msg
    assert inp.read(data) == 12.25 and stamp_of(data) == 12.25
    np.testing.assert_array_equal(inp.q, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(inp.dq, [-1.0, -2.0, -3.0])
    q_buffer = inp.q
    inp.read(serialize_message(state(NAMES, [4, 5, 6], [0, 0, 0])) if raw else
             state(NAMES, [4, 5, 6], [0, 0, 0]))          # another layout: learned again
    np.testing.assert_array_equal(inp.q, [4.0, 5.0, 6.0])
    assert inp.q is q_buffer                              # the arrays never move


@pytest.mark.parametrize('raw', [True, False])
def test_rejects_a_missing_joint_naming_the_topic(raw):
    msg = state(['j1', 'j2'], [1.0, 2.0], [0.0, 0.0])
    inp = JointStateInput(NAMES, '/arm1/joint_states')
    with pytest.raises(ValueError, match=r"/arm1/joint_states: .*missing \['j3'\]"):
        inp.read(serialize_message(msg) if raw else msg)


@pytest.mark.parametrize('raw', [True, False])
def test_rejects_non_finite_values(raw):
    msg = state(NAMES, [1.0, float('nan'), 3.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='non-finite'):
        JointStateInput(NAMES).read(serialize_message(msg) if raw else msg)


def test_rejects_lengths_that_differ_from_the_names():
    with pytest.raises(ValueError, match='length differs'):
        JointStateInput(NAMES).read(state(NAMES, [1.0, 2.0, 3.0], [0.0]))
