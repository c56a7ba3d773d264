"""core/control/lockstep.py: the wait decision over scripted stamp sequences, a fake clock."""
import numpy as np
import pytest

from lfd_ros.core.control.lockstep import LockstepSync
from lfd_ros.core.control.setpoints import LatestBefore
from lfd_ros.core.control.watchdog import StreamWatchdog

DT = 0.001


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def make(ft_timeout=0.0, setpoint_timeout=0.5, arrival=False):
    ticks, clock = [], Clock()
    watch = StreamWatchdog(0.1)
    ft = LatestBefore(6, min_age=0.5 * DT)
    sync = LockstepSync(ticks.append, DT, ft_timeout, setpoint_timeout, ft, watch,
                        arrival=arrival, clock=clock)
    sync.started = True
    return sync, ticks, clock, watch, ft


def test_a_tick_past_the_newest_setpoint_waits_for_the_next():
    sync, ticks, clock, watch, _ = make()
    watch.feed(0.9, 1.000)
    sync.on_state('s1', 1.000)                  # at the newest stamp: runs
    sync.on_state('s2', 1.001)                  # past it: waits
    assert ticks == ['s1'] and sync.counts['setpoint_sync_waits'] == 1
    clock.now += 0.01
    sync.on_state('s2', 1.001)                  # the sim re-sends the state: wait on
    assert ticks == ['s1']
    watch.feed(0.9, 1.002)
    sync.on_pose_setpoint(1.002)                # the setpoint came: the tick runs
    assert ticks == ['s1', 's2'] and sync.deferred is None
    assert sync.counts['setpoint_sync_timeouts'] == 0


def test_after_a_timeout_an_ended_stream_is_not_waited_for():
    sync, ticks, clock, watch, _ = make()
    watch.feed(0.9, 1.000)
    sync.on_state('s1', 1.001)
    clock.now += 0.6                            # > setpoint_sync_timeout
    sync.on_state('s1', 1.001)                  # re-sent after the timeout: runs
    assert ticks == ['s1', 's1']                # (the node counts the repeat)
    assert sync.counts['setpoint_sync_timeouts'] == 1 and sync.idle
    sync.on_state('s2', 1.002)                  # idle: no wait until a new setpoint
    assert ticks[-1] == 's2' and sync.counts['setpoint_sync_waits'] == 1
    watch.feed(0.9, 1.003)
    sync.on_pose_setpoint(1.003)
    sync.on_state('s3', 1.004)                  # a new setpoint: waits again
    assert ticks[-1] == 's2' and sync.counts['setpoint_sync_waits'] == 2


def test_no_wait_past_the_watchdog_before_the_start_or_when_disabled():
    sync, ticks, _, watch, _ = make()
    watch.feed(0.9, 1.000)
    sync.on_state('late', 1.1001)               # past known_until + timeout: the watchdog's
    sync.started = False
    sync.on_state('first', 1.2)
    assert ticks == ['late', 'first']
    off, ticks_off, *_ = make(setpoint_timeout=0.0)
    off.pose_watch.feed(0.9, 1.0)
    off.on_state('a', 1.05)
    assert ticks_off == ['a'] and not off.enabled


def test_arrival_timing_waits_past_the_next_send_time_doubling_the_margin():
    """Send stamps 1.000, 1.010, 1.030: spacing 10 ms, due 1.030 + 10 ms + two ticks =
    1.042; after a timeout the margin is 20 ms (due 1.052)."""
    sync, ticks, clock, watch, _ = make(arrival=True)
    for sent in (1.000, 1.010, 1.030):
        watch.feed(sent, sent + 0.01)
        sync.on_pose_setpoint(sent)
    assert sync.spacing == pytest.approx(0.010) and sync.sent == 1.030
    assert not sync.setpoints_behind(1.0415) and sync.setpoints_behind(1.0425)
    sync.on_state('s', 1.0425)
    assert ticks == [] and sync.deferred[3] == 'setpoint'
    clock.now += 0.6
    sync.on_state('s', 1.0425)
    assert ticks == ['s', 's'] and sync.gap == 2.0
    assert not sync.setpoints_behind(1.0515) and sync.setpoints_behind(1.0525)
    for _ in range(10):
        sync._timed_out('setpoint')
    assert sync.gap == 64.0                      # doubled while below 48
    sync.clock_jumped()
    assert sync.sent is None and not sync.setpoints_behind(5.0)


def test_arrival_timing_never_waits_on_an_unstamped_stream():
    sync, ticks, _, watch, _ = make(arrival=True)
    for t in (1.0, 1.01, 1.02):
        watch.feed(t, t + 0.01)
        sync.on_pose_setpoint(0.0)
    assert sync.spacing is None
    sync.on_state('s', 1.025)
    assert ticks == ['s']


def test_ft_wait_for_the_reading_of_the_previous_step():
    """A stream one reading behind (newest 1.5..3.5 periods old) is waited for, a dead one
    is not; the reading of the previous step releases the tick."""
    sync, ticks, _, watch, ft = make(ft_timeout=0.5, setpoint_timeout=0.0)
    sync.ft_stream = True
    ft.push(0.998, np.zeros(6))
    assert sync.wait_reason(1.001) == 'ft'       # 3 periods old
    assert sync.wait_reason(0.9998) == 'ft'      # 1.8 periods old
    assert sync.wait_reason(0.9992) is None      # 1.2 periods old: the current step's
    assert sync.wait_reason(1.003) is None       # 5 periods old: dead
    sync.on_state('s', 1.001)
    assert ticks == [] and sync.counts['ft_sync_waits'] == 1
    sync.resume('setpoint')                      # not what it waits for
    assert ticks == []
    ft.push(0.999, np.zeros(6))
    sync.resume('ft')
    assert ticks == [] and sync.deferred is not None   # 0.999 < 1.001 - 1.5 periods
    ft.push(1.000, np.zeros(6))
    sync.resume('ft')
    assert ticks == ['s'] and sync.counts['ft_sync_timeouts'] == 0
