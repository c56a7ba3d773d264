"""MotionGate (lfd_ros.core.session): when a demonstration begins and ends."""
import numpy as np

from lfd_ros.core.session import MotionGate


def _path():
    """1 kHz: 0.5 s at rest, 1 s at 0.05 m/s along x, then at rest (plus 0.2 mm noise)."""
    t = np.arange(0.0, 4.0, 0.001)
    x = 0.05 * np.clip(t - 0.5, 0.0, 1.0)
    rng = np.random.default_rng(0)
    pos = np.c_[x, np.zeros_like(x), np.zeros_like(x)] + rng.uniform(-1e-4, 1e-4, (len(t), 3))
    return t, pos


def test_begins_after_5_mm_and_ends_after_a_still_second():
    t, pos = _path()
    gate = MotionGate(start_distance=0.005, still_radius=0.002, still_time=1.0)
    events = [(tk, e) for tk, p in zip(t, pos) if (e := gate.update(tk, p))]
    assert [e for _, e in events] == ['moved', 'still']
    # 5 mm at 0.05 m/s: 0.1 s after the motion began (noise: +-0.2 mm -> +-4 ms)
    assert abs(events[0][0] - 0.6) < 0.005
    # motion ends at 1.5 s; the last anchor is within still_radius (2 mm = 40 ms) of it,
    # then 1 s still
    assert 2.45 < events[1][0] < 2.51


def test_zero_thresholds_begin_at_once_and_never_end():
    t, pos = _path()
    gate = MotionGate()
    assert gate.moving
    events = [e for tk, p in zip(t, pos) if (e := gate.update(tk, p))]
    assert events == []
    assert gate.update(10.0, pos[-1]) is None
