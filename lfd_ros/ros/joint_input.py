"""Joint states read by joint name into preallocated q, dq: serialized bytes or messages.

The 1 kHz path of lfd_controller reads the serialized state itself
(:class:`lfd_ros.ros.cdr.JointStateReader`: rclpy's message conversion would cost a
sizeable part of the tick); a decoded JointState is read by name.
"""
import math
import struct

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from lfd_ros.ros.cdr import JointStateReader, LayoutMismatch
from lfd_ros.ros.conversions import stamp_to_sec

__all__ = ['JointStateInput', 'stamp_of']


def stamp_of(msg):
    """[s] of a JointState's header stamp: serialized bytes (the stamp right after the
    CDR encapsulation header) or a message."""
    if isinstance(msg, bytes):
        sec, nsec = struct.unpack_from('<iI', msg, 4)
        return sec + 1e-9 * nsec
    return stamp_to_sec(msg.header.stamp)


class JointStateInput:
    """Reads ``joint_names``' positions [rad] and velocities [rad/s] into :attr:`q`,
    :attr:`dq` (arrays that never move); ``topic`` names the source in errors."""

    def __init__(self, joint_names, topic='joint_states'):
        self.joint_names = list(joint_names)
        self.topic = topic
        self.q = np.zeros(len(self.joint_names))
        self.dq = np.zeros(len(self.joint_names))
        self._reader = JointStateReader(self.joint_names)

    def read(self, msg):
        """Fill q, dq from a JointState (serialized bytes or a message); returns its stamp
        [s]. Raises ValueError (a joint missing, lengths that differ, a non-finite value)."""
        if isinstance(msg, bytes):
            try:
                sec, nsec, pos, vel = self._reader.read(msg)
            except LayoutMismatch:       # first message, or another layout: decode in full
                decoded = deserialize_message(msg, JointState)
                self._check_names(decoded.name)
                self._reader.learn(msg, decoded.name)
                sec, nsec, pos, vel = self._reader.read(msg)
            stamp = sec + 1e-9 * nsec
        else:
            names = list(msg.name)
            self._check_names(names)
            if len(msg.position) != len(names) or len(msg.velocity) != len(names):
                raise ValueError('joint_states: position/velocity length differs from name')
            idx = [names.index(j) for j in self.joint_names]
            pos = np.asarray(msg.position, float)[idx]
            vel = np.asarray(msg.velocity, float)[idx]
            stamp = stamp_to_sec(msg.header.stamp)
        self.q[:] = pos
        self.dq[:] = vel
        if not math.isfinite(self.q.sum() + self.dq.sum()):    # NaN or inf in either
            raise ValueError('joint_states: non-finite value')
        return stamp

    def _check_names(self, names):
        missing = [j for j in self.joint_names if j not in names]
        if missing:
            raise ValueError(f'{self.topic}: joint names {list(names)} do not contain the '
                             f'configured joint_names {self.joint_names} (missing {missing})')
