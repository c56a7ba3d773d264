"""The teleop hand's target (lfd_ros.core.teleop) against closed-form references."""
import numpy as np
import pytest

from lfd_ros.core import quaternion as Q
from lfd_ros.core.teleop import JoyMap, TeleopLimits, TwistHand, clamp_twist

P0 = np.array([0.4, 0.1, 0.5])
Q0 = np.array([0.0, 1.0, 0.0, 0.0])     # the TCP pointing down (w, x, y, z)


def _drive(hand, lin, ang, t_cmd_end, rate_cmd=50.0, rate_step=100.0, t_end=3.0,
           follow=True, tcp=False, p0=P0, q0=Q0):
    """Commands at rate_cmd until t_cmd_end, steps at rate_step until t_end; the measured
    pose is the target (perfect tracking) with ``follow``, else held at p0/q0."""
    t_cmds = list(np.arange(0.0, t_cmd_end - 1e-9, 1.0 / rate_cmd))
    p, q = p0.copy(), q0.copy()
    out = []
    for t in np.arange(0.0, t_end + 1e-9, 1.0 / rate_step):
        while t_cmds and t_cmds[0] <= t + 1e-12:
            hand.command(t_cmds.pop(0), lin, ang, in_tcp_frame=tcp)
        engaged, pt, qt, tw = hand.step(t, p, q)
        out.append((t, engaged, pt, qt, tw))
        if follow and engaged:
            p, q = pt, qt
    return out


def test_a_constant_twist_moves_the_target_speed_times_time():
    lim = TeleopLimits()
    hand = TwistHand(lim)
    out = _drive(hand, [0.0, 0.1, 0.0], [0.0, 0.0, 0.0], t_cmd_end=2.0)
    t_last_cmd = 1.98                    # 50 Hz from 0
    moved = max(np.abs(o[2] - P0).max() for o in out if o[1])
    # integrated from the grip (t = 0) to the last command + twist_hold
    assert moved == pytest.approx(0.1 * (t_last_cmd + lim.twist_hold), abs=1e-12)
    last = [o for o in out if o[1]][-1]
    np.testing.assert_allclose(last[2], P0 + [0.0, 0.1 * (t_last_cmd + lim.twist_hold), 0.0],
                               atol=1e-12)
    # the deadman: engaged until deadman s after the last command, then let go
    engaged_until = max(o[0] for o in out if o[1])
    assert t_last_cmd + lim.deadman - 0.01 - 1e-9 <= engaged_until <= t_last_cmd + lim.deadman
    assert hand.counts['deadman_releases'] == 1
    # the twist goes out while it moves the target, zero after the hold
    moving = [o for o in out if o[1] and o[0] <= t_last_cmd + lim.twist_hold]
    assert all(np.allclose(o[4], [0, 0.1, 0, 0, 0, 0]) for o in moving)
    assert np.all(out[-1][4] == 0.0)


def test_a_twist_in_the_tcp_frame_moves_along_the_tool_axis():
    hand = TwistHand()
    q_tcp = Q.quat_from_rotvec([0.3, -0.7, 0.2])          # some tool orientation
    out = _drive(hand, [0.0, 0.0, 0.05], [0.0, 0.0, 0.0], t_cmd_end=1.0, tcp=True,
                 follow=False, q0=q_tcp)
    # held (follow False): the leash stops it at max_lead, along the tool's z axis
    pt = [o for o in out if o[1]][-1][2]
    axis = Q.matrix_from_quat(q_tcp)[:, 2]
    d = pt - P0
    assert np.linalg.norm(d) == pytest.approx(hand.limits.max_lead, abs=1e-12)
    np.testing.assert_allclose(d / np.linalg.norm(d), axis, atol=1e-12)


def test_rotation_integrates_about_the_base_axis():
    lim = TeleopLimits(max_lead_rot=10.0)
    hand = TwistHand(lim)
    out = _drive(hand, [0.0, 0.0, 0.0], [0.0, 0.0, 0.5], t_cmd_end=1.0)
    qt = [o for o in out if o[1]][-1][3]
    angle = 0.5 * (0.98 + lim.twist_hold)
    expected = Q.multiply(Q.quat_from_rotvec([0.0, 0.0, angle]), Q0)
    assert Q.distance(qt, expected) < 1e-9


def test_clamped_and_refused_twists():
    lim = TeleopLimits()
    lin, ang, clamped = clamp_twist([0.3, 0.4, 0.0], [0.0, 0.0, 0.2], lim)
    assert clamped
    np.testing.assert_allclose(lin, [0.15, 0.2, 0.0], atol=1e-15)    # 0.25 m/s, same way
    np.testing.assert_allclose(ang, [0.0, 0.0, 0.2])
    lin, ang, clamped = clamp_twist([0.1, 0.0, 0.0], [0.0, 0.0, 0.0], lim)
    assert not clamped and lin[0] == 0.1
    hand = TwistHand(lim)
    hand.command(0.0, [0.0, 0.1, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r'twist\.linear: non-finite'):
        hand.command(0.01, [np.nan, 0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r'twist\.angular: .*above the limit 5'):
        hand.command(0.02, [0.0, 0.0, 0.0], [0.0, 0.0, 6.0])
    with pytest.raises(ValueError, match=r'twist\.linear: .*above the limit 2'):
        hand.command(0.02, [2.5, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert hand.counts['rejected_twists'] == 3 and hand.counts['twists'] == 1
    # the refused ones left the good command in force
    hand.step(0.0, P0, Q0)
    _, p, _, tw = hand.step(0.05, P0, Q0)
    np.testing.assert_allclose(p, P0 + [0.0, 0.005, 0.0], atol=1e-15)
    np.testing.assert_allclose(tw, [0.0, 0.1, 0.0, 0.0, 0.0, 0.0])


def test_after_the_deadman_the_next_twist_grips_at_the_measured_pose():
    hand = TwistHand()
    _drive(hand, [0.1, 0.0, 0.0], [0.0, 0.0, 0.0], t_cmd_end=0.5, t_end=1.0)
    assert not hand.engaged
    p_new = np.array([0.3, -0.2, 0.4])
    hand.command(1.5, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    engaged, p, q, _ = hand.step(1.5, p_new, Q0)
    assert engaged
    np.testing.assert_array_equal(p, p_new)           # not the old target


def test_keyboard_twist_holds_a_key_until_its_repeats_stop():
    from lfd_ros.core.teleop import ACTION_KEYS, MOTION_KEYS, KeyboardTwist
    kb = KeyboardTwist(linear=0.05, angular=0.3, hold=0.6)
    assert kb.twist(0.0) is None
    assert kb.press(0.0, 'a') == 'move'
    np.testing.assert_array_equal(kb.twist(0.5), [0, 0.05, 0, 0, 0, 0])     # +y
    assert kb.twist(0.61) is None                                           # released
    kb.press(1.0, 'o')
    np.testing.assert_array_equal(kb.twist(1.1), [0, 0, 0, 0, 0, -0.3])     # -yaw
    assert kb.press(1.2, '+') == 'faster' and kb.scale == 1.25
    np.testing.assert_allclose(kb.twist(1.3), [0, 0, 0, 0, 0, -0.375])
    assert kb.press(1.4, ' ') == 'stop' and kb.twist(1.4) is None
    for _ in range(50):
        kb.press(2.0, '-')
    assert kb.scale == pytest.approx(0.1)
    assert kb.press(2.0, 't') == 'frame' and kb.in_tcp
    assert kb.press(2.0, 'z') is None
    # every axis has both signs, and no key is both a motion and an action
    assert sorted(MOTION_KEYS.values()) == [(a, s) for a in range(6) for s in (-1, 1)]
    assert not set(MOTION_KEYS) & set(ACTION_KEYS)


def test_the_gamepad_map_scales_its_axes_and_sends_nothing_without_the_enable_button():
    joy = JoyMap(linear_axes=(1, 0, 4), angular_axes=(-1, -1, 3), scale_linear=0.1,
                 scale_angular=0.5, enable_button=0)
    axes = [0.5, -1.0, 0.0, 0.2, 0.25, 0.0]
    lin, ang = joy.twist(axes, [1, 0])
    np.testing.assert_allclose(lin, [-0.1, 0.05, 0.025])      # axis 1, axis 0, axis 4
    np.testing.assert_allclose(ang, [0.0, 0.0, 0.1])          # axis 3 only
    assert joy.twist(axes, [0, 1]) is None                    # enable released
    assert JoyMap(enable_button=-1).twist(axes, []) is not None
    with pytest.raises(ValueError, match='axes has 3 entries: the linear axis z maps to '
                                         'index 4'):
        joy.twist(axes[:3], [1])
    with pytest.raises(ValueError, match='buttons has 0 entries: enable_button 0'):
        joy.twist(axes, [])
    with pytest.raises(ValueError, match='non-finite'):
        joy.twist([float('nan')] * 6, [1])
