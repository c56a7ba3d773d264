"""The hand inside the sim (sim_bridge.sim.hand) against the scripted teacher's TeacherHand
as the demonstrator ran it in its own process: same intent in, same wrench out."""
import math

import numpy as np
import pytest

from lfd_ros.core import quaternion as Q
from sim_bridge.sim.hand import HandIntent, SimulatedHand
from sim_bridge.teacher.hand import HandGains, PoseDifferentiator, TeacherHand

DT = 1e-3


def _trajectory(n, seed, tilted):
    """A random smooth target / measured pair with press segments (NaN = none)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    f = rng.uniform(0.5, 2.0, 3)
    target = 0.4 + 0.05 * np.sin(np.outer(t, f))
    tv = 0.05 * f * np.cos(np.outer(t, f))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    tq = np.array([Q.quat_from_rotvec(axis * 0.3 * math.sin(2 * x)) for x in t])
    tw = np.outer(0.6 * np.cos(2 * t), axis)
    press = np.full(n, np.nan)
    press[n // 4:3 * n // 4] = 5.0 + 3.0 * np.sin(7 * t[n // 4:3 * n // 4])
    direction = None
    if tilted:
        d = np.array([0.9, 0.1, 0.3])
        direction = np.tile(d / np.linalg.norm(d), (n, 1))
    meas = target + 0.003 * np.sin(np.outer(t, 3 * f) + 1.0)
    mq = np.array([Q.multiply(Q.quat_from_rotvec([0.02 * math.sin(5 * x), 0.01, 0.0]), q)
                   for x, q in zip(t, tq)])
    force = np.column_stack([4.0 + 2.0 * np.sin(11 * t), 0.5 * np.cos(3 * t), 0.2 * t])
    force[:n // 4] = 0.0            # no contact before the first press (the pen in the air)
    return target, tv, tq, tw, press, direction, meas, mq, force


@pytest.mark.parametrize('tilted', [False, True])
@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_same_intent_gives_the_teachers_wrench(tilted, sign):
    n = 1500
    target, tv, tq, tw, press, direction, meas, mq, force = _trajectory(n, 3, tilted)
    gains = HandGains()
    old = TeacherHand(gains, press_axis=0, press_sign=sign)
    old_diff = PoseDifferentiator()
    new = SimulatedHand(HandGains())
    e0 = np.array([sign, 0.0, 0.0])
    if not tilted:
        force[:, 0] *= sign         # the contact pushes back along the press direction
    ahead = 5
    pushed = 0
    max_integral = max_pi = 0.0
    for k in range(n):
        while pushed <= min(k + ahead, n - 1):      # the stream, a few samples ahead
            i = pushed
            ts = i * DT
            new.intent.push_pose(ts, target[i], tq[i], k * DT)
            new.intent.push_twist(ts, np.concatenate([tv[i], tw[i]]), k * DT)
            pv = np.zeros(3) if press[i] != press[i] else \
                press[i] * (direction[i] if tilted else e0)
            new.intent.push_press(ts, pv, k * DT)
            pushed += 1
        t = k * DT
        old_diff.update(t, meas[k], mq[k])
        if tilted:
            d, measured = direction[k], float(force[k] @ direction[k])
        else:
            d, measured = None, sign * force[k][0]
        w_old = old.wrench(DT, meas[k], mq[k], old_diff.velocity, old_diff.omega,
                           target[k], tq[k], tv[k], tw[k], press[k], measured, d).copy()
        assert new.intent.covers(t)
        new.observe(t, meas[k], mq[k])
        w_new = new.wrench(t, meas[k], mq[k], force[k])
        np.testing.assert_allclose(w_new, w_old, rtol=0, atol=1e-12, err_msg=f'step {k}')
        max_integral = max(max_integral, abs(new.law.integral))
        max_pi = max(max_pi, np.abs(new.law.position_integral).max())
    assert max_integral > 0.01 and max_pi > 0.01   # both integrals took part


def test_intent_between_samples_is_interpolated_and_not_covered_past_the_newest():
    it = HandIntent()
    q1 = Q.quat_from_rotvec([0.0, 0.0, 0.2])
    it.push_pose(0.01, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], 0.0)
    it.push_pose(0.02, [0.1, 0.0, 0.0], q1, 0.0)
    it.push_twist(0.01, np.zeros(6), 0.0)
    it.push_twist(0.02, [1.0, 0, 0, 0, 0, 0], 0.0)
    it.push_press(0.01, [0.0, 0.0, 0.0], 0.0)
    assert it.newest() == pytest.approx(0.01) and not it.covers(0.015)
    it.push_press(0.02, [4.0, 0.0, 3.0], 0.0)
    assert it.covers(0.015) and not it.covers(0.0201)
    p, q, v, w, press, d = it.sample(0.015)
    np.testing.assert_allclose(p, [0.05, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(q, Q.quat_from_rotvec([0.0, 0.0, 0.1]), atol=1e-12)
    assert v[0] == pytest.approx(0.5)
    assert press == pytest.approx(2.5) and d == pytest.approx((0.8, 0.0, 0.6))
    *_, press0, d0 = it.sample(0.01)
    assert math.isnan(press0) and d0 is None          # the zero vector: no pressing
