"""lfd_recorder: record demonstrations (paired pose + wrench at a fixed rate) into rosbag2 bags.

    lfd_recorder --ros-args -p demo_dir:=/tmp/demos -p task:=watering
    # then: recorder/start ... recorder/stop   (std_srvs/Trigger), once per demonstration

One bag per demonstration, ``<demo_dir>/<task>/demo_NNN`` with NNN one more than the
highest index already there (an existing demonstration is never overwritten). The bag
holds

* ``pose_topic`` (geometry_msgs/PoseStamped) and ``wrench_topic``
  (geometry_msgs/WrenchStamped): the *paired samples*, one of each per sample with the
  same header stamp, at ``rate`` -- what ``lfd-learn`` reads. The node subscribes to the
  names as given (relative by default: ``franka/ee_pose`` in the node's namespace); the
  bag names them absolute (``/franka/ee_pose``), whatever the namespace;
* with ``record_raw``, every message as it arrived (CDR bytes, unvalidated, receive time
  on the node clock as the bag time, like ``ros2 bag record``) under ``raw_prefix``
  (default ``/raw/franka/ee_pose``, ``/raw/ft_sensor/wrench``), so that replaying the bag
  does not mix the raw streams into the paired topics;
* ``custom_data`` in metadata.yaml (keys as in the bundled example bags where they
  overlap): ``task``, ``rate_hz``, ``pose_topic``, ``wrench_topic``, ``frame`` (of the
  poses), ``wrench_frame``, ``start_time`` (UTC, ISO 8601), ``first_stamp_ns``,
  ``last_stamp_ns``, ``duration_s``, ``sample_count``, ``gap_count``, ``missed_samples``,
  ``rejected_pairs``, ``wrench_pairing``, ``dropped_pose_msgs``, ``dropped_wrench_msgs``,
  ``raw_topics``, ``pairing``, ``stop_reason``.

Pairing rule (:class:`PairSampler`)
-----------------------------------
Sampling runs on the *header stamps* of the poses, i.e. on the clock of the publisher
(simulated time for the sim, the robot's clock on hardware) -- not on when this node
happens to run, so it is deterministic under load and needs no ``use_sim_time``:

1. The sample grid is ``G_k = G_0 + k / rate``, ``G_0`` the stamp of the first valid pose
   received after ``start`` (DDS reception time: poses still queued from before are
   not recorded). A pose is sampled when its stamp is the first to reach the next grid
   point (with a 1 kHz publisher and 100 Hz: every 10th pose, stamp within 1 ms after
   G_k). A pose that passes several grid points at once leaves those as *missed* grid
   points; each such jump is one *gap*. A publisher that stops produces no sample (no
   stale duplicates); the samples so far stay.
2. The pose is paired with a wrench from the last ``wrench_buffer`` valid wrenches
   (``wrench_pairing``) by :func:`lfd_ros.core.pairing.pair_wrenches`, the rule
   ``lfd_ros.io.bags`` also applies to raw bags:

   * ``mean`` (default): the mean of the wrenches stamped in the sample period centred
     on the pose stamp, ``[t - T/2, t + T/2)``, ``T = 1 / rate``: a boxcar decimation of
     the F/T stream. Picking one 1 kHz sample in ten aliases everything above 50 Hz into
     the recording (on the simulated whiteboard the sliding pen's contact force
     chatters well above that: README). Final when a wrench stamped at or after
     ``t + T/2`` arrives, or a pose stamped more than ``T/2 + max_pair_age`` later, or
     on stop. A period without a wrench (an F/T stream slower than ``rate``) falls back
     to ``closest``.
   * ``closest``: the wrench whose header stamp is closest to the pose stamp (earlier or
     later; ties: the earlier), final when a wrench stamped at or after the pose arrives,
     or a pose stamped more than ``max_pair_age`` later, or on stop.
3. If no wrench is within ``max_pair_age`` of the pose stamp (the closest one; for
   ``mean`` the nearest in the window, whatever the window's length) the sample is not
   written (rejected pair, counted); otherwise it is written with the *pose* stamp as
   the sample stamp (header and bag time).

Subscriptions use ``qos.RECORD`` (best effort like the publishers, deep queue, so a
briefly busy recorder loses no message). Messages with NaN/inf fields or a zero
quaternion are dropped (counted, warned at most once a second), never paired. With no
valid pose or wrench for ``stale_timeout`` seconds of wall time the node warns that the
publisher seems gone.

Demo sessions (a person at the arm, ILoSA-style): with ``start_distance`` > 0 a started
recording is *armed* and begins only once the TCP has moved that far from where it was;
with ``stop_when_still`` > 0 it ends by itself once the TCP has stayed within
``still_radius`` that long (:class:`lfd_ros.core.session.MotionGate`, on the pose
stamps). ``recorder/discard`` (Trigger) removes the last bag this node closed (refused
while recording). ``recorder/state`` (std_msgs/String, latched JSON): ``state``
(``idle``, ``armed``, ``recording``), ``task``, ``kept`` (bags in
``<demo_dir>/<task>``), ``last_bag``, ``discarded``; published at every change.

Stopping: ``recorder/stop``, SIGINT (Ctrl-C) or SIGTERM all end the recording at the
instant they arrive and close the bag (metadata.yaml written, so it is readable).
Messages received before that instant but still queued are processed first (at most
``stop_drain_timeout`` s of wall time), so a loaded machine does not cut the end of a
demonstration off; ``stop`` answers once the bag is closed. A second signal closes it
at once; any other exit closes it too (:func:`main`).
"""
import datetime
import json
import math
import os
import re
import shutil
import time
from collections import deque

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import String
from std_srvs.srv import Trigger

from lfd_ros.ros import qos
from lfd_ros.core.pairing import pair_wrenches
from lfd_ros.core.session import MotionGate
from lfd_ros.io.bags import POSE_TYPE, WRENCH_TYPE, DemoBagError, DemoBagWriter
from lfd_ros.ros.cdr import read_pose_stamped, read_wrench_stamped
from lfd_ros.ros.conversions import pose_from_values, wrench_from_values
from lfd_ros.ros.node import run_node
from lfd_ros.ros.parameters import ParamSpec, declare_parameters

__all__ = ['Recorder', 'PairSampler', 'next_demo_path', 'main', 'PARAMS']

NODE = 'recorder'
_NS = 1_000_000_000

PARAMS = {
    'demo_dir': ParamSpec('~/lfd_demos', 'root of the demonstration directories; bags go to '
                          '<demo_dir>/<task>/demo_NNN (NNN = the next free index; never '
                          'overwritten; ~ is expanded)'),
    'task': ParamSpec('watering', 'task name: sub-directory of demo_dir and "task" custom '
                      'data of the bag (lfd-learn takes the selection matrix from it)'),
    'rate': ParamSpec(100.0, 'sample rate of the paired pose + wrench samples [Hz] '
                      '(thesis 3.1: 100 Hz)', 1.0, 1000.0),
    'storage': ParamSpec('mcap', 'rosbag2 storage plugin of new bags',
                         choices=('mcap', 'sqlite3')),
    'record_raw': ParamSpec(True, 'also record every received pose/wrench message, unpaired, '
                            'under raw_prefix'),
    'raw_prefix': ParamSpec('/raw', 'prefix of the raw topics in the bag (raw poses on '
                            '<raw_prefix>/franka/ee_pose)'),
    'pose_topic': ParamSpec('franka/ee_pose', 'geometry_msgs/PoseStamped TCP pose to record '
                            '(frame base; a relative name resolves in the node\'s namespace); '
                            'the bag stores it as /<pose_topic>, where lfd-learn reads it'),
    'wrench_topic': ParamSpec('ft_sensor/wrench', 'geometry_msgs/WrenchStamped contact '
                              'wrench to record; stored in the bag as /<wrench_topic>'),
    'max_pair_age': ParamSpec(0.006, 'largest |pose stamp - wrench stamp| [s] of a written '
                              'pair (the learner\'s pair_tolerance reads bags with the same)',
                              0.0, 1.0),
    'wrench_buffer': ParamSpec(10000, 'most wrenches kept for pairing (older than any '
                               'pairing can use are dropped anyway; at least one sample '
                               'period of the F/T stream)', 1, 1000000),
    'wrench_pairing': ParamSpec('mean', "wrench of a sample: 'mean' over the sample period "
                                "centred on the pose stamp (anti-aliased decimation of the "
                                "F/T stream), or the 'closest' in stamp",
                                choices=('mean', 'closest')),
    'stale_timeout': ParamSpec(0.5, 'wall time [s] without a valid pose or wrench before '
                               'warning that its publisher is gone', 0.01, 3600.0),
    'stop_drain_timeout': ParamSpec(0.5, 'on stop / SIGINT / SIGTERM, wall time [s] to wait '
                                    'for queued poses stamped before the stop', 0.0, 10.0),
    'start_distance': ParamSpec(0.0, 'above 0: after start the recording begins only once '
                                'the TCP has moved this far from where it was (ILoSA: 5 mm) '
                                '[m]; 0 = at start', 0.0, 1.0),
    'stop_when_still': ParamSpec(0.0, 'above 0: the recording ends by itself once the TCP '
                                 'has stayed within still_radius this long after it began '
                                 '[s, pose stamps]; 0 = only on stop', 0.0, 3600.0),
    'still_radius': ParamSpec(0.002, 'the ball the TCP stays in to count as still [m]',
                              0.0, 1.0),
    'start_timeout': ParamSpec(5.0, 'start waits up to this long [s, wall time] for the '
                               'first pose and wrench when none has come yet (a publisher '
                               'still being discovered), then refuses', 0.0, 600.0),
}


def bag_topic(name):
    """The name a recorded topic has in the bag: absolute, whatever the node's namespace
    (``franka/ee_pose`` -> ``/franka/ee_pose``, the layout lfd-learn reads)."""
    return '/' + name.lstrip('/')


_DEMO_RE = re.compile(r'^demo_(\d+)$')


def next_demo_path(task_dir):
    """``<task_dir>/demo_NNN`` with NNN one above the highest existing index (000 if none)."""
    used = [int(m.group(1)) for m in map(_DEMO_RE.match, os.listdir(task_dir)) if m] \
        if os.path.isdir(task_dir) else []
    return os.path.join(task_dir, f'demo_{max(used, default=-1) + 1:03d}')


class PairSampler:
    """Stamp-grid sampling and pose/wrench pairing of the module docstring (no ROS inside).

    Feed valid poses and wrenches in arrival order; each call returns the samples that
    became final, as ``(t_ns, position (3,), quaternion wxyz (4,), wrench (6,))``.

    Parameters
    ----------
    rate : float
        Sample rate [Hz].
    max_pair_age : float
        Largest |pose stamp - wrench stamp| [s] of a pair.
    wrench_buffer : int
        Most wrenches kept (those older than any pairing can use are dropped anyway).
    pairing : {'closest', 'mean'}
        The wrench of a sample: the one closest in stamp, or the mean over the sample
        period centred on the pose stamp.
    """

    def __init__(self, rate, max_pair_age, wrench_buffer=64, pairing='closest'):
        if pairing not in ('closest', 'mean'):
            raise ValueError(f"pairing {pairing!r}: expected 'closest' or 'mean'")
        self.rate = float(rate)
        self.pairing = pairing
        self.max_pair_age_ns = int(round(max_pair_age * _NS))
        # the window [t - half, t + half) of 'mean'; 'closest' waits for a wrench at t
        self.half_ns = int(round(0.5 * _NS / self.rate)) if pairing == 'mean' else 0
        self.wrenches = deque(maxlen=int(wrench_buffer))  # (stamp_ns, wrench (6,))
        self.g0_ns = None      # stamp of the first sample: grid origin
        self.k_next = 0        # index of the next grid point to fill
        self.pending = deque()  # sampled poses waiting for their wrench: (t_ns, pos, quat)
        self.t_pose_max_ns = self.t_wrench_max_ns = -1
        self.n_samples = 0
        self.missed = 0        # grid points passed without a sample
        self.gaps = 0          # jumps over one or more grid points
        self.rejected = 0      # poses without a wrench within max_pair_age
        self.max_pair_dt_ns = 0
        self.t_first_ns = self.t_last_ns = None

    def _grid(self, k):
        return self.g0_ns + int(round(k * _NS / self.rate))

    def add_pose(self, t_ns, position, quat_wxyz):
        self.t_pose_max_ns = max(self.t_pose_max_ns, int(t_ns))
        out = self._finish_ready()
        if self.g0_ns is None:
            self.g0_ns = t_ns
        if t_ns < self._grid(self.k_next):
            return out  # between grid points (or older than the last sample): not sampled
        k = math.floor((t_ns - self.g0_ns) * self.rate / _NS)
        while self._grid(k + 1) <= t_ns:
            k += 1
        while k > self.k_next and self._grid(k) > t_ns:
            k -= 1
        if k > self.k_next:
            self.missed += k - self.k_next
            self.gaps += 1
        self.k_next = k + 1
        self.pending.append((int(t_ns), position, quat_wxyz))
        return out + self._finish_ready()

    def add_wrench(self, t_ns, wrench):
        self.wrenches.append((int(t_ns), wrench))
        self.t_wrench_max_ns = max(self.t_wrench_max_ns, int(t_ns))
        out = self._finish_ready()
        # keep by time what a pairing can still use (whatever the F/T rate: a 10 Hz window
        # spans 100 readings of a 1 kHz stream); wrench_buffer only caps the count
        t_ref = self.pending[0][0] if self.pending else self.t_pose_max_ns
        horizon = t_ref - self.half_ns - self.max_pair_age_ns
        w = self.wrenches
        while len(w) > 1 and w[0][0] < horizon:
            w.popleft()
        return out

    def flush(self):
        """Finish the poses still waiting for their wrench (on stop)."""
        out = []
        while self.pending:
            out += self._finish()
        return out

    def _finish_ready(self):
        """Finish the waiting poses whose wrench is final: a wrench stamped at or after
        the end of the window arrived, or a pose stamped ``max_pair_age`` past it (the
        wrench stream is late or gone)."""
        out = []
        while self.pending:
            t_end = self.pending[0][0] + self.half_ns
            if self.t_wrench_max_ns < t_end and \
                    self.t_pose_max_ns <= t_end + self.max_pair_age_ns:
                break
            out += self._finish()
        return out

    def _finish(self):
        t_ns, pos, quat = self.pending.popleft()
        if not self.wrenches:
            self.rejected += 1
            return []
        # the rule lfd_ros.io.bags applies to raw bags too ('closest': a zero-width window)
        stamps = np.fromiter((t for t, _ in self.wrenches), np.int64, len(self.wrenches))
        wrench, dt = pair_wrenches(stamps, [w for _, w in self.wrenches], t_ns, self.half_ns)
        wrench, dt = wrench[0], int(dt[0])
        if dt > self.max_pair_age_ns:
            self.rejected += 1
            return []
        self.max_pair_dt_ns = max(self.max_pair_dt_ns, dt)
        self.n_samples += 1
        if self.t_first_ns is None:
            self.t_first_ns = t_ns
        self.t_last_ns = t_ns
        return [(t_ns, pos, quat, wrench)]


class _Stream:
    """Arrival bookkeeping of one input topic (for the stale-publisher warning)."""

    def __init__(self, topic):
        self.topic = topic
        self.last_rx = time.monotonic()  # wall time of the last *valid* message
        self.warned = False
        self.n_invalid = 0
        self.n_valid = 0                 # valid messages since the node started
        self.frame_id = ''


class Recorder(Node):
    """The ``recorder`` node (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(NODE, **kwargs)
        self.p = declare_parameters(self, PARAMS)
        # the subscriptions take the names as given (relative: in the node's namespace);
        # the bag stores them absolute (bag_topic)
        self._pose_topic = bag_topic(self.p['pose_topic'])
        self._wrench_topic = bag_topic(self.p['wrench_topic'])
        self._pose = _Stream(self._pose_topic)
        self._wrench = _Stream(self._wrench_topic)
        self._writer = None     # DemoBagWriter of the recording in progress
        self._sampler = None    # its PairSampler
        self._started = None
        self._rx_start_ns = 0       # system time of start: messages received before are not
        self._stopping = None       # (system time ns, reason, monotonic s, Future) on stop
        # Raw subscriptions: the CDR bytes go to the bag as they are, then get decoded.
        # The EventsExecutor cannot pass the message info (it fails with a SystemError for
        # callbacks that take it): its callbacks stamp reception at processing time; the
        # drain on stop takes the queued messages with their DDS reception time.
        self._subs = (
            (self.create_subscription(PoseStamped, self.p['pose_topic'],
                                      lambda data: self._on_pose(data, None),
                                      qos.RECORD, raw=True), self._on_pose),
            (self.create_subscription(WrenchStamped, self.p['wrench_topic'],
                                      lambda data: self._on_wrench(data, None),
                                      qos.RECORD, raw=True), self._on_wrench))
        self.create_service(Trigger, '~/start', self._on_start)
        self.create_service(Trigger, '~/stop', self._on_stop)
        self.create_service(Trigger, '~/discard', self._on_discard)
        self._gate = None           # MotionGate of the recording in progress
        self._last_bag = None       # the bag this node closed last (what discard removes)
        self._n_discarded = 0
        self._pub_state = self.create_publisher(String, '~/state', qos.LATCHED)
        self._publish_state()
        self.create_timer(0.1, self._watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._warm_up()
        self.get_logger().info(
            f'ready: {self._pose_topic} + {self._wrench_topic} -> '
            f'{os.path.expanduser(self.p["demo_dir"])}/<task>/demo_NNN; '
            'call ~/start and ~/stop')

    @staticmethod
    def _warm_up():
        """Write one throw-away sample, so rosbags builds its serialisers now and not
        during the first samples of a recording."""
        import tempfile
        with tempfile.TemporaryDirectory(prefix='lfd_recorder_') as d:
            with DemoBagWriter(os.path.join(d, 'warm_up')) as w:
                w.write_sample(0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(6))

    @property
    def recording(self):
        return self._writer is not None

    # ------------------------------------------------------------------ inputs
    def _raw_topic(self, topic):
        return self.p['raw_prefix'].rstrip('/') + '/' + topic.lstrip('/')

    def _in_recording(self, info):
        """Was this message received (by DDS, system clock) while recording?

        Messages still queued from before ``start`` are not recorded; the first one
        received after a stop request ends the drain (see :meth:`begin_stop`). ``info``
        None (the executor's path): the processing time stands for the reception time.
        """
        if self._writer is None:
            return False
        rx = info.get('received_timestamp', 0) if isinstance(info, dict) else 0
        rx = rx or time.time_ns()  # an rmw that does not fill it: processing time
        if rx < self._rx_start_ns:
            return False
        if self._stopping is not None and rx >= self._stopping[0]:
            self._complete_stop()
            return False
        return True

    def _on_pose(self, data, info):
        recording = self._in_recording(info)
        try:    # by hand, not deserialize_message: the 1 kHz stream's cost (docs/performance.md)
            sec, nsec, frame_id, values = read_pose_stamped(data)
            pos, quat = pose_from_values(values)
        except (ValueError, TypeError) as exc:
            if recording and self._gate.moving and self.p['record_raw']:
                self._write_raw(self._pose_topic, data)
            self._invalid(self._pose, exc, recording)
            return
        self._pose.frame_id = frame_id
        self._fresh(self._pose)
        if not recording:
            return
        t_ns = sec * 1_000_000_000 + nsec
        event = self._gate.update(t_ns / _NS, pos)
        if not self._gate.moving:                   # armed: waiting for the motion
            return
        if self.p['record_raw']:
            self._write_raw(self._pose_topic, data)
        self._write(self._sampler.add_pose(t_ns, pos, quat))
        if event == 'moved' and self.p['start_distance'] > 0.0:
            self.get_logger().info(f"the TCP moved {self.p['start_distance'] * 1e3:g} mm: "
                                   f'recording into {self._writer.path}')
            self._publish_state()
        elif event == 'still':
            reason = f"still for {self.p['stop_when_still']:g} s"
            if self._stopping is not None:          # a stop is draining: it ends now
                self._stopping = (*self._stopping[:1], reason, *self._stopping[2:])
                self._complete_stop()
            else:
                self.finish_recording(reason)

    def _write_raw(self, topic, data):
        self._writer.write_raw(self._raw_topic(topic), data, self.get_clock().now().nanoseconds)

    def _on_wrench(self, data, info):
        recording = self._in_recording(info) and self._gate.moving
        if recording and self.p['record_raw']:
            self._write_raw(self._wrench_topic, data)
        try:
            sec, nsec, frame_id, values = read_wrench_stamped(data)
            wrench = wrench_from_values(values)
        except (ValueError, TypeError) as exc:
            self._invalid(self._wrench, exc, recording)
            return
        self._wrench.frame_id = frame_id
        self._fresh(self._wrench)
        if recording:
            self._write(self._sampler.add_wrench(sec * 1_000_000_000 + nsec, wrench))

    def _write(self, samples):
        for t_ns, pos, quat, wrench in samples:
            self._writer.write_sample(t_ns, pos, quat, wrench)

    def _invalid(self, stream, exc, recording):
        stream.n_invalid += recording
        self.get_logger().warning(f'{stream.topic}: malformed message dropped ({exc}); '
                                  f'{stream.n_invalid} in this recording',
                                  throttle_duration_sec=1.0)

    def _fresh(self, stream):
        stream.n_valid += 1
        stream.last_rx = time.monotonic()
        if stream.warned:
            stream.warned = False
            self.get_logger().info(f'{stream.topic}: messages again')

    def _watchdog(self):
        if not self.recording:
            return
        now = time.monotonic()
        if self._stopping is not None and now - self._stopping[2] > \
                self.p['stop_drain_timeout']:
            self._complete_stop()
            return
        for s in (self._pose, self._wrench):
            age = now - s.last_rx
            if age > self.p['stale_timeout'] and not s.warned:
                s.warned = True
                self.get_logger().warning(
                    f'{s.topic}: no valid message for {age:.2f} s -- publisher gone? '
                    f'No new samples until it is back; the {self._sampler.n_samples} '
                    f'samples so far stay in {self._writer.path}')

    # ------------------------------------------------------------------ services
    def _on_start(self, request, response):
        if self.recording:
            response.success = False
            response.message = (f'already recording to {self._writer.path} '
                                f'({self._sampler.n_samples} samples); call stop first')
            return response
        missing = self._await_streams(self.get_parameter('start_timeout').value)
        if missing:
            response.success = False
            response.message = (f'cannot start recording: no {" and no ".join(missing)} '
                                'received yet (is the robot or the simulation running, and '
                                'are the topics the ones it publishes?)')
            self.get_logger().error(response.message)
            return response
        try:
            path = self.start_recording()
        except (OSError, ValueError, DemoBagError) as exc:
            response.success = False
            response.message = f'cannot start recording: {exc}'
            self.get_logger().error(response.message)
            return response
        response.success = True
        response.message = f'recording to {path} at {self._sampler.rate:g} Hz'
        return response

    def _on_stop(self, request, response):
        if not self.recording or self._stopping is not None:
            response.success = False
            response.message = 'not recording' if not self.recording else 'already stopping'
            return response
        response.message = self.begin_stop('stopped by service').result()
        response.success = True
        return response

    def _drain(self, fut):
        """Take the queued messages here, on the stop's call, until ``fut`` (the stop) is
        done: at the first message received after the stop request, or after
        ``stop_drain_timeout`` s.

        A coroutine service that awaits the drain needs rclpy's Python executor, whose
        wait set costs about five times the CPU per 1 kHz message of the EventsExecutor
        (docs/performance.md); the EventsExecutor runs no coroutines, so the stop takes
        the subscriptions' messages itself, as an executor does, with their reception
        time (the executor then finds nothing left for their events)."""
        deadline = time.monotonic() + self.p['stop_drain_timeout']
        while not fut.done():
            if not self._take_queued(fut.done):
                if time.monotonic() > deadline:
                    self._complete_stop()
                    return
                time.sleep(2e-4)      # DDS's threads fill the queues meanwhile

    def _take_queued(self, done=lambda: False):
        """Take one queued message of each subscription, if any, and handle it as the
        executor would (with its DDS reception time); stops early once ``done()``.
        Returns whether any was taken."""
        took = False
        for sub, callback in self._subs:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is not None:
                took = True
                callback(*taken)
                if done():
                    break
        return took

    def _await_streams(self, timeout):
        """Before a start: wait up to ``timeout`` s for a first valid pose and wrench
        (taking the queued messages here, as :meth:`_drain` does). Returns the topics
        still without one."""
        deadline = time.monotonic() + timeout

        def missing():
            return [s.topic for s in (self._pose, self._wrench) if s.n_valid == 0]
        while missing() and time.monotonic() < deadline:
            if not self._take_queued():
                time.sleep(1e-3)
        return missing()

    def begin_stop(self, reason):
        """Stop now: messages received before this instant still get recorded.

        Messages already queued (received by DDS while this node was busy) are processed
        first; the bag is closed at the first message received after the stop request
        (DDS reception time, system clock), or after ``stop_drain_timeout`` s of wall time.
        Returns a Future whose result is the summary line.
        """
        fut = Future()
        if not self.recording:
            fut.set_result('not recording')
            return fut
        if self._stopping is not None:
            return self._stopping[3]
        self.p['stop_drain_timeout'] = self.get_parameter('stop_drain_timeout').value
        self._stopping = (time.time_ns(), reason, time.monotonic(), fut)
        if self.p['stop_drain_timeout'] <= 0.0:
            self._complete_stop()
        else:
            self._drain(fut)
        return fut

    def _complete_stop(self):
        _, reason, _, fut = self._stopping
        fut.set_result(self.finish_recording(reason))

    def start_recording(self):
        """Open the next ``demo_NNN`` bag; returns its path."""
        self.p.update({k: self.get_parameter(k).value for k in
                       ('demo_dir', 'task', 'rate', 'storage', 'record_raw', 'raw_prefix',
                        'max_pair_age', 'stale_timeout', 'wrench_pairing', 'start_distance',
                        'stop_when_still', 'still_radius')})
        task = self.p['task'].strip()
        if not task or os.sep in task or task in ('.', '..'):
            raise ValueError(f'task {task!r}: expected a plain name')
        task_dir = os.path.join(os.path.expanduser(self.p['demo_dir']), task)
        os.makedirs(task_dir, exist_ok=True)
        rate = float(self.p['rate'])
        self._started = datetime.datetime.now(datetime.timezone.utc).isoformat()
        custom = {'task': task, 'rate_hz': f'{rate:g}', 'pose_topic': self._pose_topic,
                  'wrench_topic': self._wrench_topic,
                  'frame': self._pose.frame_id or 'base',
                  'wrench_frame': self._wrench.frame_id or 'base',
                  'start_time': self._started, 'recorder': 'lfd_recorder',
                  'wrench_pairing': self.p['wrench_pairing'],
                  'pairing': ('first pose at/after each 1/rate grid point of the pose stamps + '
                              + ('mean wrench over [t - 1/(2 rate), t + 1/(2 rate)), else the '
                                 if self.p['wrench_pairing'] == 'mean' else '')
                              + f'wrench closest in stamp, |dt| <= '
                              f'{self.p["max_pair_age"]:g} s; sample stamp = pose stamp')}
        for _ in range(100):  # another recorder may take the same index: try the next
            path = next_demo_path(task_dir)
            try:
                writer = DemoBagWriter(path, storage=self.p['storage'], custom_data=custom,
                                       pose_topic=self._pose_topic,
                                       wrench_topic=self._wrench_topic,
                                       frame_id=custom['frame'])
                break
            except DemoBagError:
                if not os.path.exists(path):
                    raise
        else:
            raise OSError(f'{task_dir}: no free demo_NNN name')
        if self.p['record_raw']:
            raw = [self._raw_topic(t) for t in (self._pose_topic, self._wrench_topic)]
            writer.add_raw_topic(raw[0], POSE_TYPE)
            writer.add_raw_topic(raw[1], WRENCH_TYPE)
            writer.set_custom_data('raw_topics', ','.join(raw))
        self._sampler = PairSampler(rate, self.p['max_pair_age'], self.p['wrench_buffer'],
                                    self.p['wrench_pairing'])
        for s in (self._pose, self._wrench):  # a publisher dead before start: warn at once
            s.warned = False
            s.n_invalid = 0
        self._gate = MotionGate(self.p['start_distance'], self.p['still_radius'],
                                self.p['stop_when_still'])
        self._writer = writer
        self._rx_start_ns = time.time_ns()
        self.get_logger().info(f'recording to {path} at {rate:g} Hz' + (
            f", from when the TCP has moved {self.p['start_distance'] * 1e3:g} mm"
            if self.p['start_distance'] > 0.0 else ''))
        self._publish_state()
        return path

    def finish_recording(self, reason):
        """Close the bag (idempotent); returns the summary line (path + counts)."""
        writer, smp = self._writer, self._sampler
        if writer is None:
            return 'not recording'
        self._write(smp.flush())
        self._writer = None
        self._stopping = None
        dur = 0.0 if smp.t_first_ns is None else (smp.t_last_ns - smp.t_first_ns) / _NS
        counts = {'sample_count': smp.n_samples, 'gap_count': smp.gaps,
                  'missed_samples': smp.missed, 'rejected_pairs': smp.rejected,
                  'dropped_pose_msgs': self._pose.n_invalid,
                  'dropped_wrench_msgs': self._wrench.n_invalid,
                  'duration_s': f'{dur:.6f}', 'stop_reason': reason,
                  'frame': self._pose.frame_id or 'base',
                  'wrench_frame': self._wrench.frame_id or 'base'}
        if smp.t_first_ns is not None:
            counts['first_stamp_ns'] = smp.t_first_ns
            counts['last_stamp_ns'] = smp.t_last_ns
        for k, v in counts.items():
            writer.set_custom_data(k, v)
        writer.close()
        self._last_bag = writer.path
        summary = (f'{writer.path}: {smp.n_samples} samples over {dur:.3f} s, '
                   f'{smp.gaps} gap(s) ({smp.missed} missed samples), '
                   f'{smp.rejected} rejected pairs, dropped malformed messages: '
                   f'{self._pose.n_invalid} pose, {self._wrench.n_invalid} wrench; '
                   f'max pair |dt| {smp.max_pair_dt_ns / 1e6:.3f} ms ({reason})')
        if smp.n_samples == 0:  # (rclpy: one severity per logging call site)
            self.get_logger().warning('closed ' + summary)
        else:
            self.get_logger().info('closed ' + summary)
        self._publish_state()
        return summary

    # ------------------------------------------------------------------ demo sessions
    def _task_dir(self):
        return os.path.join(os.path.expanduser(self.p['demo_dir']), self.p['task'].strip())

    def kept(self):
        """The demonstrations in ``<demo_dir>/<task>`` (bags: directories with a
        metadata.yaml), sorted."""
        d = self._task_dir()
        if not os.path.isdir(d):
            return []
        return sorted(e for e in os.listdir(d) if os.path.isfile(
            os.path.join(d, e, 'metadata.yaml')))

    def _publish_state(self):
        state = 'idle'
        if self.recording:
            state = 'recording' if self._gate.moving else 'armed'
        try:
            kept = len(self.kept())
        except OSError:
            kept = -1
        self._pub_state.publish(String(data=json.dumps({
            'state': state, 'task': self.p['task'], 'kept': kept,
            'last_bag': self._last_bag or '', 'discarded': self._n_discarded})))

    def _on_discard(self, request, response):
        response.success = False
        if self.recording:
            response.message = f'recording to {self._writer.path}: stop first'
            return response
        path = self._last_bag
        if not path or not os.path.isdir(path):
            response.message = 'nothing to discard (no demonstration recorded since start, ' \
                'or it is gone already)'
            return response
        try:
            shutil.rmtree(path)
        except OSError as exc:
            response.message = f'cannot remove {path}: {exc}'
            return response
        self._last_bag = None
        self._n_discarded += 1
        response.success = True
        response.message = f'discarded {path}; {len(self.kept())} kept in {self._task_dir()}'
        self.get_logger().info(response.message)
        self._publish_state()
        return response

    def on_exit(self):
        """At shutdown (lfd_ros.ros.node): close a bag still open."""
        self.finish_recording('shutdown')   # no-op when already closed

    def destroy_node(self):
        self.finish_recording('node shut down')
        return super().destroy_node()


def main(args=None):
    """Spin the recorder (:func:`lfd_ros.ros.node.run_node`): SIGINT/SIGTERM call
    :meth:`Recorder.begin_stop`, and the node spins on until the bag is closed (at most
    ``stop_drain_timeout`` s); a second signal closes it at once (:meth:`Recorder.on_exit`).
    EventsExecutor (the ``stop`` service drains the queues itself, :meth:`Recorder._drain`)."""
    run_node(Recorder, args, name=NODE)


if __name__ == '__main__':
    main()
