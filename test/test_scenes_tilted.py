"""Posed and curved contact surfaces (issue 14): the tilted whiteboard and the cylinder.

Geometry against the compiled MuJoCo model (what the simulation collides with, not our
pose math) and scipy rotations; the upright board as the exact tilt-0 case; the home
configurations by forward kinematics; the teacher's plans on the surfaces; and short
scripted presses in the simulator (in-process, the teacher's hand driving the
gravity-compensated arm as lfd_demonstrator does): the contact force points along the
surface normal where the pen presses.
"""
import mujoco
import numpy as np
import pytest
from matplotlib.path import Path as MplPath
from scipy.spatial.transform import Rotation

from lfd_ros.core import quaternion as Q
from lfd_ros.core.robot_model import RobotModel
from lfd_ros.tasks import get_scene, get_task
from sim_bridge.sim import scenes
from sim_bridge.sim.mujoco_model import SceneWorld, build_model, build_spec
from sim_bridge.sim.simulation import Simulation
from sim_bridge.teacher import plans as T
from sim_bridge.teacher.hand import PoseDifferentiator, TeacherHand

TILT = scenes.TILTED_BOARD_TILT_DEG
START_YZ = scenes.MAZE_WAYPOINTS_YZ[0] - scenes.MAZE_CENTER_YZ    # maze start, board (y, z)


def _angle_deg(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _geom_world_pose(model, name):
    """(position (3,), rotation (3, 3)) of a geom after MuJoCo's kinematics."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    g = model.geom(name).id
    return data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3).copy()


# ------------------------------------------------------------------------ board geometry
def test_tilted_board_pose_agrees_with_the_mujoco_geom():
    pose = scenes.board_pose(*TILT)
    pos, rot = _geom_world_pose(build_model('whiteboard_tilted'), 'board')
    # the board box: local x is its thickness; the face towards the robot is at -t/2
    face = pos - 0.5 * scenes.BOARD_THICKNESS * rot[:, 0]
    assert _angle_deg(rot[:, 0], pose.normal) < 1e-6
    assert abs((face - pose.origin) @ pose.normal) < 1e-12     # the face is in the plane
    # ... and our frame agrees with scipy's extrinsic y-then-z rotation and the formula
    ref = Rotation.from_euler('yz', TILT, degrees=True)
    np.testing.assert_allclose(pose.rotation, ref.as_matrix(), atol=1e-15)
    np.testing.assert_allclose(rot, ref.as_matrix(), atol=1e-9)
    ay, az = np.radians(TILT)
    np.testing.assert_allclose(pose.normal, [np.cos(ay) * np.cos(az), np.cos(ay) * np.sin(az),
                                             -np.sin(ay)], atol=1e-15)
    np.testing.assert_allclose(Q.matrix_from_quat(pose.quaternion), pose.rotation, atol=1e-15)
    # the pivot stays where the upright board had the maze centre
    np.testing.assert_array_equal(pose.origin, np.r_[scenes.BOARD_X, scenes.MAZE_CENTER_YZ])
    # the face centre is the upright face centre rotated about the pivot
    up_face = np.r_[scenes.BOARD_X, scenes.BOARD_CENTER_YZ]
    np.testing.assert_allclose(face, pose.origin + ref.apply(up_face - pose.origin), atol=1e-12)
    # the maze start marker lies 0.5 mm in front of the surface at the start
    m = build_model('whiteboard_tilted')
    marker = [i for i in range(m.ngeom) if np.allclose(m.geom_rgba[i], [0.1, 0.7, 0.2, 1])]
    assert len(marker) == 1
    np.testing.assert_allclose(m.geom_pos[marker[0]],
                               pose.to_base(np.r_[-0.0005, START_YZ]), atol=1e-12)


def test_upright_board_is_the_exact_tilt_zero_case():
    """board_pose(0, 0) is the identity; the tilt machinery at 0 places every geom of
    the whiteboard bit for bit where the whiteboard scene has it; the tilted plan at 0
    draws the upright plan's line."""
    pose = scenes.board_pose(0.0, 0.0)
    assert np.array_equal(pose.rotation, np.eye(3))
    assert np.array_equal(pose.quaternion, [1.0, 0.0, 0.0, 0.0])
    ref = build_model('whiteboard')
    spec = build_spec('empty', 'pen')
    scenes.build_whiteboard(scenes._PosedWorld(SceneWorld(spec), pose))
    posed = spec.compile()
    assert posed.ngeom == ref.ngeom
    for field in ('geom_type', 'geom_pos', 'geom_quat', 'geom_size', 'geom_rgba',
                  'geom_solref', 'geom_solimp', 'geom_friction', 'geom_contype'):
        assert getattr(posed, field).tobytes() == getattr(ref, field).tobytes(), field
    up, tilted = T.DrawingTask(), T.TiltedDrawingTask(board_tilt=(0.0, 0.0))
    a, b = up.demonstration(2, 1), tilted.demonstration(2, 1)
    assert a.position.tobytes() == b.position.tobytes()
    np.testing.assert_array_equal(a.quaternion, b.quaternion)
    np.testing.assert_array_equal(a.press, b.press)
    np.testing.assert_array_equal(tilted._press_direction(), [1.0, 0.0, 0.0])


def test_cylinder_surface_agrees_with_the_mujoco_geom():
    pos, rot = _geom_world_pose(build_model('cylinder'), 'cylinder')
    m = build_model('cylinder')
    radius, half = m.geom_size[m.geom('cylinder').id][:2]
    assert _angle_deg(rot[:, 2], [0.0, 1.0, 0.0]) < 1e-6 or \
        _angle_deg(rot[:, 2], [0.0, -1.0, 0.0]) < 1e-6        # axis along y
    assert radius == scenes.CYLINDER_RADIUS and 2 * half == pytest.approx(scenes.CYLINDER_LENGTH)
    a = np.radians([-10.0, 5.0, 30.0, 60.0, 90.0])
    pts, normals = scenes.cylinder_surface(a, 0.1)
    for p, n in zip(pts, normals):
        d = p - pos
        radial = d - (d @ rot[:, 2]) * rot[:, 2]               # from the geom's axis
        assert np.linalg.norm(radial) == pytest.approx(radius, abs=1e-12)
        assert _angle_deg(-radial, n) < 1e-5                   # inward normal
    # a pen along R_y(a) x points along the inward normal there
    for ang, n in zip(a, normals):
        np.testing.assert_allclose(Rotation.from_euler('y', ang).apply([1.0, 0, 0]), n,
                                   atol=1e-15)


# ------------------------------------------------------------------------- home poses
def test_home_configurations_put_the_pen_3_cm_in_front_along_the_normal():
    rm = RobotModel('pen')
    pose = scenes.board_pose(*TILT)
    p, q = rm.tcp_pose(get_scene('whiteboard_tilted').home_q)
    start = pose.to_base(np.r_[0.0, START_YZ])
    gap = (start - p) @ pose.normal
    assert gap == pytest.approx(0.03, abs=2e-4)
    assert np.linalg.norm((start - p) - gap * pose.normal) < 2e-4   # straight in front
    rot = Q.matrix_from_quat(q)
    assert _angle_deg(rot[:, 0], pose.normal) < 0.05               # pen axis = normal
    assert np.degrees(Q.rotation_angle(q, pose.quaternion)) < 0.05  # TCP axes = board axes
    assert get_task('drawing_tilted').home_q == get_scene('whiteboard_tilted').home_q
    a0 = np.radians(scenes.CYLINDER_WIPE_ARC_DEG[0])
    point, n = scenes.cylinder_surface(a0)
    p, q = rm.tcp_pose(get_scene('cylinder').home_q)
    assert (point - p) @ n == pytest.approx(0.03, abs=2e-4)
    assert np.linalg.norm((point - p) - ((point - p) @ n) * n) < 2e-4
    assert _angle_deg(Q.matrix_from_quat(q)[:, 0], n) < 0.05


# ------------------------------------------------------------------------------ plans
def test_tilted_drawing_plan_lies_on_the_tilted_board_inside_the_maze():
    entry = get_task('drawing_tilted')
    task = entry.make_plan(segments=3)
    pose = task.board_pose()
    p0, q0 = RobotModel('pen').tcp_pose(entry.home_q)
    plan = T.plan_session(task, 2, 4, p0, q0)
    left, right = scenes.maze_borders(scenes.MAZE_WAYPOINTS_YZ[:4], scenes.MAZE_WIDTHS[:3])
    corridor = MplPath(np.concatenate([left, right[::-1], left[:1]]), closed=True)
    ref = Rotation.from_euler('yz', TILT, degrees=True)
    for _, sl in plan.recorded_slices():
        # board coordinates by scipy's inverse rotation about the pivot
        local = ref.inv().apply(plan.position[sl] - pose.origin)
        assert np.abs(local[:, 0]).max() < 1e-12                   # on the surface
        drawn = plan.press[sl] > task.touch_force + 0.5
        inside = corridor.contains_points(local[drawn, 1:] + scenes.MAZE_CENTER_YZ,
                                          radius=-0.004)   # 2 mm tolerance (either sign)
        assert inside.mean() > 0.99
        np.testing.assert_allclose(plan.press_direction[sl], np.broadcast_to(
            pose.normal, (sl.stop - sl.start, 3)), atol=1e-15)
        axis = Q.matrix_from_quat(plan.quaternion[sl])[:, :, 0]
        tilt = np.degrees(np.arccos(np.clip(axis @ pose.normal, -1, 1)))
        # the pen tilt variation: two rotations of at most 2 rot_spread each
        assert tilt.max() < np.degrees(2 * np.sqrt(2) * task.rot_spread) + 1e-9
        assert tilt.max() > 0.05
    # away from the board the hand does not press; lifts are along the normal
    assert np.isnan(plan.press_direction[np.isnan(plan.press)]).all()
    lift = plan.position[-1] - plan.position[plan.recorded_slices()[-1][1].stop - 1]
    assert _angle_deg(-lift, pose.normal) < 1e-6 and np.linalg.norm(lift) == \
        pytest.approx(task.lift, abs=1e-9)


def test_wiping_plan_follows_the_curvature_and_varies_like_a_person():
    entry = get_task('wiping')
    task = entry.make_plan()
    p0, q0 = RobotModel('pen').tcp_pose(entry.home_q)
    plan = T.plan_session(task, 3, 1, p0, q0)
    c, r = scenes.CYLINDER_CENTER, scenes.CYLINDER_RADIUS
    arcs, ys, durations, means = [], [], [], []
    for k, sl in plan.recorded_slices():
        pos, n = plan.position[sl], plan.press_direction[sl]
        d = pos - c
        assert np.hypot(d[:, 0], d[:, 2]) == pytest.approx(r, abs=1e-12)   # on the surface
        inward = -np.stack([d[:, 0], np.zeros(len(d)), d[:, 2]], 1) / r
        np.testing.assert_allclose(n, inward, atol=1e-12)   # presses towards the axis
        axis = Q.matrix_from_quat(plan.quaternion[sl])[:, :, 0]
        np.testing.assert_allclose(axis, n, atol=1e-12)     # the pen along the normal
        ang = np.degrees(np.arctan2(d[:, 2], -d[:, 0]))
        arcs.append((ang.min(), ang.max()))
        ys.append(pos[0, 1])
        durations.append(plan.info[k]['duration'])
        means.append(np.mean(plan.press[sl]))
        # the normal turns by the arc: the force direction follows the curvature
        assert _angle_deg(n[0], n[np.argmax(ang)]) == pytest.approx(ang.max() - ang.min(),
                                                                    abs=1e-6)
        assert np.all(plan.press[sl] > 0.0)
    lo, hi = scenes.CYLINDER_WIPE_ARC_DEG
    bound = 2 * task.arc_spread + 1e-9                     # clipped at 2 sigma
    for a0, a1 in arcs:
        assert abs(a0 - lo) <= bound and abs(a1 - hi) <= bound
        assert a1 - a0 > 30.0
    assert np.ptp([a for a, _ in arcs]) > 0.1 and np.ptp(ys) > 1e-3   # start offsets
    assert np.all(np.abs(ys) <= 2 * task.y_spread + 1e-12)
    assert np.ptp(durations) > 0.1                                      # speeds
    assert np.ptp(means) > 0.05                                         # forces


# -------------------------------------------------------------------------- physics
def _drive(sim, plan):
    """The teacher's hand on the simulated arm, sample by sample (lfd_demonstrator's
    loop in-process): returns the F/T force (n, 3) [N] and TCP positions (n, 3)."""
    hand, diff = TeacherHand(), PoseDifferentiator()
    q = np.zeros(4)
    forces, positions = [], []
    for i in range(len(plan)):
        p = sim.tcp_position().copy()
        sim.tcp_quaternion(q)
        v, w = diff.update(sim.time, p, q)
        n = plan.press_direction[i]
        n, felt = (n, float(sim.wrench[:3] @ n)) if n[0] == n[0] else (None, 0.0)
        sim.set_hand_wrench(hand.wrench(1e-3, p, q, v, w, plan.position[i],
                                        plan.quaternion[i], plan.velocity[i], plan.omega[i],
                                        plan.press[i], felt, n))
        sim.step()
        forces.append(sim.wrench[:3].copy())
        positions.append(sim.tcp_position().copy())
    return np.array(forces), np.array(positions)


def _press(scene, point, normal, quat, force=8.0):
    """From home: 3 cm in front of ``point`` along the normal, a 3 s approach touching
    with 1 N, a ramp to ``force`` and 1 s at it. Joint friction off: its stiction
    holds ~1 N at the tip in any direction, which would hide the press direction (as in
    test_sim_physics' push tests); the pen-surface friction stays on."""
    sim = Simulation(scene, friction_scale=0.0, ft_filter_cutoff=60.0)
    sim.set_teach_mode(True)
    b = T.PlanBuilder(sim.tcp_position().copy(), sim.tcp_quaternion())
    b.move_to(point - 0.03 * normal, quat, 1.5).hold(1.0)
    b.move_to(point, quat, 3.0, press=1.0, press_direction=normal)
    b.hold(0.5, press=(1.0, force), press_direction=normal)
    b.hold(1.0, press=force, press_direction=normal)
    forces, positions = _drive(sim, b.build())
    return forces[-300:].mean(axis=0), forces[-300:], positions[-1]


def test_a_press_on_the_tilted_board_pushes_along_its_normal():
    pose = scenes.board_pose(*TILT)
    point = pose.to_base(np.r_[0.0, START_YZ])
    f, last, tip = _press('whiteboard_tilted', point, pose.normal, pose.quaternion)
    angle = _angle_deg(f, pose.normal)
    print(f'tilted board: F = {np.round(f, 3)} N, |F| = {np.linalg.norm(f):.3f} N, '
          f'{angle:.2f} deg from the normal, {_angle_deg(f, [1, 0, 0]):.1f} deg from base x')
    assert angle < 3.0
    assert _angle_deg(f, [1.0, 0.0, 0.0]) > 30.0          # not along the base x axis
    assert np.linalg.norm(f) == pytest.approx(8.0, rel=0.02)
    assert np.ptp(last, axis=0).max() < 0.2                 # a steady contact
    assert abs((tip - pose.origin) @ pose.normal) < 1e-3    # the tip on the surface
    assert np.linalg.norm(tip - point) < 2e-3


@pytest.mark.parametrize('angle_deg', [15.0, 40.0])
def test_a_press_on_the_cylinder_pushes_along_the_local_normal(angle_deg):
    a = np.radians(angle_deg)
    point, normal = scenes.cylinder_surface(a, 0.05)
    f, last, tip = _press('cylinder', point, normal, Q.quat_from_rotvec([0.0, a, 0.0]))
    angle = _angle_deg(f, normal)
    print(f'cylinder at {angle_deg:g} deg: F = {np.round(f, 3)} N, |F| = '
          f'{np.linalg.norm(f):.3f} N, {angle:.2f} deg from the normal')
    assert angle < 3.0
    assert abs(_angle_deg(f, [1.0, 0.0, 0.0]) - angle_deg) < 3.0   # it turns with the surface
    assert np.linalg.norm(f) == pytest.approx(8.0, rel=0.02)
    assert np.ptp(last, axis=0).max() < 0.2
    d = tip - scenes.CYLINDER_CENTER
    assert np.hypot(d[0], d[2]) == pytest.approx(scenes.CYLINDER_RADIUS, abs=1e-3)


@pytest.mark.parametrize('name,params', [('drawing_tilted', {'segments': 1}),
                                         ('wiping', {'strokes': 1})])
def test_a_demonstration_presses_along_the_normal_as_it_slides(name, params):
    """One demonstration of the task's plan on the default simulation (joint friction
    on): the pen stays on the surface, presses with the demanded force along the local
    normal, and the force stays inside the friction cone about the normal that turns
    with the surface (sliding: kinetic friction tilts it by up to atan(0.2) = 11.3 deg)."""
    entry = get_task(name)
    task = entry.make_plan(**params)
    sim = Simulation(entry.scene, ft_filter_cutoff=60.0)
    sim.set_teach_mode(True)
    plan = T.plan_session(task, 1, 0, sim.tcp_position().copy(), sim.tcp_quaternion())
    forces, positions = _drive(sim, plan)
    (_, sl), = plan.recorded_slices()
    f, p, n = forces[sl], positions[sl], plan.press_direction[sl]
    if name == 'wiping':
        d = p - scenes.CYLINDER_CENTER
        off = np.hypot(d[:, 0], d[:, 2]) - scenes.CYLINDER_RADIUS
    else:
        pose = task.board_pose()
        off = (p - pose.origin) @ pose.normal
    assert np.abs(off).max() < 2e-4                        # on the surface (0.2 mm)
    fn = np.einsum('ij,ij->i', f, n)
    assert np.mean(fn) == pytest.approx(np.mean(plan.press[sl]), abs=0.3)
    assert np.mean(fn > 0.5) > 0.95
    # 100 ms means of the force against the normal in the middle of each window
    w = 100
    cone = [_angle_deg(f[i:i + w].mean(axis=0), n[i + w // 2]) for i in range(0, len(f) - w, w)]
    turn = _angle_deg(n[0], n[np.argmax(np.einsum('ij,j->i', n, [0.0, 0.0, -1.0]))])
    print(f'{name}: F_n mean {np.mean(fn):.2f} N (demanded {np.mean(plan.press[sl]):.2f}), '
          f'surface offset {np.abs(off).max() * 1e3:.3f} mm, force-normal angle (100 ms) '
          f'median {np.median(cone):.1f}, max {max(cone):.1f} deg; the normal turns by '
          f'{turn:.1f} deg')
    assert max(cone) < np.degrees(np.arctan(0.2)) + 4.0
    if name == 'wiping':
        assert turn > 30.0


def test_the_registry_gives_each_contact_scene_its_surface():
    """Scene.surface: the boards' poses are board_pose's (upright, tilted by TILT); the
    cylinder's normals at surface points are cylinder_surface's (an independent
    parametrisation: angle -> point and normal); scenes without a surface give None."""
    up = get_scene('whiteboard').surface_geometry()
    tilted = get_scene('whiteboard_tilted').surface_geometry()
    np.testing.assert_array_equal(up.rotation, np.eye(3))
    assert tuple(tilted.tilt_deg) == tuple(TILT)
    ref = scenes.board_pose(*TILT)
    np.testing.assert_array_equal(tilted.rotation, ref.rotation)
    np.testing.assert_array_equal(tilted.origin, ref.origin)
    pts = np.random.default_rng(2).normal(size=(4, 3))
    np.testing.assert_array_equal(tilted.normal_at(pts), np.tile(ref.normal, (4, 1)))
    # the rotation about y then z of base +x
    want = Rotation.from_euler('z', TILT[1], degrees=True).apply(
        Rotation.from_euler('y', TILT[0], degrees=True).apply([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(tilted.normal_at(pts[:1])[0], want, atol=1e-12)
    angles = np.radians([0.0, 20.0, 45.0, 80.0])
    p, n = scenes.cylinder_surface(angles, y=0.1)
    np.testing.assert_allclose(get_scene('cylinder').surface_geometry().normal_at(p), n,
                               atol=1e-12)
    assert get_scene('empty').surface_geometry() is None
    assert get_scene('watering').surface_geometry() is None
