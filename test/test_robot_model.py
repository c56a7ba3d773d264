"""RobotModel (Pinocchio) against MuJoCo compiled from the same URDF, and against physics."""
import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lfd_ros.core import robot_model as rmod
from lfd_ros.core.robot_model import (JOINT_NAMES, Q_LOWER, Q_UPPER, TOOLS, RobotModel,
                                 build_urdf, tool_inertia)
from lfd_ros.tasks import HOME_Q
from sim_bridge.sim import scenes
from sim_bridge.sim.mujoco_model import build_model

TOOL_NAMES = sorted(TOOLS)


def _random_states(rng, n):
    q = rng.uniform(Q_LOWER + 0.05, Q_UPPER - 0.05, size=(n, 7))
    dq = rng.normal(scale=1.0, size=(n, 7))
    return q, dq


def _rel(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12)


@pytest.fixture(scope='module', params=TOOL_NAMES)
def pair(request):
    tool = request.param
    model = build_model('empty', tool)
    return tool, RobotModel(tool), model, mujoco.MjData(model)


def test_pinocchio_matches_mujoco_dynamics_and_kinematics(pair):
    tool, rm, model, data = pair
    rng = np.random.default_rng(3)
    site = model.site('tcp').id
    jacp, jacr = np.zeros((3, 7)), np.zeros((3, 7))
    m_mj = np.zeros((7, 7))
    for q, dq in zip(*_random_states(rng, 20)):
        data.qpos[:] = q
        data.qvel[:] = dq
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, m_mj)
        mujoco.mj_jacSite(model, data, jacp, jacr, site)
        rm.update(q, dq)
        assert _rel(rm.mass_matrix, m_mj) < 1e-6
        assert _rel(rm.nonlinear, data.qfrc_bias) < 1e-6
        assert _rel(rm.jacobian, np.vstack([jacp, jacr])) < 1e-6
        assert np.allclose(rm.tcp_position, data.site_xpos[site], atol=1e-9)
        assert np.allclose(rm.tcp_rotation, data.site_xmat[site].reshape(3, 3), atol=1e-9)
        # gravity alone: MuJoCo bias at zero velocity
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        assert _rel(rm.gravity, data.qfrc_bias) < 1e-6


def test_payload_mass_and_inertia_match_hand_computation():
    pen = TOOLS['pen']
    masses = np.array([s.mass for s in pen.shapes])
    centres = np.array([s.xyz for s in pen.shapes])
    mass, com, _ = tool_inertia(pen)
    assert mass == pytest.approx(masses.sum())
    assert np.allclose(com, masses @ centres / masses.sum())
    # a single cylinder: the textbook formula
    holder = rmod.Shape('c', 'cylinder', (0.02, 0.1), mass=0.3)
    _, _, inertia = tool_inertia(rmod.ToolSpec('c', (holder,), (0, 0, 0)))
    i_xx = 0.3 * (3 * 0.02 ** 2 + 0.1 ** 2) / 12
    assert np.allclose(np.diag(inertia), [i_xx, i_xx, 0.3 * 0.02 ** 2 / 2])
    # the whole robot: arm links + 0.1 kg sensor + tool, in both loaders
    for tool in TOOL_NAMES:
        rm = RobotModel(tool)
        arm = sum(rm.model.inertias[i].mass for i in range(1, 8))
        model = build_model('empty', tool)
        assert arm == pytest.approx(np.sum(model.body_mass[2:]))   # link0 is fixed
        assert np.sum(model.body_mass[model.body('ft_sensor').id]) == pytest.approx(0.1)
    assert tool_inertia(TOOLS['watering_can'])[0] == pytest.approx(0.98)


def test_nonlinear_is_quadratic_in_velocity():
    rm = RobotModel('watering_can')
    rng = np.random.default_rng(5)
    for q, dq in zip(*_random_states(rng, 5)):
        rm.update(q, dq)
        c1, g = rm.nonlinear - rm.gravity, rm.gravity.copy()
        rm.update(q, 2.0 * dq)
        assert np.allclose(rm.nonlinear - rm.gravity, 4.0 * c1, atol=1e-9)
        assert np.allclose(rm.gravity, g)
        assert np.allclose(rm.mass_matrix, rm.mass_matrix.T)
        assert np.all(np.linalg.eigvalsh(rm.mass_matrix) > 0)


def test_jacobian_matches_finite_differences():
    rm = RobotModel('pen')
    rng = np.random.default_rng(11)
    q = rng.uniform(Q_LOWER + 0.1, Q_UPPER - 0.1)
    rm.update(q, np.zeros(7))
    jac = rm.jacobian.copy()
    p0, quat0 = rm.tcp_pose(q)
    r0 = Rotation.from_quat(np.r_[quat0[1:], quat0[0]])
    h = 1e-6
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = h
        p1, quat1 = rm.tcp_pose(q + dq)
        r1 = Rotation.from_quat(np.r_[quat1[1:], quat1[0]])
        assert np.allclose((p1 - p0) / h, jac[:3, j], atol=1e-5)
        assert np.allclose((r1 * r0.inv()).as_rotvec() / h, jac[3:, j], atol=1e-5)


def test_quaternion_is_wxyz_of_the_rotation():
    rm = RobotModel('none')
    rng = np.random.default_rng(2)
    for q in rng.uniform(Q_LOWER, Q_UPPER, size=(10, 7)):
        rm.update(q, np.zeros(7))
        xyzw = Rotation.from_matrix(rm.tcp_rotation).as_quat()
        expected = np.r_[xyzw[3], xyzw[:3]]
        expected *= np.sign(expected[0]) or 1.0
        assert rm.tcp_quaternion[0] >= 0.0
        assert np.allclose(rm.tcp_quaternion, expected, atol=1e-9)


def test_inverse_kinematics_reaches_random_reachable_poses():
    rm = RobotModel('pen')
    rng = np.random.default_rng(7)
    for _ in range(5):
        q_true = rng.uniform(Q_LOWER + 0.3, Q_UPPER - 0.3)
        p, quat = rm.tcp_pose(q_true)
        q_init = np.clip(q_true + rng.normal(scale=0.2, size=7), Q_LOWER, Q_UPPER)
        q = rm.inverse_kinematics(p, quat, q_init)
        p2, quat2 = rm.tcp_pose(q)
        assert np.allclose(p2, p, atol=1e-6)
        assert abs(abs(quat2 @ quat) - 1.0) < 1e-9
        assert np.all(q >= Q_LOWER) and np.all(q <= Q_UPPER)
    with pytest.raises(RuntimeError):
        rm.inverse_kinematics([2.0, 0.0, 0.5], [1, 0, 0, 0], max_iter=50)


@pytest.mark.parametrize('scene, tool, position', [
    ('empty', 'none', (0.45, 0.0, 0.45)),
    ('whiteboard', 'pen', (scenes.BOARD_X - 0.03, *scenes.MAZE_WAYPOINTS_YZ[0])),
    ('watering', 'watering_can', (0.40, 0.0, 0.35)),
])
def test_home_configurations_put_the_tool_at_its_task(scene, tool, position):
    q = HOME_Q[scene]
    assert np.all(q - Q_LOWER > 0.3) and np.all(Q_UPPER - q > 0.3)
    rm = RobotModel(tool)
    p, quat = rm.tcp_pose(q)
    assert np.allclose(p, position, atol=1e-3)
    assert 2 * math.acos(min(1.0, abs(quat[0]))) < 1e-3   # TCP axes = base axes
    rm.update(q, np.zeros(7))
    assert np.linalg.svd(rm.jacobian, compute_uv=False).min() > 0.1   # far from singular
    if tool == 'pen':   # the pen points at the board (+x) and its tip is in front of it
        assert rm.tcp_rotation[0, 0] > 0.999
        assert scenes.BOARD_X - p[0] == pytest.approx(0.03, abs=1e-3)
    assert set(HOME_Q) >= {'empty', 'whiteboard', 'watering', 'drawing', 'orientation'}


def test_urdf_has_seven_arm_joints_and_the_tool_chain():
    root = ET.fromstring(build_urdf('pen'))
    revolute = [j.get('name') for j in root.iter('joint') if j.get('type') == 'revolute']
    assert tuple(revolute) == JOINT_NAMES
    links = {link.get('name') for link in root.iter('link')}
    assert {'flange', 'ft_sensor', 'tool', 'tcp'} <= links
    assert not any('finger' in name or 'hand' in name for name in links)
    with pytest.raises(ValueError, match='unknown tool'):
        build_urdf('hammer')
    assert RobotModel('pen').model.nq == 7
