"""The scripted teacher: task definitions (pure), the hand law (physics), one topic-level run.

Pure part: the maze line stays inside the corridor (checked with matplotlib's polygon
test, not ours), the spread follows the task (Monte Carlo over many demonstrations
against the documented envelope), the timing warps are monotone, the watering spout is
over the pot while pouring, the plans' velocities match the analytic derivatives, and
the hand law against scipy rotations and a 1-D contact plant. Topic-level part: lfd_sim
(lockstep, whiteboard) + lfd_recorder + lfd_demonstrator, two short drawing
demonstrations -> two bags, read back with lfd_ros.io.bags.
"""
import time

import numpy as np
import pytest
from matplotlib.path import Path as MplPath
from scipy.spatial.transform import Rotation

from std_msgs.msg import String

from lfd_ros.ros import qos
from lfd_ros.core import quaternion as Q
from lfd_ros.io.bags import read_demonstration
from lfd_ros.experiment.processes import wait_until
from lfd_ros.io.params import default_params
from lfd_ros.core.robot_model import TOOLS, WATERING_CAN_SPOUT_TIP, RobotModel
from lfd_ros.tasks import HOME_Q
from lfd_ros.tasks import get_task
from sim_bridge.teacher import plans as T
from sim_bridge.sim import scenes
from sim_bridge.teacher.hand import HandGains, PoseDifferentiator, TeacherHand

from rclpy_harness import ros_session

DT = T.PLAN_DT


# ----------------------------------------------------------------------------- timing
@pytest.mark.parametrize('seed', range(5))
def test_phase_profile_monotone_with_a_still_pause(seed):
    rng = np.random.default_rng(seed)
    a1 = rng.uniform(-0.6, 0.6)
    harm = (a1, rng.uniform(-1, 1) * (1 - abs(a1)), rng.uniform(0, 2 * np.pi))
    duration, pause, at = rng.uniform(2, 8), rng.uniform(0.3, 0.8), rng.uniform(0.15, 0.6)
    t, phi = T.phase_profile(duration, DT, 0.9, harm, at, pause, pause_ramp=0.25)
    assert phi[0] == 0.0 and phi[-1] == pytest.approx(1.0, abs=1e-12)
    assert t[-1] == pytest.approx(duration + pause, abs=DT)
    d = np.diff(phi)
    assert d.min() >= 0.0                                     # monotone
    t0 = at * duration
    still = (t[:-1] >= t0) & (t[1:] <= t0 + pause)     # both ends of a step in the pause
    assert np.all(d[still] == 0.0)                            # the pause is still
    moving = (t[1:] < t0 - 0.25) | (t[1:] > t0 + pause + 0.25)
    assert d[moving].min() > 0.0                              # it moves elsewhere


def test_phase_profile_rejects_non_monotone_speed():
    with pytest.raises(ValueError):
        T.phase_profile(2.0, DT, 1.0)
    with pytest.raises(ValueError):
        T.phase_profile(2.0, DT, 0.5, (0.8, 0.5, 0.0))


def test_drawing_timing_stops_at_corners_and_pauses():
    task = T.DrawingTask()
    var = task.variation(np.random.default_rng(3))
    t, yz, prog = task.drawing_line(var)
    assert np.all(np.diff(prog) >= -1e-15) and prog[-1] == pytest.approx(1.0)
    speed = np.linalg.norm(np.diff(yz, axis=0), axis=1) / DT
    for j in range(1, len(var.corners) - 1):            # at rest at every interior corner
        i = np.argmin(np.linalg.norm(yz - var.corners[j], axis=1))
        assert speed[max(i - 1, 0)] < 1e-3
    still = np.count_nonzero(speed == 0.0) * DT
    assert still == pytest.approx(var.pause, abs=2 * DT)
    # mean segment speed as drawn = the drawn speeds (slower in narrow corridors)
    lengths = np.linalg.norm(np.diff(var.corners, axis=0), axis=1)
    assert t[-1] == pytest.approx(np.sum(lengths / var.speeds) + var.pause, abs=len(lengths) * DT)


# ---------------------------------------------------------------------------- drawing
def _corridor_path(segments, extend=0.0, widen=0.0):
    """matplotlib Path of the corridor of the first ``segments`` segments, the centre
    line's ends extended by ``extend`` m and each border moved out by ``widen`` m
    (tolerances)."""
    pts = scenes.MAZE_WAYPOINTS_YZ[:segments + 1].astype(float).copy()
    for end, nxt in ((0, 1), (-1, -2)):
        d = pts[end] - pts[nxt]
        pts[end] += extend * d / np.linalg.norm(d)
    left, right = scenes.maze_borders(pts, scenes.MAZE_WIDTHS[:segments] + 2 * widen)
    return MplPath(np.concatenate([left, right[::-1], left[:1]]), closed=True)


def _clipped_normal_std(c=2.0):
    """Standard deviation of a standard normal clipped (not truncated) at +-c."""
    from scipy.stats import norm
    return float(np.sqrt(2 * norm.cdf(c) - 1 - 2 * c * norm.pdf(c) + 2 * c * c * norm.sf(c)))


@pytest.mark.parametrize('fraction,wobble', [(0.3, 0.1), (0.45, 0.1)])
def test_drawn_lines_stay_inside_the_maze(fraction, wobble):
    task = T.DrawingTask(spread_fraction=fraction, wobble=wobble)
    corridor = _corridor_path(5, extend=0.003)       # start spread 1.5 mm, clipped at 2 sigma
    margins = []
    for k in range(40):
        var = task.variation(np.random.default_rng([7, k]))
        _, yz, _ = task.drawing_line(var, dt=0.01)
        assert corridor.contains_points(yz).all(), k
        # and with the documented bound: at most (2 f + wobble) w / 2 off the centre line
        seg = np.diff(scenes.MAZE_WAYPOINTS_YZ, axis=0)
        for i, w in enumerate(scenes.MAZE_WIDTHS):
            n = np.array([-seg[i, 1], seg[i, 0]]) / np.linalg.norm(seg[i])
            mid = 0.5 * (var.corners[i] + var.corners[i + 1])
            off = abs((mid - scenes.MAZE_WAYPOINTS_YZ[i]) @ n)
            margins.append(off / (0.5 * w))
    assert max(margins) <= 2 * fraction + wobble + 1e-9


def test_ours_point_in_polygon_agrees_with_matplotlib():
    rng = np.random.default_rng(0)
    poly = T.maze_corridor_polygon()
    pts = rng.uniform([-0.2, 0.25], [0.2, 0.6], size=(4000, 2))
    ref = MplPath(np.concatenate([poly, poly[:1]]), closed=True).contains_points(pts)
    assert ref.any() and not ref.all()
    np.testing.assert_array_equal(T.point_in_polygon(pts, poly), ref)


def test_drawing_spread_is_proportional_to_the_corridor_width():
    task = T.DrawingTask()
    n = 600
    seg = np.diff(scenes.MAZE_WAYPOINTS_YZ, axis=0)
    normal = np.stack([-seg[:, 1], seg[:, 0]], 1) / np.linalg.norm(seg, axis=1)[:, None]
    lateral = np.zeros((n, len(seg)))
    for k in range(n):
        var = task.variation(np.random.default_rng([11, k]))
        # lateral offset of the line at the middle of each segment (corners + bulge)
        mid = 0.5 * (var.corners[:-1] + var.corners[1:])
        lateral[k] = np.einsum('ij,ij->i', mid - 0.5 * (scenes.MAZE_WAYPOINTS_YZ[:-1]
                                                       + scenes.MAZE_WAYPOINTS_YZ[1:]), normal) \
            + var.wobble
    std = lateral.std(axis=0)
    # mid-segment offset = mean of its two corners' offsets across it (independent clipped
    # normals of std f w / 2; the start corner: start_spread) + the bulge U(-1, 1) b w / 2
    half = 0.5 * scenes.MAZE_WIDTHS
    clip = _clipped_normal_std()
    s_start = np.r_[task.start_spread, task.spread_fraction * half[1:]] * clip
    s_end = task.spread_fraction * half * clip
    expect = np.sqrt(0.25 * (s_start ** 2 + s_end ** 2) + (task.wobble * half) ** 2 / 3.0)
    np.testing.assert_allclose(std, expect, rtol=0.12)
    ratio = std[1:] / scenes.MAZE_WIDTHS[1:]
    assert ratio.max() / ratio.min() < 1.25                 # spread / width ~ constant
    assert std[3] < 0.6 * std[2]                            # 3 cm corridor vs 6 cm


def test_drawing_force_varies_slowly_around_its_mean():
    task = T.DrawingTask()
    p = np.linspace(0, 1, 2001)
    means, lows, highs = [], [], []
    for k in range(300):
        var = task.variation(np.random.default_rng([5, k]))
        f = task.press_profile(p, var)
        means.append(f.mean())
        lows.append(f.min())
        highs.append(f.max())
        assert np.abs(np.diff(f)).max() < 2 * np.pi * 3 * task.force_variation / 2000 * 1.01
    bound = task.force_variation + 2 * task.force_offset_spread
    assert min(lows) >= task.force_mean - bound and max(highs) <= task.force_mean + bound
    assert np.mean(means) == pytest.approx(task.force_mean, abs=0.1)
    assert np.mean(highs) - np.mean(lows) > task.force_variation       # it does vary


# ---------------------------------------------------------------------------- watering
def test_watering_spread_is_small_at_the_pouring_spot():
    task = T.WateringTask()
    phi = np.linspace(0, 1, 201)
    p_nom, q_nom = task.path(phi)
    n = 800
    off_p = np.zeros((n, len(phi), 3))
    off_r = np.zeros((n, len(phi), 3))
    for k in range(n):
        p, q = task.path(phi, task.variation(np.random.default_rng([13, k])))
        off_p[k] = p - p_nom
        off_r[k] = Q.rotvec_from_quat(Q.relative(q, q_nom))
    sd_p, sd_r = off_p.std(axis=0), off_r.std(axis=0)
    env_p, env_r = task.spread_envelope(phi)
    clip = _clipped_normal_std()               # normals clipped at 2 sigma
    np.testing.assert_allclose(sd_p, clip * env_p, rtol=0.15, atol=2e-4)
    np.testing.assert_allclose(sd_r, clip * env_r, rtol=0.15, atol=2e-3)
    pour = (phi >= 0.55) & (phi <= 1.0)
    transfer = (phi > 0.05) & (phi < 0.40)
    for sd, ratio in ((sd_p, 0.2), (sd_r, 0.3)):     # config: 3 mm vs 25 mm, 15 vs 60 mrad
        spread = np.linalg.norm(sd, axis=1)
        assert spread[pour].max() < ratio * spread[transfer].max()
        assert spread[pour].max() < spread[transfer].min()
    # different start poses: the start spread is the largest there is
    assert np.linalg.norm(sd_p[0]) == pytest.approx(np.linalg.norm(
        clip * task.start_spread * task.AXIS_SCALE), rel=0.1)


def test_watering_pours_over_the_plant():
    """Spout tip (robot_model.WATERING_CAN_SPOUT_TIP, turned into the TCP frame with scipy)
    over the pot while the can is tilted, below the can's top; upright before and after."""
    task = T.WateringTask()
    spec = TOOLS['watering_can']
    r_tool_tcp = Rotation.from_euler('xyz', spec.tcp_rpy)
    tip_tcp = r_tool_tcp.inv().apply(WATERING_CAN_SPOUT_TIP - np.asarray(spec.tcp_xyz))
    for k in range(10):
        var = task.variation(np.random.default_rng([0, k]))
        phi = np.linspace(0, 1, 501)
        pos, quat = task.path(phi, var)
        rot = Rotation.from_quat(Q.xyzw_from_wxyz(quat))
        tip = pos + rot.apply(tip_tcp)
        tilt = rot.as_rotvec()[:, 1]
        pouring = tilt > 0.9 * task.tilt
        assert pouring.any()
        d = np.linalg.norm(tip[pouring, :2] - scenes.PLANT_POSITION[:2], axis=1)
        assert d.max() < scenes.POT_RADIUS
        assert tip[pouring, 2].min() > scenes.PLANT_HEIGHT          # above the foliage
        assert np.all(tip[pouring, 2] < pos[pouring, 2])            # spout down
        assert abs(tilt[0]) < 0.2 and abs(tilt[-1]) < 0.1           # upright at the ends


def test_watering_demonstrations_differ_and_are_reproducible():
    task = T.WateringTask(duration=3.0)
    a = [task.demonstration(4, k) for k in range(3)]
    b = task.demonstration(4, 1)
    np.testing.assert_array_equal(a[1].position, b.position)         # seeded per demo
    starts = np.array([m.position[0] for m in a])
    assert np.min([np.linalg.norm(starts[i] - starts[j]) for i in range(3)
                   for j in range(i)]) > 0.005
    durations = [len(m.position) for m in a]
    assert len(set(durations)) == 3
    # the pour pose is reached in every demonstration (the motion ends at rest there)
    for m in a:
        assert np.linalg.norm(m.position[-1] - task.pour_position) < 4 * task.pour_spread
        assert np.linalg.norm(np.diff(m.position[-3:], axis=0)) < 1e-9


# ------------------------------------------------------------------------------- plans
def test_plan_builder_velocities_match_the_analytic_derivatives():
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    q1 = Q.quat_from_rotvec(0.8 * axis)
    b = T.PlanBuilder([0.4, 0.0, 0.35], Q.IDENTITY)
    b.move_to([0.5, -0.1, 0.45], q1, 2.0).hold(0.5, press=(1.0, 3.0)).mark('end')
    plan = b.build()
    t = np.arange(len(plan)) * DT
    u = np.clip(t / 2.0, 0, 1)
    sdot = 30 * u ** 2 * (1 - u) ** 2 / 2.0
    v_ref = sdot[:, None] * np.array([0.1, -0.1, 0.1])
    np.testing.assert_allclose(plan.velocity[1:-1], v_ref[1:-1], atol=2e-5)
    np.testing.assert_allclose(plan.omega[1:-1], 0.8 * sdot[1:-1, None] * axis, atol=2e-5)
    assert Q.rotation_angle(plan.quaternion[-1], q1) < 1e-9
    assert np.isnan(plan.press[:2001]).all()
    assert plan.press[-1] == pytest.approx(3.0) and plan.press[2001] >= 1.0
    assert plan.events == [T.PlanEvent(len(plan) - 1, 'end', -1)]


@pytest.mark.parametrize('name', ['watering', 'drawing'])
def test_session_plans_are_continuous_with_ordered_events(name):
    entry = get_task(name)
    task = entry.make_plan(**({'duration': 3.0} if name == 'watering' else {'segments': 2}))
    p0, q0 = RobotModel(entry.tool).tcp_pose(entry.home_q)
    plan = T.plan_session(task, 3, 0, p0, q0)
    kinds = [(e.kind, e.demo) for e in plan.events]
    assert kinds == [('record_start', 0), ('record_stop', 0), ('record_start', 1),
                     ('record_stop', 1), ('record_start', 2), ('record_stop', 2), ('end', -1)]
    idx = [e.index for e in plan.events]
    assert idx == sorted(idx) and len(set(idx)) == len(idx)
    assert np.all(np.isfinite(plan.position)) and np.all(np.isfinite(plan.quaternion))
    step = np.linalg.norm(np.diff(plan.position, axis=0), axis=1)
    assert step.max() < 0.5 * DT              # < 0.5 m/s everywhere: no jumps
    assert np.all(np.einsum('ij,ij->i', plan.quaternion[1:], plan.quaternion[:-1]) > 0.999)
    for d, sl in plan.recorded_slices():       # recorded parts start and end at rest
        assert np.linalg.norm(plan.velocity[sl.start]) < 1e-4
        assert np.linalg.norm(plan.velocity[sl.stop - 1]) < 1e-4
        if name == 'drawing':
            assert np.all(plan.press[sl] > 0.0)
            assert np.all(np.abs(plan.position[sl, 0] - scenes.BOARD_X) < 1e-12)


def test_node_task_parameters_are_the_plan_defaults():
    """The node's <task>.<field> parameters (what it runs) are made from the plan
    dataclasses (what the pure tests check): same names, defaults and ranges; the
    generated YAML carries the same values."""
    from sim_bridge.nodes.demonstrator import task_params
    specs = task_params()
    defaults = {k: s.default for k, s in specs.items() if k != 'task'}
    assert specs['task'].choices == ('watering', 'drawing', 'drawing_tilted', 'wiping')
    p = default_params('demonstrator')
    for name, cls in (('watering', T.WateringTask), ('drawing', T.DrawingTask),
                      ('drawing_tilted', T.TiltedDrawingTask), ('wiping', T.WipingTask)):
        for field, f in cls.__dataclass_fields__.items():
            key = f'{name}.{field}'
            np.testing.assert_equal(p[key], defaults[key])
            if isinstance(f.default, tuple):
                np.testing.assert_allclose(defaults[key], f.default)
                assert isinstance(defaults[key], list)
            else:
                assert defaults[key] == f.default and type(defaults[key]) is type(f.default)
            assert specs[key].description == f.metadata['description']
            assert (specs[key].low, specs[key].high) == (f.metadata['low'], f.metadata['high'])
    assert defaults['watering.duration'] == 8.0 and specs['drawing.segments'].high == 5
    assert len([k for k in specs if k != 'task']) == len(defaults) == 19 + 21 + 22 + 20
    g = HandGains()          # the hand's impedance is lfd_sim's now (sim_bridge.sim.hand)
    sim = default_params('lfd_sim', 'sim')
    for field in HandGains.__slots__:
        assert sim[f'hand.{field}'] == pytest.approx(getattr(g, field)), field
        assert f'hand.{field}' not in p


# -------------------------------------------------------------------------------- hand
def test_pose_differentiator_on_a_known_motion():
    w = np.array([0.3, -0.2, 0.5])
    diff = PoseDifferentiator()
    for k in range(50):
        t = 1.0 + k * DT
        p = np.array([np.sin(t), t * t, 0.1 * t])
        v, om = diff.update(t, p, Q.quat_from_rotvec(w * t))
    tm = t - 0.5 * DT           # a backward difference is exact at the midpoint for p''' = 0
    np.testing.assert_allclose(v, [np.cos(tm), 2 * tm, 0.1], atol=1e-6)
    np.testing.assert_allclose(om, w, atol=1e-9)           # constant rate: exact
    v, om = diff.update(t, p, Q.quat_from_rotvec(w * t))   # repeated stamp: restarts
    assert not v.any() and not om.any()


def test_hand_pulls_towards_the_target_and_pushes_the_press_force():
    hand = TeacherHand(HandGains(ki_pos=0.0))
    z3 = np.zeros(3)
    q = Q.quat_from_rotvec([0.0, 0.1, 0.0])
    w = hand.wrench(1e-3, [0.4, 0.0, 0.3], Q.IDENTITY, [0.0, 0.1, 0.0], z3,
                    [0.41, 0.0, 0.3], q, z3, z3)
    g = hand.gains
    np.testing.assert_allclose(w[:3], [g.k_pos * 0.01, -g.d_pos * 0.1, 0.0])
    np.testing.assert_allclose(w[3:], [0.0, g.k_rot * 0.1, 0.0], atol=1e-12)
    w = hand.wrench(1e-3, [0.55, 0.0, 0.3], Q.IDENTITY, z3, z3, [0.55, 0.0, 0.3], Q.IDENTITY,
                    z3, z3, press=5.0, measured_press=0.0)
    assert w[0] > 5.0                   # pushing into +x (the board), a bit more: not felt yet


def test_hand_presses_with_the_demanded_force_on_a_contact_plant():
    """1-D physics: a 6 kg mass (the arm along x) against a wall of 2e5 N/m, with a
    3 N force that takes part of the push away (what joint friction does while the pen
    slides along the board): the contact force, measured like the F/T sensor, settles
    at the demanded press force; the hand's integral makes up the 3 N."""
    hand = TeacherHand(HandGains())
    m, k_wall, c_wall, x_wall, f_loss = 6.0, 2e5, 500.0, 0.55, 3.0
    x, v = x_wall - 0.02, 0.0
    dt, sub = 1e-3, 10
    forces = []
    z3 = np.zeros(3)
    for i in range(4000):
        pen = x - x_wall
        f_contact = max(0.0, k_wall * pen + c_wall * v) if pen > 0 else 0.0
        w = hand.wrench(dt, [x, 0, 0], Q.IDENTITY, [v, 0, 0], z3, [x_wall, 0, 0], Q.IDENTITY,
                        z3, z3, press=5.0, measured_press=f_contact)
        for _ in range(sub):                          # the plant at 10 kHz
            pen = x - x_wall
            f_c = max(0.0, k_wall * pen + c_wall * v) if pen > 0 else 0.0
            v += (w[0] - f_c - f_loss - 2.0 * v) / m * dt / sub
            x += v * dt / sub
        forces.append(f_contact)
    assert np.mean(forces[-500:]) == pytest.approx(5.0, abs=0.02)
    assert np.ptp(forces[-500:]) < 0.05
    assert hand.integral == pytest.approx(f_loss, abs=0.05)
    assert 0.0 < x - x_wall < 1e-4


# ------------------------------------------------------------------ topic-level drawing run
def test_two_drawing_demonstrations_over_topics(tmp_path):
    """lfd_sim (lockstep, whiteboard) + lfd_recorder + lfd_demonstrator: 2 short demos."""

    params = {'task': 'drawing', 'n_demos': 2, 'seed': 3, 'drawing.segments': 2,
              'drawing.speed': 0.1, 'drawing.pause_max': 0.4,
              'drawing.pause_min': 0.2}
    with ros_session() as (group, h, _):
        group.start('lfd_sim', params={'scene': 'whiteboard', 'mode': 'lockstep'})
        group.start('lfd_recorder', params={'demo_dir': str(tmp_path), 'task': 'drawing',
                                            'record_raw': False})
        states = h.collect(String, '/demonstrator/state', qos.LATCHED)
        demo = group.start('lfd_demonstrator', params=params)
        t0 = time.monotonic()

        def finished():
            return states and (states[-1][1].data == 'done'
                               or states[-1][1].data.startswith('error'))
        assert wait_until(finished, 240.0, 0.2), demo.log_text()[-2000:]
        wall = time.monotonic() - t0
        seen = [m.data for _, m in states]
        assert seen[-1] == 'done', demo.log_text()[-2000:]
        assert 'demonstrating 1/2' in seen and 'demonstrating 2/2' in seen
        log = demo.log_text()
    print(f'drawing session: {wall:.1f} s wall; ' + ' | '.join(
        line.split('(', 1)[1].split(')')[0] for line in log.splitlines()
        if 'done (' in line))
    bags = sorted(p for p in (tmp_path / 'drawing').iterdir())
    assert [b.name for b in bags] == ['demo_000', 'demo_001']
    # the demanded press over each recording, from the same (deterministic) plan
    task = get_task('drawing').make_plan(segments=2, speed=0.1, pause_max=0.4, pause_min=0.2)
    p0, q0 = RobotModel('pen').tcp_pose(HOME_Q['whiteboard'])
    plan = T.plan_session(task, 2, 3, p0, q0)
    corridor = _corridor_path(2, extend=0.01, widen=0.002)
    demos = []
    for (k, sl), bag in zip(plan.recorded_slices(), bags):
        d = read_demonstration(str(bag))
        demos.append(d)
        demanded = plan.press[sl]
        assert d.t[-1] == pytest.approx((sl.stop - sl.start - 1) * DT, abs=0.05)
        fx = d.wrench[:, 0]
        # physically pressing: the pen on the board, pushing (F_x > 0), never pulling
        assert np.abs(d.position[:, 0] - scenes.BOARD_X).max() < 1e-3
        assert fx.min() > 0.0
        assert np.mean(fx > 0.5) > 0.95
        assert np.mean(fx) == pytest.approx(np.mean(demanded), abs=0.5)
        # ... following the demanded profile (100 ms means: the sliding contact's
        # make/break ripple, low-passed by the sensor, is averaged out)
        f100 = np.convolve(fx, np.ones(10) / 10, 'valid')
        d100 = np.convolve(demanded[::10][:len(fx)], np.ones(10) / 10, 'valid')
        rms = float(np.sqrt(np.mean((f100[:len(d100)] - d100[:len(f100)]) ** 2)))
        assert rms < 1.0
        print(f'demo {k}: F_x mean {fx.mean():.2f} N (demanded {demanded.mean():.2f} N), '
              f'median {np.median(fx):.2f}, std {fx.std():.2f}, '
              f'fraction > 0.5 N {np.mean(fx > 0.5):.2f}, 100 ms RMS error {rms:.2f} N; '
              f'{len(d.t)} samples')
        # the drawn line stays in the maze (ends extended by 1 cm: the pen sits at the
        # start/end of the corridor; 2 mm lateral tolerance)
        assert corridor.contains_points(d.position[:, 1:]).all()
    # the two differ like a person's: timing and path
    assert abs(demos[0].t[-1] - demos[1].t[-1]) > 0.05
    n = min(len(demos[0].t), len(demos[1].t))
    assert np.abs(demos[0].position[:n, 1:] - demos[1].position[:n, 1:]).max() > 0.003


def _bag_samples(path):
    """{stamp_ns: (x, y, z, qx, qy, qz, qw, fx, fy, fz, tx, ty, tz)} of a bag's raw pose and
    wrench messages (every 1 kHz state the recorder received; the stamp pairs them)."""
    from lfd_ros.io.bags import _read_topics
    topics = _read_topics(str(path), ['/raw/franka/ee_pose', '/raw/ft_sensor/wrench'])
    out = {}
    for m in topics['/raw/franka/ee_pose'][1]:
        p, o = m.pose.position, m.pose.orientation
        out[m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec] = [p.x, p.y, p.z, o.x,
                                                                      o.y, o.z, o.w]
    wrench = {}
    for m in topics['/raw/ft_sensor/wrench'][1]:
        f, t = m.wrench.force, m.wrench.torque
        wrench[m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec] = [f.x, f.y, f.z,
                                                                         t.x, t.y, t.z]
    return {k: tuple(v + wrench[k]) for k, v in out.items() if k in wrench}


def test_two_sessions_from_one_seed_give_identical_bags(tmp_path):
    """The hand in lfd_sim, its intent streamed by stamp: two lockstep sessions from the
    same seed record the same states bit for bit (a best-effort message the recorder
    dropped under load is missing from one bag only, so the states both bags hold are
    compared)."""
    params = {'task': 'drawing', 'n_demos': 1, 'seed': 5, 'drawing.segments': 1,
              'drawing.speed': 0.12, 'drawing.pause_max': 0.3, 'drawing.pause_min': 0.2}
    runs = []
    for run in range(2):
        out = tmp_path / f'run{run}'
        with ros_session() as (group, h, _):
            group.start('lfd_sim', params={'scene': 'whiteboard', 'mode': 'lockstep'})
            group.start('lfd_recorder', params={'demo_dir': str(out), 'task': 'drawing',
                                                'record_raw': True})
            states = h.collect(String, '/demonstrator/state', qos.LATCHED)
            demo = group.start('lfd_demonstrator', params=params)

            def finished():
                return states and (states[-1][1].data == 'done'
                                   or states[-1][1].data.startswith('error'))
            assert wait_until(finished, 240.0, 0.2), demo.log_text()[-2000:]
            assert states[-1][1].data == 'done', demo.log_text()[-2000:]
        runs.append(_bag_samples(out / 'drawing' / 'demo_000'))
    a, b = runs
    common = sorted(set(a) & set(b))
    assert len(common) > 300        # (on a loaded 2-core machine half may be dropped)
    differ = [k for k in common if a[k] != b[k]]
    assert not differ, f'{len(differ)} of {len(common)} states differ, first at {differ[0]}'
    # and the arm did move and press (not a trivially identical rest); over each bag's
    # own states: a recorder starved under load loses bursts, so the common ones can
    # cluster in the slow phases
    for r in runs:
        x = np.array([r[k] for k in sorted(r)])
        assert np.ptp(x[:, 1]) > 0.02 and x[:, 7].mean() > 1.0, (
            np.ptp(x[:, 1]), x[:, 7].mean(), len(r), len(common))
