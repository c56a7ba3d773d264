"""The controller's reference: setpoint streams placed by stamp or by arrival, rendered per tick.

Pure numpy (no rclpy): :class:`lfd_ros.nodes.controller.ControllerNode` feeds it the
parsed setpoints and samples it once per tick; the rules are in docs/controller.md
("Reference handling"). Every time here is seconds on the controller clock (the
joint-state stamps), passed in by the caller.

Streams: pose (position (3,) [m] + quaternion (w, x, y, z)), desired wrench (6,) [N, Nm]
(zero when it runs out), stiffness (6, 6) [N/m, Nm/rad] (no header: placed with the
newest pose), constraint frame R_c (w, x, y, z) (rendered into the law's frame array).
"""
import numpy as np

from lfd_ros.core.control.setpoints import DROPPED, RESTAMPED, SetpointTrack
from lfd_ros.core.control.watchdog import StreamWatchdog

__all__ = ['ArrivalPlacer', 'Reference']


class ArrivalPlacer:
    """Arrival timing: where a setpoint arriving at ``t`` [s] is placed.

    One ramp after the later of ``t`` and the previous setpoint's place of the same
    stream, at most two ramps after ``t``: regular arrivals land at ``t + ramp``; pairs
    and bursts (a publisher that got the CPU late) are spread one ramp apart instead of
    collapsing onto one time, so the rendered reference keeps moving, and the lag stays
    below two ramps. A previous place more than two ramps ahead (a clock jump back) is
    forgotten.
    """

    def __init__(self, ramp):
        self.ramp = float(ramp)      # [s]
        self._last = {}              # stream key -> place of its newest setpoint [s]

    def place(self, key, t):
        """The place [s] of a setpoint of stream ``key`` arriving at ``t`` [s]."""
        ramp = self.ramp
        last = self._last.get(key)
        stamp = t + ramp if last is None or last > t + 2.0 * ramp else \
            min(max(t, last) + ramp, t + 2.0 * ramp)
        self._last[key] = stamp
        return stamp


class Reference:
    """Pose, wrench, stiffness and constraint-frame setpoints, placed, watched and rendered.

    Parameters
    ----------
    k_default : array-like, shape (6, 6)
        Stiffness held before the first stiffness setpoint [N/m, Nm/rad].
    frame_out : ndarray, shape (4,)
        The law's constraint frame (w, x, y, z), written in place while frame setpoints
        stream (a bound C tick reads that array); its value now is the default frame.
    arrival : bool
        Arrival timing (headers ignored, :class:`ArrivalPlacer`) instead of stamp timing.
    arrival_ramp, max_extrapolation, max_gap, stamp_tolerance : float
        [s]: the ``interpolation.*`` parameters (:class:`SetpointTrack`; no
        extrapolation with arrival timing, and never for the stiffness).
    timeout : float
        Watchdog timeout [s] of every stream (:class:`StreamWatchdog`).
    frame_default : array-like, shape (4,), optional
        The frame held before the first frame setpoint (default: ``frame_out``'s value).

    Attributes
    ----------
    pos, quat, wrench, k, frame : SetpointTrack
        The tracks; their ``value`` buffers are what :meth:`sample` fills.
    counts : dict
        Setpoint counters: ``setpoints_pose``, ``setpoints_frame``, ``restamped_setpoints``,
        ``dropped_setpoints``, ``late_setpoints`` (pose placed before it arrived),
        ``late_frames``, ``watchdog_trips``, ``wrench_timeouts``, ``frame_timeouts``.
    """

    def __init__(self, k_default, frame_out, *, arrival=False, arrival_ramp=0.01,
                 max_extrapolation=0.02, max_gap=0.1, stamp_tolerance=1.0, timeout=0.1,
                 frame_default=None):
        # arrival timing: no extrapolation (arrival intervals jitter: a short one would be
        # a steep segment to extrapolate)
        ip = dict(max_extrapolation=0.0 if arrival else max_extrapolation,
                  max_gap=max_gap, stamp_tolerance=stamp_tolerance)
        self.pos = SetpointTrack((3,), **ip)
        self.quat = SetpointTrack((4,), quaternion=True, **ip)
        self.wrench = SetpointTrack((6,), **ip)
        # stiffness is held, never extrapolated (an extrapolated K could leave the PSD cone)
        self.k = SetpointTrack((6, 6), **dict(ip, max_extrapolation=0.0))
        self.frame = SetpointTrack((4,), quaternion=True, **ip)
        self.wrench.reset(np.zeros(6))
        self.k.reset(k_default)
        self.frame_out = frame_out
        self.frame.reset(frame_out if frame_default is None else frame_default)
        self.placer = ArrivalPlacer(arrival_ramp) if arrival else None
        self.pose_watch = StreamWatchdog(timeout)
        self.wrench_watch = StreamWatchdog(timeout)
        self.frame_watch = StreamWatchdog(timeout)
        self.counts = dict.fromkeys(
            ('setpoints_pose', 'setpoints_frame', 'restamped_setpoints', 'dropped_setpoints',
             'late_setpoints', 'late_frames', 'watchdog_trips', 'wrench_timeouts',
             'frame_timeouts'), 0)

    @property
    def arrival(self):
        return self.placer is not None

    def set_timeout(self, timeout):
        """The watchdog timeout [s] of every stream."""
        for w in (self.pose_watch, self.wrench_watch, self.frame_watch):
            w.timeout = float(timeout)

    # -- input ------------------------------------------------------------------------
    def _place(self, key, stamp, values, t_now, late=None):
        """Push ``values`` ((track, value) pairs) of one setpoint stamped ``stamp`` [s]
        arriving at ``t_now`` [s]: at its arrival place (arrival timing) or its stamp
        (restamped and dropped ones counted, and under ``late`` one placed before it
        arrived: the publisher's look-ahead is too short for the transport)."""
        if self.placer is not None:
            place = self.placer.place(key, t_now)
            for track, value in values:
                track.push(place, value, t_now)
            return
        status = [track.push(stamp, value, t_now) for track, value in values][0]
        if status == RESTAMPED:
            self.counts['restamped_setpoints'] += 1
        elif status == DROPPED:
            self.counts['dropped_setpoints'] += 1
        if late is not None and status != RESTAMPED and stamp < t_now:
            self.counts[late] += 1

    def push_pose(self, stamp, position, quaternion, t_now):
        """A pose setpoint (stamp [s], position [m], quaternion (w, x, y, z)); True if the
        pose stream was not active before (it is now)."""
        self._place('pose', stamp, ((self.pos, position), (self.quat, quaternion)), t_now,
                    'late_setpoints')
        started = not self.pose_watch.active
        self.pose_watch.feed(t_now, self.pos.newest_stamp)
        self.counts['setpoints_pose'] += 1
        return started

    def push_wrench(self, stamp, wrench, t_now):
        """A desired wrench setpoint (stamp [s], (6,) [N, Nm], base axes)."""
        self._place('wrench', stamp, ((self.wrench, wrench),), t_now)
        self.wrench_watch.feed(t_now, self.wrench.newest_stamp)

    def push_frame(self, stamp, quaternion, t_now):
        """A constraint frame R_c (stamp [s], (w, x, y, z)), rendered by stamp as the pose."""
        self._place('frame', stamp, ((self.frame, quaternion),), t_now, 'late_frames')
        self.frame_watch.feed(t_now, self.frame.newest_stamp)
        self.counts['setpoints_frame'] += 1

    def push_stiffness(self, k, t_now):
        """A stiffness setpoint (6, 6) (no header): at the place of the newest pose
        setpoint, the one published just before it (its arrival before any pose); with
        arrival timing at its own arrival place, as the pose that came with it."""
        if self.placer is not None:
            self.k.push(self.placer.place('k', t_now), k, t_now)
            return
        stamp = self.pos.newest_stamp if self.pose_watch.active else None
        self.k.push(t_now if stamp is None else stamp, k, t_now)

    # -- holding ------------------------------------------------------------------------
    def hold(self, position, quaternion):
        """Drop the pose and wrench setpoints: hold ``position`` [m], ``quaternion`` (w, x,
        y, z) (the measured pose) with zero desired wrench."""
        self.pos.reset(position)
        self.quat.reset(quaternion)
        self.wrench.reset(np.zeros(6))
        self.pose_watch.stop()
        self.wrench_watch.stop()

    def reset_frame(self, quaternion):
        """Drop the constraint-frame setpoints and hold ``quaternion`` (w, x, y, z)."""
        self.frame.reset(quaternion)
        self.frame_out[:] = self.frame.held
        self.frame_watch.stop()

    # -- the tick -----------------------------------------------------------------------
    def expire(self, t, position, quaternion):
        """The watchdogs at a tick at ``t`` [s] (measured pose ``position``, ``quaternion``).

        A stale pose stream holds the measured pose with zero wrench (:meth:`hold`); a stale
        wrench stream drops to zero wrench; the frame is rendered into ``frame_out`` and a
        stale frame stream holds the frame rendered now. Returns how far [s] the clock was
        past the pose reference if the pose watchdog tripped, else None.
        """
        tripped = None
        if self.pose_watch.expired(t):
            tripped = t - self.pose_watch.known_until
            self.counts['watchdog_trips'] += 1
            self.hold(position, quaternion)
        if self.wrench_watch.expired(t):
            self.wrench_watch.stop()
            self.wrench.reset(np.zeros(6))
            self.counts['wrench_timeouts'] += 1
        if self.frame_watch.active:
            self.frame_out[:] = self.frame.sample(t)
            if self.frame_watch.expired(t):
                self.counts['frame_timeouts'] += 1
                self.reset_frame(self.frame_out)
        return tripped

    def sample(self, t, twist=None, accel=None):
        """Rendered (position, quaternion, wrench, stiffness) at ``t`` [s] (the tracks'
        buffers); ``twist`` / ``accel`` (6,), if given, receive the pose's velocity [m/s,
        rad/s] and acceleration [m/s^2, rad/s^2] (base axes; zero while holding)."""
        out = (self.pos.sample(t), self.quat.sample(t), self.wrench.sample(t),
               self.k.sample(t))
        if twist is not None:
            twist[:3] = self.pos.velocity
            twist[3:] = self.quat.velocity
        if accel is not None:
            accel[:3] = self.pos.acceleration
            accel[3:] = self.quat.acceleration
        return out
