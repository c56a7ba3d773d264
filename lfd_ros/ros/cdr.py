"""Serialized (CDR) 1 kHz messages read and written without rclpy's message objects.

Why by hand: converting a ``sensor_msgs/JointState`` between its serialized form and a
Python message object, and a ``Float64MultiArray`` command, costs rclpy a large share of
the controller's 1 kHz tick budget for copying 21 doubles (README: Real-time).
Subscribing with ``raw=True`` and publishing ``bytes`` skips it:

- :class:`JointStateReader` checks each message against the layout it learned from the
  last fully decoded one (the joint-name bytes and every length field, padding skipped),
  then reads position and velocity straight out of the buffer. A message that does not
  match (other names, order, frame id or lengths) is decoded in full by the caller's
  slow path (``rclpy.serialization.deserialize_message``) and becomes the new layout.
- :class:`MessageWriter` refills the stamp and float64 fields of a serialized message of
  fixed layout (a torque command, the simulator's state messages), whose offsets it
  finds with rclpy's own serializer.

Layout (XCDR1, little endian, as ``rmw_fastrtps`` and ``rmw_cyclonedds`` send ROS 2
messages): a 4-byte encapsulation header, then the fields with alignment counted from
the end of that header; strings are ``uint32`` length (with the NUL) + bytes + NUL;
sequences ``uint32`` count, doubles 8-aligned. Pure python + numpy (no rclpy).
"""
import struct

import numpy as np

__all__ = ['JointStateReader', 'MessageWriter', 'LayoutMismatch', 'read_float64_array',
           'read_pose_stamped', 'read_wrench_stamped']

_U32 = struct.Struct('<I')
_ENCAP_LE = (b'\x00\x01', b'\x00\x03')      # CDR_LE, PL_CDR_LE


class LayoutMismatch(ValueError):
    """The serialized message does not have the learned layout (decode it in full)."""


def _align(off, n):
    """``off`` rounded up to a multiple of ``n``, counted from the CDR body (offset 4)."""
    return 4 + ((off - 4 + n - 1) // n) * n


class JointStateReader:
    """Reads ``position`` and ``velocity`` of serialized JointStates in a given joint order.

    Parameters
    ----------
    joint_names : sequence of str
        The order of the returned vectors.

    After :meth:`learn` (from a decoded message), :meth:`read` returns
    ``(stamp_sec, stamp_nanosec, position (n,), velocity (n,))`` as views into the
    message buffer (copy to keep), or raises :class:`LayoutMismatch`.
    """

    def __init__(self, joint_names):
        self.joint_names = tuple(joint_names)
        self._checks = None        # ((offset, expected bytes), ...) of lengths and names
        self._size = None
        self._pos = self._vel = None   # (start, stop) byte ranges of the doubles
        self._perm = None              # message index of each joint, None = identity

    @property
    def learned(self):
        return self._checks is not None

    def learn(self, raw, names):
        """Learn the layout of ``raw`` (bytes), whose decoded ``name`` field is ``names``.

        Raises ValueError if a joint of :attr:`joint_names` is missing or the position /
        velocity sequences are not one value per name.
        """
        names = list(names)
        try:
            idx = [names.index(j) for j in self.joint_names]
        except ValueError as exc:
            raise ValueError(f'joint_states: missing joint ({exc})') from None
        if raw[:2] not in _ENCAP_LE:
            raise LayoutMismatch('not little-endian CDR')
        checks = []
        off = 12                                 # encapsulation 4 + stamp 8
        (n,) = _U32.unpack_from(raw, off)        # frame_id (length incl. NUL)
        checks.append((off, raw[off:off + 4 + n]))
        off = _align(off + 4 + n, 4)
        (count,) = _U32.unpack_from(raw, off)
        if count != len(names):
            raise LayoutMismatch('name count differs from the decoded message')
        checks.append((off, raw[off:off + 4]))
        off += 4
        for _ in range(count):
            (n,) = _U32.unpack_from(raw, off)
            checks.append((off, raw[off:off + 4 + n]))
            off = _align(off + 4 + n, 4)
        ranges = []
        for _ in range(3):                       # position, velocity, effort
            (k,) = _U32.unpack_from(raw, off)
            checks.append((off, raw[off:off + 4]))
            start = _align(off + 4, 8)
            ranges.append((start, start + 8 * k, k))
            off = start + 8 * k
        (p0, p1, kp), (v0, v1, kv), _ = ranges
        if kp != len(names) or kv != len(names):
            raise ValueError('joint_states: position/velocity length differs from name')
        self._checks = tuple(checks)
        self._size = len(raw)
        self._pos, self._vel = (p0, p1), (v0, v1)
        self._perm = None if idx == list(range(len(idx))) and len(idx) == len(names) \
            else np.asarray(idx)

    def read(self, raw):
        """(sec, nanosec, position, velocity) of ``raw``; LayoutMismatch if it differs."""
        if len(raw) != self._size or self._checks is None:
            raise LayoutMismatch('size')
        for off, expected in self._checks:
            if raw[off:off + len(expected)] != expected:
                raise LayoutMismatch('layout')
        buf = np.frombuffer(raw, dtype='<f8', count=(self._vel[1] - self._pos[0]) // 8,
                            offset=self._pos[0])
        n = (self._pos[1] - self._pos[0]) // 8
        gap = (self._vel[0] - self._pos[0]) // 8
        pos, vel = buf[:n], buf[gap:gap + n]
        if self._perm is not None:
            pos, vel = pos[self._perm], vel[self._perm]
        sec, nsec = struct.unpack_from('<iI', raw, 4)
        return sec, nsec, pos, vel


def _attr(path, name):
    """(getter, setter) of attribute ``name`` of ``path(msg)`` for MessageWriter."""
    return None, lambda m, v: setattr(path(m), name, v)


class MessageWriter:
    """A serialized message of fixed layout whose stamp and float64 fields are refilled in
    place: ``writer.write(t_ns, values)`` returns the ``bytes`` to publish.

    The byte offsets are not written down here: they are found by serializing the
    template with rclpy's own serializer (passed in, so this module needs no rclpy) once
    with distinct sentinel values in the chosen fields, which then locate themselves.

    Parameters
    ----------
    template : ROS message
        Everything that stays constant (frame id, joint names, array lengths) set.
    fields : sequence of (getter, setter) or the special value 'data'
        The float64 fields in the order of ``values``: for ``'data'`` the elements of a
        ``data`` float64 sequence (Float64MultiArray), else pairs of callables.
    serialize : callable
        ``rclpy.serialization.serialize_message``.
    stamp : callable or None
        ``lambda msg: msg.header.stamp`` (or ``msg.clock``); None: no stamp.
    """

    def __init__(self, template, fields, serialize, stamp=None):
        rng = np.random.default_rng(12345)
        sentinels = rng.uniform(1e3, 2e3, size=len(fields))
        for (_, setter), v in zip(fields, sentinels):
            setter(template, float(v))
        if stamp is not None:
            stamp(template).sec, stamp(template).nanosec = 0x5EC5EC5, 0x0A5EC5EC
        raw = serialize(template)
        self._buf = bytearray(raw)
        self._offsets = []
        for v in sentinels:
            pattern = struct.pack('<d', v)
            off = raw.find(pattern)
            if off < 0 or raw.find(pattern, off + 1) >= 0:
                raise ValueError('MessageWriter: could not locate a field in the template')
            self._offsets.append(off)
        self._stamp = None
        if stamp is not None:
            off = raw.find(struct.pack('<iI', 0x5EC5EC5, 0x0A5EC5EC))
            if off < 0:
                raise ValueError('MessageWriter: could not locate the stamp')
            self._stamp = off
        # runs of adjacent doubles, each written as one numpy slice
        self._runs = []
        i = 0
        while i < len(self._offsets):
            j = i + 1
            while j < len(self._offsets) and self._offsets[j] == self._offsets[j - 1] + 8:
                j += 1
            view = np.frombuffer(self._buf, dtype='<f8', count=j - i, offset=self._offsets[i])
            self._runs.append((i, j, view))
            i = j
        self.size = len(raw)

    @classmethod
    def float64_array(cls, msg_type, n, serialize):
        """Writer of a ``Float64MultiArray``-like message with ``n`` data values."""
        template = msg_type()
        template.data = [0.0] * n

        def setter(i):
            def f(m, v):
                m.data[i] = v
            return f
        return cls(template, [(None, setter(i)) for i in range(n)], serialize)

    @classmethod
    def stamped(cls, msg_type, frame_id, serialize, parts):
        """Writer of a stamped message whose values are the attributes ``names`` of
        ``path(msg)`` for each ``(path, names)`` of ``parts``, in that order."""
        template = msg_type()
        template.header.frame_id = frame_id
        fields = [_attr(path, a) for path, names in parts for a in names]
        return cls(template, fields, serialize, stamp=lambda m: m.header.stamp)

    @classmethod
    def pose_stamped(cls, msg_type, frame_id, serialize):
        """Writer of a ``PoseStamped``: values x, y, z, qx, qy, qz, qw (ROS order)."""
        return cls.stamped(msg_type, frame_id, serialize,
                           ((lambda m: m.pose.position, 'xyz'),
                            (lambda m: m.pose.orientation, 'xyzw')))

    @classmethod
    def wrench_stamped(cls, msg_type, frame_id, serialize):
        """Writer of a ``WrenchStamped``: values fx, fy, fz, tx, ty, tz."""
        return cls.stamped(msg_type, frame_id, serialize,
                           ((lambda m: m.wrench.force, 'xyz'),
                            (lambda m: m.wrench.torque, 'xyz')))

    def write(self, values, t_ns=None):
        """Fill ``values`` (and the stamp ``t_ns`` [ns], if the message has one); bytes."""
        if len(self._runs) == 1:
            self._runs[0][2][:] = values
        else:
            for i, j, view in self._runs:
                view[:] = values[i:j]
        if t_ns is not None and self._stamp is not None:
            struct.pack_into('<iI', self._buf, self._stamp, t_ns // 1_000_000_000,
                             t_ns % 1_000_000_000)
        return bytes(self._buf)


def read_float64_array(raw):
    """The ``data`` of a serialized ``std_msgs/Float64MultiArray`` (any layout) as a
    read-only float64 view. Raises ValueError for a buffer that is not one."""
    try:
        if raw[:2] not in _ENCAP_LE:
            raise ValueError('not little-endian CDR')
        off = 4
        (n_dims,) = _U32.unpack_from(raw, off)
        off += 4
        for _ in range(n_dims):                  # MultiArrayDimension: label, size, stride
            (n,) = _U32.unpack_from(raw, off)
            off = _align(off + 4 + n, 4) + 8
        off += 4                                 # data_offset
        (count,) = _U32.unpack_from(raw, off)
        start = _align(off + 4, 8)
        if start + 8 * count > len(raw):
            raise ValueError('truncated')
        return np.frombuffer(raw, dtype='<f8', count=count, offset=start)
    except struct.error:
        raise ValueError('truncated Float64MultiArray') from None


def _read_stamped(raw, body, what):
    """(sec, nanosec, frame_id, body's doubles) of a serialized ``Header`` + a body of
    doubles (``body``: its struct); ValueError naming ``what`` for a buffer not one."""
    try:
        if raw[:2] not in _ENCAP_LE:
            raise ValueError('not little-endian CDR')
        sec, nsec = struct.unpack_from('<iI', raw, 4)
        (n,) = _U32.unpack_from(raw, 12)         # frame_id, length with the NUL
        frame_id = bytes(raw[16:16 + max(n - 1, 0)]).decode('utf-8', 'replace')
        start = _align(16 + n, 8)
        if start + body.size > len(raw):
            raise ValueError('truncated')
        return sec, nsec, frame_id, body.unpack_from(raw, start)
    except struct.error:
        raise ValueError(f'truncated {what}') from None


def read_pose_stamped(raw):
    """(sec, nanosec, frame_id, (px, py, pz, qx, qy, qz, qw)) of a serialized
    ``geometry_msgs/PoseStamped`` (ROS quaternion order, as on the wire): the 1 kHz
    franka/ee_pose without a Python message object. Raises ValueError for a buffer that
    is not one."""
    return _read_stamped(raw, _POSE, 'PoseStamped')


def read_wrench_stamped(raw):
    """(sec, nanosec, frame_id, (fx, fy, fz, tx, ty, tz)) of a serialized
    ``geometry_msgs/WrenchStamped``. Raises ValueError for a buffer that is not one."""
    try:
        if raw[:2] not in _ENCAP_LE:
            raise ValueError('not little-endian CDR')
        sec, nsec = struct.unpack_from('<iI', raw, 4)
        (n,) = _U32.unpack_from(raw, 12)         # frame_id, length with the NUL
        frame_id = bytes(raw[16:16 + max(n - 1, 0)]).decode('utf-8', 'replace')
        start = _align(16 + n, 8)
        if start + 48 > len(raw):
            raise ValueError('truncated')
        return sec, nsec, frame_id, _WRENCH.unpack_from(raw, start)
    except struct.error:
        raise ValueError('truncated WrenchStamped') from None


_WRENCH = struct.Struct('<6d')
_POSE = struct.Struct('<7d')
