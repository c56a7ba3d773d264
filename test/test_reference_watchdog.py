"""core/control/watchdog.py and the watchdogs of core/control/reference.py."""
import numpy as np

from lfd_ros.core.control.reference import Reference
from lfd_ros.core.control.watchdog import StreamWatchdog

IDENT = np.array([1.0, 0.0, 0.0, 0.0])


def test_trips_only_past_the_timeout():
    """Binary-exact times: 0.125 s past the newest place is not stale, one ulp more is."""
    w = StreamWatchdog(0.125)
    assert not w.expired(100.0)                         # never fed: inactive
    w.feed(t_now=1.25, newest_place=1.5)                # stamped ahead: known until 1.5
    assert w.known_until == 1.5
    assert not w.expired(1.625)
    assert w.expired(np.nextafter(1.625, 2.0))
    w.feed(t_now=2.0, newest_place=1.75)                # arrived after its stamp
    assert w.known_until == 2.0
    assert not w.expired(2.125) and w.expired(2.1251)
    w.stop()
    assert not w.expired(10.0)


def test_a_stale_pose_holds_the_measured_pose_with_zero_wrench():
    ref = Reference(np.eye(6), IDENT.copy(), timeout=0.125)
    ref.hold([0.0, 0.0, 0.0], IDENT)
    ref.push_pose(1.0, [0.1, 0.0, 0.0], IDENT, t_now=0.99)
    ref.push_wrench(1.0, [0, 0, 5.0, 0, 0, 0], t_now=0.99)
    assert ref.expire(1.125, np.zeros(3), IDENT) is None
    measured = np.array([0.08, 0.01, 0.4])
    stale = ref.expire(1.25, measured, IDENT)
    assert stale == 0.25
    assert ref.counts['watchdog_trips'] == 1
    assert ref.counts['wrench_timeouts'] == 0            # dropped with the pose
    pos, quat, wrench, _ = ref.sample(1.3)
    np.testing.assert_array_equal(pos, measured)
    np.testing.assert_array_equal(wrench, np.zeros(6))
    assert ref.expire(5.0, measured, IDENT) is None     # tripped once, until setpoints resume


def test_a_stale_wrench_drops_to_zero_and_the_pose_goes_on():
    ref = Reference(np.eye(6), IDENT.copy(), timeout=0.125)
    ref.set_timeout(0.25)
    ref.push_pose(2.0, [0.1, 0, 0], IDENT, t_now=1.0)
    ref.push_wrench(1.0, [0, 0, 5.0, 0, 0, 0], t_now=1.0)
    assert ref.expire(1.25, np.zeros(3), IDENT) is None
    np.testing.assert_array_equal(ref.sample(1.25)[2], [0, 0, 5.0, 0, 0, 0])
    ref.expire(1.2500001, np.zeros(3), IDENT)
    assert ref.counts['wrench_timeouts'] == 1 and ref.counts['watchdog_trips'] == 0
    np.testing.assert_array_equal(ref.sample(1.3)[2], np.zeros(6))
    assert ref.pose_watch.active
