"""core/control/reference.py: setpoints placed by stamp or by arrival, rendered per tick."""
import math

import numpy as np
import pytest

from lfd_ros.core.control.reference import ArrivalPlacer, Reference

K0 = np.diag([600.0, 600, 600, 15, 15, 15])
IDENT = np.array([1.0, 0.0, 0.0, 0.0])


def rot_z(angle):
    """(w, x, y, z) of a rotation by ``angle`` [rad] about z."""
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def make(**kw):
    frame = IDENT.copy()
    return Reference(K0, frame, **kw), frame


def test_pose_by_stamp_is_the_hand_computed_lerp_and_slerp():
    """Two pose setpoints stamped 1.00 and 1.01 s: at 1.004 s the position is 40 % of the
    way and the orientation a rotation of 0.4 * 0.2 rad about z; the twist is the
    segment's velocity."""
    ref, _ = make()
    ref.hold([0.3, 0.0, 0.5], IDENT)
    p0, p1 = np.array([0.30, 0.00, 0.50]), np.array([0.31, -0.02, 0.50])
    ref.push_pose(1.00, p0, IDENT, t_now=0.99)
    ref.push_pose(1.01, p1, rot_z(0.2), t_now=0.995)
    twist, accel = np.zeros(6), np.zeros(6)
    pos, quat, wrench, k = ref.sample(1.004, twist, accel)
    np.testing.assert_allclose(pos, [0.304, -0.008, 0.50], atol=1e-12)
    np.testing.assert_allclose(quat, [math.cos(0.04), 0, 0, math.sin(0.04)], atol=1e-12)
    np.testing.assert_allclose(twist, [1.0, -2.0, 0.0, 0.0, 0.0, 20.0], atol=1e-9)
    np.testing.assert_array_equal(wrench, np.zeros(6))
    np.testing.assert_array_equal(k, K0)
    assert ref.counts['setpoints_pose'] == 2 and ref.counts['late_setpoints'] == 0


def test_the_first_setpoint_ramps_from_the_held_pose():
    ref, _ = make()
    ref.hold([0.0, 0.0, 0.0], IDENT)
    ref.push_pose(1.98, [0.1, 0.0, 0.0], IDENT, t_now=1.9)  # a ramp over 80 ms
    pos, *_ = ref.sample(1.96)
    np.testing.assert_allclose(pos, [0.075, 0, 0], atol=1e-12)


def test_unusable_stamps_are_restamped_older_ones_dropped_late_ones_counted():
    ref, _ = make(stamp_tolerance=1.0)
    ref.push_pose(0.0, [1, 0, 0], IDENT, t_now=5.0)          # unstamped: at its arrival
    assert ref.pos.newest_stamp == 5.0
    ref.push_pose(9.0, [2, 0, 0], IDENT, t_now=5.5)          # 3.5 s off: at its arrival
    assert ref.pos.newest_stamp == 5.5
    ref.push_pose(5.2, [3, 0, 0], IDENT, t_now=5.6)          # older than the newest
    assert ref.pos.newest_stamp == 5.5
    ref.push_pose(5.58, [4, 0, 0], IDENT, t_now=5.6)         # placed before it arrived
    ref.push_frame(5.59, rot_z(0.1), t_now=5.6)              # a late frame
    assert ref.counts['restamped_setpoints'] == 2
    assert ref.counts['dropped_setpoints'] == 1
    assert ref.counts['late_setpoints'] == 2                 # the dropped one came late too
    assert ref.counts['late_frames'] == 1
    assert ref.counts['setpoints_pose'] == 4 and ref.counts['setpoints_frame'] == 1
    # the reference is known until the later of the newest stamp and the arrival
    assert ref.pose_watch.known_until == 5.6
    assert ref.frame_watch.known_until == 5.6


def test_stiffness_is_placed_at_the_newest_pose_stamp():
    ref, _ = make()
    k1 = np.diag([100.0] * 3 + [5.0] * 3)
    ref.push_stiffness(k1, t_now=1.0)                       # no pose yet: at its arrival
    assert ref.k.newest_stamp == 1.0
    ref.push_pose(1.2, [0, 0, 0], IDENT, t_now=1.1)
    k2 = np.diag([200.0] * 3 + [8.0] * 3)
    ref.push_stiffness(k2, t_now=1.1)
    assert ref.k.newest_stamp == 1.2
    np.testing.assert_array_equal(ref.sample(1.25)[3], k2)    # held, never extrapolated
    assert ref.k.max_extrapolation == 0.0


def test_arrival_placer_spreads_bursts_one_ramp_apart():
    """ramp 10 ms: regular arrivals at t + ramp; a burst of two at 1.012 s goes to 1.030 and
    to 1.032 (capped at two ramps after arrival); a clock jump back restarts."""
    pl = ArrivalPlacer(0.01)
    places = [pl.place('pose', t) for t in (1.000, 1.010, 1.012, 1.012)]
    np.testing.assert_allclose(places, [1.010, 1.020, 1.030, 1.032], atol=1e-12)
    assert pl.place('k', 1.012) == pytest.approx(1.022)       # streams are separate
    assert pl.place('pose', 0.5) == pytest.approx(0.51)


def test_arrival_timing_ignores_the_header_and_never_extrapolates():
    ref, _ = make(arrival=True, arrival_ramp=0.01, max_extrapolation=0.05)
    assert ref.arrival and ref.pos.max_extrapolation == 0.0
    ref.hold([0, 0, 0], IDENT)
    ref.push_pose(123.0, [0.01, 0, 0], IDENT, t_now=1.0)
    assert ref.pos.newest_stamp == pytest.approx(1.01)
    np.testing.assert_allclose(ref.sample(1.005)[0], [0.005, 0, 0], atol=1e-12)
    ref.push_pose(0.0, [0.02, 0, 0], IDENT, t_now=1.01)
    np.testing.assert_allclose(ref.sample(1.05)[0], [0.02, 0, 0], atol=1e-12)   # held
    assert ref.counts['restamped_setpoints'] == 0


def test_the_frame_is_rendered_into_the_law_array_and_held_when_stale():
    ref, frame = make(timeout=0.1)
    ref.push_frame(1.0, IDENT, t_now=0.95)
    ref.push_frame(1.05, rot_z(0.1), t_now=0.96)             # 2 rad/s about z
    assert ref.expire(1.025, np.zeros(3), IDENT) is None
    np.testing.assert_allclose(frame, rot_z(0.05), atol=1e-12)
    # 0.1 s past the newest: stale; the extrapolation (20 ms) ended at rot_z(0.14): held
    assert ref.expire(1.1499, np.zeros(3), IDENT) is None and ref.frame_watch.active
    ref.expire(1.1501, np.zeros(3), IDENT)
    assert ref.counts['frame_timeouts'] == 1 and not ref.frame_watch.active
    np.testing.assert_allclose(frame, rot_z(0.14), atol=1e-9)
    ref.expire(1.5, np.zeros(3), IDENT)
    np.testing.assert_allclose(frame, rot_z(0.14), atol=1e-9)
    ref.reset_frame(rot_z(-0.3))                              # the parameter's frame
    np.testing.assert_allclose(frame, rot_z(-0.3), atol=1e-12)
