"""Lockstep synchronisation: a tick waits for what the previous simulation step published.

Pure Python (no rclpy). In lockstep the simulated clock runs as fast as the sim and the
controller can step, so a tick may come before the F/T reading of the previous step
(an asynchronous F/T path) or before the playback has sent the setpoint for its time;
such a tick is deferred, at most a wall-clock timeout, and runs when what it waits for
arrives (docs/controller.md, "Lockstep sync"). Two kinds of time: ``t`` [s] on the
controller clock (joint-state stamps), and wall time [s] from the ``clock`` callable.
"""
import time

__all__ = ['LockstepSync']


class LockstepSync:
    """Defers ticks that would run ahead of the F/T stream or the setpoint stream.

    Parameters
    ----------
    tick : callable
        ``tick(state)``: runs the tick of a joint state (whatever the caller passes in).
    period : float
        Nominal control period [s].
    ft_timeout, setpoint_timeout : float
        Longest wait [s, wall time] for the F/T reading / the next setpoint; 0 = never.
    ft : LatestBefore
        The F/T samples (:class:`lfd_ros.core.control.setpoints.LatestBefore`).
    pose_watch : StreamWatchdog
        The pose stream's watchdog (the reference is known until ``known_until``).
    arrival : bool
        Arrival timing: the setpoint is due at the newest send stamp + ``gap`` times the
        stream's smallest stamp spacing + two ticks (an unstamped stream is never waited
        for); ``gap`` starts at 1 and doubles after each timeout (at most 64).
    clock : callable
        Wall time [s] (default ``time.monotonic``).

    Attributes
    ----------
    started : bool
        Set by the caller at its first joint state; before it no tick waits.
    ft_stream : bool
        The caller subscribes to the F/T stream (set by the caller).
    counts : dict
        ``ft_sync_waits``, ``ft_sync_timeouts``, ``setpoint_sync_waits``,
        ``setpoint_sync_timeouts``.
    """

    def __init__(self, tick, period, ft_timeout, setpoint_timeout, ft, pose_watch,
                 arrival=False, clock=time.monotonic):
        self.tick = tick
        self.dt = float(period)
        self.ft_timeout = float(ft_timeout)
        self.setpoint_timeout = float(setpoint_timeout)
        self.ft = ft
        self.pose_watch = pose_watch
        self.arrival = bool(arrival)
        self.clock = clock
        self.started = False
        self.ft_stream = False
        self.idle = False            # a setpoint wait timed out: none until a new setpoint
        # arrival timing: the newest pose setpoint's send stamp [s] and the stamps'
        # smallest spacing [s] (the publisher's period, whatever a late send skipped)
        self.sent = self.spacing = None
        self.gap = 1.0
        # (joint state, its stamp [s], wall time [s], 'ft' | 'setpoint'): a deferred tick
        self.deferred = None
        self.counts = dict.fromkeys(('ft_sync_waits', 'ft_sync_timeouts',
                                     'setpoint_sync_waits', 'setpoint_sync_timeouts'), 0)

    @property
    def enabled(self):
        return self.ft_timeout > 0.0 or self.setpoint_timeout > 0.0

    def _limit(self, reason):
        return self.ft_timeout if reason == 'ft' else self.setpoint_timeout

    # -- the decision -------------------------------------------------------------------
    def setpoints_behind(self, t):
        """The pose stream is behind a tick at ``t`` [s]: past the time its reference is
        known until (stamp timing), or past the next setpoint's time (arrival timing)."""
        if not self.arrival:
            return self.pose_watch.known_until < t
        return self.spacing is not None and \
            t > self.sent + self.gap * self.spacing + 2.0 * self.dt

    def wait_reason(self, t):
        """'ft', 'setpoint' or None: what a tick at ``t`` [s] waits for."""
        if not self.started:
            return None
        if self.ft_timeout > 0.0 and self.ft_stream:
            # the stream runs, one reading behind: wait (a dead one is not waited for)
            if 1.5 * self.dt < t - self.ft.newest_stamp() <= 3.5 * self.dt:
                return 'ft'
        w = self.pose_watch
        if (self.setpoint_timeout > 0.0 and w.active and not self.idle
                and self.setpoints_behind(t) and t <= w.known_until + w.timeout):
            return 'setpoint'
        return None

    # -- events -------------------------------------------------------------------------
    def on_state(self, state, t):
        """A joint state stamped ``t`` [s]: tick it now or defer it. A deferred tick runs
        first unless ``state`` is the same state re-sent (the lockstep sim re-sends a
        state it got no command for) within the wait's timeout."""
        if self.deferred is not None:
            old, t_old, since, reason = self.deferred
            if t == t_old and self.clock() - since <= self._limit(reason):
                return                   # the state it waits on again: wait on
            self.deferred = None
            self._timed_out(reason)
            self.tick(old)
        if self.enabled:
            self._defer_or_tick(state, t)
        else:
            self.tick(state)

    def on_pose_setpoint(self, sent):
        """A pose setpoint stamped ``sent`` [s] came (after the reference has it)."""
        if self.arrival and sent > 0.0 and (self.sent is None or sent > self.sent):
            if self.sent is not None:
                gap = sent - self.sent
                self.spacing = gap if self.spacing is None else min(self.spacing, gap)
            self.sent = sent
        self.idle = False
        self.resume('setpoint')

    def resume(self, reason):
        """A message of kind ``reason`` ('ft' or 'setpoint') came: a tick deferred for it
        runs once what it waits for is there or the wait timed out."""
        if self.deferred is None or self.deferred[3] != reason:
            return
        state, t, since, _ = self.deferred
        timed_out = self.clock() - since > self._limit(reason)
        ready = (self.ft.newest_stamp() >= t - 1.5 * self.dt if reason == 'ft'
                 else not self.setpoints_behind(t))
        if timed_out or ready:
            self.deferred = None
            self._timed_out(reason, timed_out)
            self._defer_or_tick(state, t)

    def clock_jumped(self):
        """The controller clock jumped back: forget the setpoint stamps."""
        self.sent = self.spacing = None

    def _defer_or_tick(self, state, t):
        reason = self.wait_reason(t)
        if reason is None:
            self.tick(state)
            return
        self.counts[f'{reason}_sync_waits'] += 1
        self.deferred = (state, t, self.clock(), reason)

    def _timed_out(self, reason, timed_out=True):
        if timed_out:
            self.counts[f'{reason}_sync_timeouts'] += 1
            if reason == 'setpoint':
                self.idle = True
                if self.arrival and self.gap < 48.0:
                    self.gap *= 2.0
