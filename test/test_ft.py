"""Tests of compensation and ft_calibration (issue 13: real arm readiness).

Independent references: hand-computed statics, MuJoCo's own force/torque sensors and
contact forces (mj_inverse at given q, dq, ddq), sim_bridge.sim.ft_sensor.FTSensor,
Pinocchio kinematics, and the URDF's inertial parameters (robot_model.tool_inertia).

Run: cd /work/scratch/issue13 && PYTHONPATH=/work/main nice -n 19 \
     /work/main/.venv/bin/python -m pytest -q test_ft.py
"""
import math
import re

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import yaml

from lfd_ros.core.ft import calibration as cal
from lfd_ros.core.ft import compensation as ftc
from lfd_ros.core.ft.calibration import calibrate, read_calibration, suggest_orientations, write_calibration
from lfd_ros.core.ft.compensation import ToolPayload, compensate, raw_from_contact
from lfd_ros.core.quaternion import matrix_from_quat, quat_from_matrix
from lfd_ros.core.robot_model import WATERING_CAN_SPOUT_TIP, RobotModel
from lfd_ros.tasks import HOME_Q
from sim_bridge.sim.ft_sensor import FTSensor

#: A SensONE-like noise std [N, Nm] (the simulator's default, config/sim.yaml)
SENSOR_NOISE_DEFAULT = (0.03, 0.0015)
from sim_bridge.sim.mujoco_model import build_model, build_spec

G = np.array([0.0, 0.0, -9.81])
DOWN = np.diag([1.0, -1.0, -1.0])      # sensor z along base -z, x along base x
BIAS = np.array([1.2, -0.8, 2.5, 0.05, -0.03, 0.02])


def random_rotations(rng, n):
    q = rng.standard_normal((n, 4))
    return matrix_from_quat(q / np.linalg.norm(q, axis=1, keepdims=True))


def rot_about(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def random_payload(rng):
    a = rng.standard_normal((3, 3))
    return ToolPayload(mass=rng.uniform(0.2, 2.0), com=rng.uniform(-0.1, 0.2, 3),
                       inertia=0.01 * a @ a.T, bias=rng.normal(0, 1, 6))


# ------------------------------------------------------------------ compensation
def test_round_trip_at_random_poses_static_and_moving():
    rng = np.random.default_rng(1)
    n = 200
    rot = random_rotations(rng, n)
    p_s, p_tcp = rng.uniform(-1, 1, (n, 3)), rng.uniform(-1, 1, (n, 3))
    wrench = rng.normal(0, 10, (n, 6))
    payload = random_payload(rng)
    motion = dict(accel=rng.normal(0, 3, (n, 3)), omega=rng.normal(0, 2, (n, 3)),
                  alpha=rng.normal(0, 5, (n, 3)))
    for kw in ({}, motion):
        raw = raw_from_contact(wrench, rot, p_s, p_tcp, payload, G, **kw)
        assert raw.shape == (n, 6)
        np.testing.assert_allclose(compensate(raw, rot, p_s, p_tcp, payload, G, **kw), wrench,
                                   atol=1e-10)
        # batch == one reading at a time, unchecked path == checked path
        for i in (0, 17, n - 1):
            one = {k: v[i] for k, v in kw.items()}
            np.testing.assert_allclose(
                compensate(raw[i], rot[i], p_s[i], p_tcp[i], payload, G, **one),
                wrench[i], atol=1e-10)
            np.testing.assert_array_equal(
                compensate(raw[i], rot[i], p_s[i], p_tcp[i], payload, G, **one, check=False),
                compensate(raw[i], rot[i], p_s[i], p_tcp[i], payload, G, **one))
    # the inertial term matters at these rates: omitting it is off by newtons
    raw = raw_from_contact(wrench, rot, p_s, p_tcp, payload, G, **motion)
    err = np.abs(compensate(raw, rot, p_s, p_tcp, payload, G) - wrench)[:, :3].max()
    assert err > 1.0
    # shared kinematics with a batch of readings
    out = compensate(raw[:5], rot[0], p_s[0], p_tcp[0], payload, G)
    assert out.shape == (5, 6)
    np.testing.assert_allclose(out[3], compensate(raw[3], rot[0], p_s[0], p_tcp[0], payload, G))


def test_the_single_reading_kernel_is_the_batch_formula():
    from lfd_ros.core.ft.compensation import compensate1
    rng = np.random.default_rng(11)
    a = rng.normal(size=(3, 3))
    inertia = a @ a.T * 1e-3
    for k in range(20):
        rot = random_rotations(rng, 1)[0]
        payload = ToolPayload(rng.uniform(0.1, 2.0), rng.normal(0, 0.05, 3),
                              inertia if k % 2 else None, rng.normal(0, 1.0, 6))
        raw, p_s, p_tcp = rng.normal(0, 5.0, 6), rng.normal(size=3), rng.normal(size=3)
        kin = {} if k % 3 == 0 else dict(zip(('accel', 'omega', 'alpha'),
                                             rng.normal(0, 2.0, (3, 3))))
        np.testing.assert_allclose(compensate1(raw, rot, p_s, p_tcp, payload, G, **kin),
                                   compensate(raw, rot, p_s, p_tcp, payload, G, **kin),
                                   rtol=1e-12, atol=1e-12)


def test_hand_computed_statics():
    """Numbers worked out on paper, no code of the module involved."""
    s = np.array([0.4, 0.0, 0.5])
    payload = ToolPayload(1.0, [0.0, 0.0, 0.1])
    # Tool hanging from a downward flange: its weight pulls the face along sensor +z.
    raw = raw_from_contact(np.zeros(6), DOWN, s, s + [0, 0, -0.1], payload, G)
    np.testing.assert_allclose(raw, [0, 0, 9.81, 0, 0, 0], atol=1e-12)
    # Flange horizontal along base +x (sensor z = base x, sensor x = base z, y = -y):
    # the weight (0, 0, -9.81) N at 0.1 m along base x has torque (0, 0.981, 0) Nm about
    # s in base, i.e. (0, -0.981, 0) in sensor axes; force (-9.81, 0, 0) in sensor axes.
    horiz = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    raw = raw_from_contact(np.zeros(6), horiz, s, s + [0.1, 0, 0], payload, G)
    np.testing.assert_allclose(raw, [-9.81, 0, 0, 0, -0.981, 0], atol=1e-12)
    # A massless tool pushing with 5 N into a surface lying in base +x, TCP 0.1 m below s:
    # the surface pushes back with (-5, 0, 0) N at the TCP; the tool passes that on to the
    # sensor: force (-5, 0, 0) in sensor axes (x = base x), torque about s
    # (0, 0, -0.1) x (-5, 0, 0) = (0, 0.5, 0) Nm in base = (0, -0.5, 0) in sensor axes.
    light = ToolPayload(0.0, np.zeros(3), bias=BIAS)
    raw = np.array([-5.0, 0, 0, 0, -0.5, 0]) + BIAS
    np.testing.assert_allclose(compensate(raw, DOWN, s, s + [0, 0, -0.1], light, G),
                               [5.0, 0, 0, 0, 0, 0], atol=1e-12)


# ------------------------------------------------------------------ MuJoCo references
@pytest.fixture(scope='module')
def watering():
    model = build_model('watering')
    return model, mujoco.MjData(model), RobotModel('watering_can')


def mujoco_raw(model, data):
    """MuJoCo's ft sensors give the wrench the sensor exerts on the tool in the site frame;
    the wrench acting ON the sensor is its negative."""
    a_f = model.sensor_adr[model.sensor('ft_force').id]
    a_t = model.sensor_adr[model.sensor('ft_torque').id]
    return -np.r_[data.sensordata[a_f:a_f + 3], data.sensordata[a_t:a_t + 3]]


def free_configurations(model, data, rng, n, spread=0.6):
    """Random configurations near the watering home without any contact."""
    out = []
    while len(out) < n:
        q = HOME_Q['watering'] + rng.uniform(-spread, spread, 7)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        if data.ncon == 0:
            out.append(q)
    return out


def pin_kinematics(rm, q, dq=None, ddq=None):
    """What a node gets from Pinocchio: R, p of frame ``tool`` and p of ``tcp`` (and the
    classical acceleration of the ``tool`` origin, angular velocity/acceleration)."""
    p_s, rot = rm.frame_pose(q, 'tool')
    p_tcp, _ = rm.frame_pose(q, 'tcp')
    if dq is None:
        return rot, p_s, p_tcp, {}
    model, data = rm.model, rm.data
    pin.forwardKinematics(model, data, q, dq, ddq)
    fid = model.getFrameId('tool')
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    acc = pin.getFrameClassicalAcceleration(model, data, fid, lwa)
    vel = pin.getFrameVelocity(model, data, fid, lwa)
    return rot, p_s, p_tcp, dict(accel=np.array(acc.linear), omega=np.array(vel.angular),
                                 alpha=np.array(acc.angular))


def test_mujoco_at_rest_reads_zero_contact_and_matches_ftsensor(watering):
    model, data, rm = watering
    rng = np.random.default_rng(2)
    payload = ToolPayload.from_tool('watering_can', bias=BIAS)
    assert payload.mass == pytest.approx(model.body_mass[model.body('tool').id])
    sensor = FTSensor(model, data, inertia_compensation=False)
    worst, worst_ft, static_sizes = 0.0, 0.0, []
    for q in free_configurations(model, data, rng, 6):
        data.qpos[:], data.qvel[:], data.qacc[:] = q, 0.0, 0.0
        mujoco.mj_inverse(model, data)
        rot, p_s, p_tcp, _ = pin_kinematics(rm, q)
        site = model.site('ft_site').id
        np.testing.assert_allclose(p_s, data.site_xpos[site], atol=1e-9)
        np.testing.assert_allclose(rot, data.site_xmat[site].reshape(3, 3), atol=1e-9)
        raw = mujoco_raw(model, data) + BIAS
        static_sizes.append(np.linalg.norm(raw[:3] - BIAS[:3]))
        np.testing.assert_allclose(raw, raw_from_contact(np.zeros(6), rot, p_s, p_tcp,
                                                         payload, G), atol=1e-6)
        w = compensate(raw, rot, p_s, p_tcp, payload, G)
        worst = max(worst, np.abs(w).max())
        worst_ft = max(worst_ft, np.abs(w - sensor.read()).max())
    assert np.allclose(static_sizes, 0.98 * 9.81, rtol=1e-9)   # the raw stream has the weight
    assert worst < 1e-6 and worst_ft < 1e-6


def test_ftsensor_raw_output_is_the_driver_reading(watering):
    """FTSensor's raw output (lfd_sim ft_output raw) is the wrench on the sensor in the
    sensor frame plus its offset; compensating it with the URDF payload and that offset
    gives FTSensor's own gravity-only contact wrench, here with a push on the can."""
    model, data, rm = watering
    payload = ToolPayload.from_tool('watering_can', bias=BIAS)
    sensor = FTSensor(model, data, inertia_compensation=False, raw=True, raw_offset=BIAS)
    tool = model.body('tool').id
    for q in free_configurations(model, data, np.random.default_rng(4), 3):
        data.qpos[:], data.qvel[:], data.qacc[:] = q, 0.0, 0.0
        data.xfrc_applied[tool] = [3.0, -2.0, 1.0, 0.1, 0.0, -0.2]
        mujoco.mj_inverse(model, data)
        w = sensor.read()
        np.testing.assert_allclose(sensor.raw, mujoco_raw(model, data) + BIAS, atol=1e-12)
        rot, p_s, p_tcp, _ = pin_kinematics(rm, q)
        np.testing.assert_allclose(compensate(sensor.raw, rot, p_s, p_tcp, payload, G), w,
                                   atol=1e-6)
        assert np.abs(w[:3]).max() > 1.0      # the push is in it
    data.xfrc_applied[tool] = 0.0


def test_mujoco_external_wrench_on_tool(watering):
    """A known force at the spout tip and a pure torque, via xfrc_applied on the tool."""
    model, data, rm = watering
    rng = np.random.default_rng(3)
    payload = ToolPayload.from_tool('watering_can')
    tool = model.body('tool').id
    sensor = FTSensor(model, data, inertia_compensation=False)
    worst = 0.0
    try:
        for q in free_configurations(model, data, rng, 4):
            data.qpos[:], data.qvel[:], data.qacc[:] = q, 0.0, 0.0
            rot, p_s, p_tcp, _ = pin_kinematics(rm, q)
            tip = p_s + rot @ WATERING_CAN_SPOUT_TIP
            f_env = rng.normal(0, 5, 3)          # environment on tool, at the spout tip
            t_env = rng.normal(0, 0.5, 3)        # plus a pure couple
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            data.xfrc_applied[tool, :3] = f_env
            data.xfrc_applied[tool, 3:] = t_env + np.cross(tip - data.xipos[tool], f_env)
            mujoco.mj_inverse(model, data)
            expected = -np.r_[f_env, t_env + np.cross(tip - p_tcp, f_env)]   # tool on env
            w = compensate(mujoco_raw(model, data), rot, p_s, p_tcp, payload, G)
            np.testing.assert_allclose(w, expected, atol=1e-6)
            np.testing.assert_allclose(sensor.read(), expected, atol=1e-6)
            worst = max(worst, np.abs(w - expected).max())
            np.testing.assert_allclose(
                raw_from_contact(expected, rot, p_s, p_tcp, payload, G),
                mujoco_raw(model, data), atol=1e-6)
    finally:
        data.xfrc_applied[:] = 0.0
    print(f'xfrc_applied at the spout tip: max |compensated - applied| = {worst:.1e}')


def test_mujoco_contact_under_the_can():
    """A real MuJoCo contact: the can rests on a block; compare with its contact forces."""
    spec = build_spec('empty', 'watering_can')
    rm = RobotModel('watering_can')
    q = HOME_Q['watering']
    rot, p_s, p_tcp, _ = pin_kinematics(rm, q)
    bottom_z = (p_s + rot @ [0.0, 0.0, 0.170])[2]        # can bottom, tool z = 0.170 m
    block = spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.05, 0.02],
                                    pos=[p_tcp[0] + 0.03, p_tcp[1], bottom_z - 0.02 + 2e-5])
    block.contype, block.conaffinity = 1, 2
    model = spec.compile()
    model.body_gravcomp[:] = 0.0
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.qacc[:] = q, 0.0, 0.0
    mujoco.mj_inverse(model, data)
    tool = model.body('tool').id
    ref = np.zeros(6)
    f6 = np.zeros(6)
    assert data.ncon >= 1
    for i in range(data.ncon):
        con = data.contact[i]
        b1, b2 = model.geom_bodyid[con.geom[0]], model.geom_bodyid[con.geom[1]]
        assert tool in (b1, b2)
        mujoco.mj_contactForce(model, data, i, f6)
        f_world = con.frame.reshape(3, 3).T @ f6[:3]
        f_on_env = f_world if b1 == tool else -f_world
        ref[:3] += f_on_env
        ref[3:] += np.cross(con.pos - p_tcp, f_on_env)
    assert ref[2] < -1.0          # physically: the can presses the block down
    w = compensate(mujoco_raw(model, data), rot, p_s, p_tcp,
                   ToolPayload.from_tool('watering_can'), G)
    print(f'contact under the can: {data.ncon} contacts, wrench {np.round(ref, 3)}, '
          f'|compensated - contact forces| = {np.abs(w - ref).max():.1e}')
    np.testing.assert_allclose(w, ref, atol=1e-6 * max(1.0, np.abs(ref).max()))


def test_mujoco_moving_inertial_compensation(watering):
    model, data, rm = watering
    rng = np.random.default_rng(4)
    payload = ToolPayload.from_tool('watering_can')
    sensor = FTSensor(model, data, inertia_compensation=True)
    gravity_only_err = []
    for q in free_configurations(model, data, rng, 5):
        dq, ddq = rng.normal(0, 1.0, 7), rng.normal(0, 6.0, 7)
        data.qpos[:], data.qvel[:], data.qacc[:] = q, dq, ddq
        mujoco.mj_inverse(model, data)
        rot, p_s, p_tcp, motion = pin_kinematics(rm, q, dq, ddq)
        raw = mujoco_raw(model, data)
        w = compensate(raw, rot, p_s, p_tcp, payload, G, **motion)
        np.testing.assert_allclose(w, 0.0, atol=1e-6)
        np.testing.assert_allclose(sensor.read(), w, atol=1e-6)
        np.testing.assert_allclose(raw_from_contact(np.zeros(6), rot, p_s, p_tcp, payload, G,
                                                    **motion), raw, atol=1e-6)
        gravity_only_err.append(np.abs(compensate(raw, rot, p_s, p_tcp, payload, G)).max())
    assert min(gravity_only_err) > 0.3      # the test is not blind to the inertial term


def test_estimate_bias_and_tare():
    rng = np.random.default_rng(5)
    payload = ToolPayload.from_tool('watering_can')
    rot = random_rotations(rng, 20)
    raw = raw_from_contact(np.zeros(6), rot, np.zeros(3), np.zeros(3), payload.with_bias(BIAS),
                           G)
    b = ftc.estimate_bias(raw, rot, payload, G)
    np.testing.assert_allclose(b, BIAS, atol=1e-12)
    np.testing.assert_allclose(compensate(raw, rot, np.zeros(3), np.zeros(3),
                                          payload.with_bias(b), G), 0.0, atol=1e-12)


def test_payload_validation_and_dict():
    p = ToolPayload.from_tool('watering_can', bias=BIAS)
    back = ToolPayload.from_dict(yaml.safe_load(yaml.safe_dump(p.to_dict())))
    assert back.mass == p.mass
    np.testing.assert_array_equal(back.com, p.com)
    np.testing.assert_array_equal(back.inertia, p.inertia)
    np.testing.assert_array_equal(back.bias, p.bias)
    with pytest.raises(ValueError):
        p.com[0] = 1.0                    # read-only
    with pytest.raises(ValueError, match=r"tool\.yaml: missing field 'com_m'"):
        ToolPayload.from_dict({'mass_kg': 1.0}, source='tool.yaml')
    with pytest.raises(ValueError, match=r'x\.yaml: invalid field: payload bias must have '
                                         r'shape \(6,\)'):
        ToolPayload.from_dict({'mass_kg': 1.0, 'com_m': [0, 0, 0], 'bias': [0] * 5}, 'x.yaml')
    with pytest.raises(ValueError, match='mass must be finite and >= 0'):
        ToolPayload(-1.0, np.zeros(3))
    with pytest.raises(ValueError, match='positive semi-definite'):
        ToolPayload(1.0, np.zeros(3), inertia=-np.eye(3))
    with pytest.raises(ValueError, match='symmetric'):
        ToolPayload(1.0, np.zeros(3), inertia=np.triu(np.ones((3, 3))))


def test_compensate_input_errors():
    p = ToolPayload(1.0, np.zeros(3))
    z = np.zeros(3)
    with pytest.raises(ValueError, match='R_base_sensor is not a rotation matrix'):
        compensate(np.zeros(6), 1.01 * np.eye(3), z, z, p)
    with pytest.raises(ValueError, match=r'R_base_sensor \(index \(1,\)\) is not a rotation.*det '
                                         r'= -1'):
        compensate(np.zeros((2, 6)), np.stack([np.eye(3), -np.eye(3)]), z, z, p)
    with pytest.raises(ValueError, match='raw_sensor contains non-finite'):
        compensate([0, 0, np.nan, 0, 0, 0], np.eye(3), z, z, p)
    with pytest.raises(ValueError, match=r'raw_sensor must have shape \(6,\)'):
        compensate(np.zeros(5), np.eye(3), z, z, p)
    with pytest.raises(ValueError, match='batch shapes do not match'):
        compensate(np.zeros((4, 6)), random_rotations(np.random.default_rng(0), 3), z, z, p)
    with pytest.raises(TypeError, match='payload must be a ToolPayload'):
        compensate(np.zeros(6), np.eye(3), z, z, {'mass_kg': 1.0})


# ------------------------------------------------------------------ ft_calibration
def static_readings(rot, mass, com, bias, rng=None, noise=(0.0, 0.0)):
    """The textbook static model, written out independently of both modules:
    F_i = m R_i^T g + b_F, tau_i = c x (m R_i^T g) + b_tau (sensor frame)."""
    out = []
    for r in rot:
        f_g = mass * r.T @ G
        out.append(np.r_[f_g + bias[:3], np.cross(com, f_g) + bias[3:]])
    out = np.array(out)
    if rng is not None:
        out[:, :3] += rng.normal(0, noise[0], (len(rot), 3))
        out[:, 3:] += rng.normal(0, noise[1], (len(rot), 3))
    return out


def test_calibration_recovers_watering_can_with_sim_noise():
    truth = ToolPayload.from_tool('watering_can')
    assert truth.mass == pytest.approx(0.98)
    rng = np.random.default_rng(6)
    errs = []
    for trial in range(30):
        # 8 poses: the suggested ring, each perturbed by a few degrees (a real arm
        # never reaches them exactly; the measured R_i are used)
        rot = np.array([r @ rot_about(rng.standard_normal(3), math.radians(3) * rng.random())
                        for r in suggest_orientations(8, math.radians(45))])
        raw = static_readings(rot, truth.mass, truth.com, BIAS, rng, SENSOR_NOISE_DEFAULT)
        res = calibrate(raw, rot, G, frame='tool')
        errs.append([abs(res.mass - truth.mass) / truth.mass,
                     np.linalg.norm(res.com - truth.com),
                     np.abs(res.bias[:3] - BIAS[:3]).max(),
                     np.abs(res.bias[3:] - BIAS[3:]).max(),
                     res.force_rms, res.torque_rms])
        assert res.n_poses == 8 and res.residuals.shape == (8, 6)
        assert res.force_condition < 4 and res.torque_condition < 5
    errs = np.array(errs)
    worst = errs.max(axis=0)
    print(f'30 trials, 8 poses at 45 deg, noise {SENSOR_NOISE_DEFAULT}: worst mass error '
          f'{worst[0] * 100:.3f} %, com {worst[1] * 1e3:.3f} mm, b_F {worst[2]:.4f} N, '
          f'b_tau {worst[3]:.5f} Nm; mean RMS residual {errs[:, 4].mean():.4f} N, '
          f'{errs[:, 5].mean():.5f} Nm')
    assert worst[0] < 0.01 and worst[1] < 2e-3 and worst[2] < 0.05 and worst[3] < 0.005
    # the residuals estimate the noise: sqrt((24 - p) / 24) * std
    assert errs[:, 4].mean() == pytest.approx(0.03 * math.sqrt(20 / 24), rel=0.15)
    assert errs[:, 5].mean() == pytest.approx(0.0015 * math.sqrt(18 / 24), rel=0.15)


def test_calibration_error_matches_least_squares_theory():
    """Over 300 noisy trials the estimates are unbiased and their spread is the
    sigma^2 (A^T A)^-1 of linear least squares (so the single-reading errors quoted in the
    handoff are the estimator's, not luck); averaging k readings per pose divides by sqrt k."""
    truth = ToolPayload.from_tool('watering_can')
    rot = suggest_orientations(8, math.radians(45))
    a_f, a_t = cal.design_matrices(rot, G)
    sf, st = SENSOR_NOISE_DEFAULT
    sig_f = sf * np.sqrt(np.diag(np.linalg.inv(a_f.T @ a_f)))     # (m|g|, b_F) [N]
    sig_t = st * np.sqrt(np.diag(np.linalg.inv(a_t.T @ a_t)))     # (m|g|c, b_tau) [Nm]
    weight = truth.mass * 9.81
    # c = (m|g|c) / (m|g|): the weight's error propagates into c in proportion to c
    sig_c = np.hypot(sig_t[:3] / weight, truth.com * sig_f[0] / weight)
    theory = np.r_[sig_f[0] / 9.81, sig_c, sig_f[1:], sig_t[3:]]
    rng = np.random.default_rng(10)
    est = []
    for _ in range(300):
        res = calibrate(static_readings(rot, truth.mass, truth.com, BIAS, rng,
                                        SENSOR_NOISE_DEFAULT), rot, G)
        est.append(np.r_[res.mass, res.com, res.bias])
    err = np.array(est) - np.r_[truth.mass, truth.com, BIAS]
    print('std of mass [kg], com [m], bias [N, Nm]: empirical', np.round(err.std(axis=0), 5),
          'theory', np.round(theory, 5))
    np.testing.assert_allclose(err.std(axis=0), theory, rtol=0.15)
    assert np.all(np.abs(err.mean(axis=0)) < 4 * theory / math.sqrt(300))


def test_calibration_from_mujoco_at_ik_poses():
    """The suggested orientations reached by IK on the Panda, read from MuJoCo's sensors
    with noise and bias: the estimate matches MuJoCo's compiled body of the can."""
    rm = RobotModel('watering_can')
    model = build_model('watering')
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    p_tcp0, _ = rm.tcp_pose(HOME_Q['empty'])
    rots, raws = [], []
    tcp_from_sensor = np.diag([1.0, -1.0, -1.0])      # tcp = tool frame rotated pi about x
    for r in suggest_orientations(8, math.radians(45)):
        q = rm.inverse_kinematics(p_tcp0, quat_from_matrix(r @ tcp_from_sensor),
                                  HOME_Q['empty'])
        data.qpos[:], data.qvel[:], data.qacc[:] = q, 0.0, 0.0
        mujoco.mj_inverse(model, data)
        assert data.ncon == 0
        _, rot = rm.frame_pose(q, 'tool')
        np.testing.assert_allclose(rot, r, atol=1e-6)
        noise = np.r_[rng.normal(0, 0.03, 3), rng.normal(0, 0.0015, 3)]
        rots.append(rot)
        raws.append(mujoco_raw(model, data) + BIAS + noise)
    res = calibrate(np.array(raws), np.array(rots), model.opt.gravity)
    tool = model.body('tool').id
    assert res.mass == pytest.approx(model.body_mass[tool], rel=0.01)
    assert np.linalg.norm(res.com - model.body_ipos[tool]) < 2e-3
    assert np.abs(res.bias[:3] - BIAS[:3]).max() < 0.05
    assert np.abs(res.bias[3:] - BIAS[3:]).max() < 0.005
    # the calibrated payload compensates a fresh reading at another pose to ~ noise
    q = HOME_Q['watering'] + 0.3
    data.qpos[:], data.qvel[:], data.qacc[:] = q, 0.0, 0.0
    mujoco.mj_inverse(model, data)
    assert data.ncon == 0
    rot, p_s, p_tcp, _ = pin_kinematics(rm, q)
    w = compensate(mujoco_raw(model, data) + BIAS, rot, p_s, p_tcp, res.to_payload(), G)
    assert np.abs(w[:3]).max() < 0.05 and np.abs(w[3:]).max() < 0.01


@pytest.mark.parametrize('case, pattern', [
    ('equal', r'spans only 0 dimension'),
    ('about_gravity', r'spans only 0 dimension'),
    ('two_orientations', r'torque parameters not identifiable.*spans only 1 dimension'),
    ('small_tilts', r'varies by only 1.95 deg between poses / condition number 173 > limit 30'),
])
def test_degenerate_pose_sets_are_refused(case, pattern):
    rng = np.random.default_rng(8)
    tilted = DOWN @ rot_about([1.0, 0.5, 0.0], math.radians(30))
    if case == 'equal':
        rot = np.repeat(tilted[None], 8, axis=0)
    elif case == 'about_gravity':      # rotations about the base z (gravity) axis only
        rot = np.array([rot_about([0, 0, 1], a) @ tilted for a in rng.uniform(-3, 3, 8)])
    elif case == 'two_orientations':
        rot = np.array([DOWN, tilted] * 4)
    else:                              # 1 deg tilts: spans 2D but poorly conditioned
        rot = suggest_orientations(8, math.radians(1.0))
    raw = static_readings(rot, 0.98, [0.004, 0.0, 0.108], BIAS)
    with pytest.raises(ValueError, match=r'pose set is degenerate') as exc:
        calibrate(raw, rot, G)
    assert re.search(pattern, str(exc.value)), str(exc.value)
    assert "add poses tilted about the sensor's x and y axes" in str(exc.value)


def test_calibration_input_errors():
    rot = suggest_orientations(8)
    raw = static_readings(rot, 0.98, [0.0, 0.0, 0.1], BIAS)
    with pytest.raises(ValueError, match='at least 3 poses; got 2'):
        calibrate(raw[:2], rot[:2], G)
    bad = raw.copy()
    bad[3, 4] = np.inf
    with pytest.raises(ValueError, match='raw_wrenches contains non-finite'):
        calibrate(bad, rot, G)
    squashed = rot.copy()
    squashed[5] *= 0.98
    with pytest.raises(ValueError, match=r'rotations \(index \(5,\)\) is not a rotation matrix'):
        calibrate(raw, squashed, G)
    with pytest.raises(ValueError, match='has 8 poses but rotations has 7'):
        calibrate(raw, rot[:7], G)
    with pytest.raises(ValueError, match=r'rotations must have shape \(N, 3, 3\)'):
        calibrate(raw, rot[0], G)
    with pytest.raises(ValueError, match='not positive: the readings must be the wrench acting '
                                         'ON the sensor'):
        calibrate(-raw, rot, G)                      # the other sign convention
    with pytest.raises(ValueError, match='gravity must be a non-zero'):
        calibrate(raw, rot, np.zeros(3))


def test_suggested_orientations():
    for tilt, (c_f, c_t) in ((60, (1.89, 2.38)), (45, (2.61, 3.44)), (30, (4.01, 5.48))):
        rot = suggest_orientations(8, math.radians(tilt))
        assert rot.shape == (8, 3, 3)
        ftc.check_rotation(rot)
        np.testing.assert_allclose(rot[0], DOWN)
        # gravity in the sensor frame is tilted by exactly `tilt` from the start
        u = np.einsum('nji,j->ni', rot, G / 9.81)
        np.testing.assert_allclose(np.degrees(np.arccos(u[1:] @ u[0])), tilt, atol=1e-9)
        a_f, a_t = cal.design_matrices(rot, G)
        assert np.linalg.cond(a_f) == pytest.approx(c_f, abs=0.01)
        assert np.linalg.cond(a_t) == pytest.approx(c_t, abs=0.01)
        assert cal.gravity_span(rot, G) == 3
    assert len(suggest_orientations(3)) == 3
    with pytest.raises(ValueError, match='n_poses must be an integer >= 3'):
        suggest_orientations(2)


# ------------------------------------------------------------------ YAML
def test_yaml_round_trip_and_layout(tmp_path):
    rot = suggest_orientations(8)
    rng = np.random.default_rng(9)
    res = calibrate(static_readings(rot, 0.98, [0.004, 0.0, 0.108], BIAS, rng,
                                    SENSOR_NOISE_DEFAULT), rot, G, frame='tool')
    path = tmp_path / 'ft_payload.yaml'
    write_calibration(path, res)
    raw = yaml.safe_load(path.read_text())
    assert list(raw) == ['mass_kg', 'com_m', 'bias', 'frame', 'residuals', 'condition',
                         'n_poses', 'date']
    assert raw['frame'] == 'tool' and raw['n_poses'] == 8 and isinstance(raw['date'], str)
    back = read_calibration(path)
    assert back.mass == res.mass and back.n_poses == 8 and back.frame == 'tool'
    np.testing.assert_array_equal(back.com, res.com)
    np.testing.assert_array_equal(back.bias, res.bias)
    assert (back.force_rms, back.torque_condition) == (res.force_rms, res.torque_condition)
    # the adapter node's payload straight from the file
    p = ToolPayload.from_dict(raw, source=str(path))
    np.testing.assert_array_equal(p.bias, res.bias)


@pytest.mark.parametrize('edit, pattern', [
    (lambda d: d.pop('com_m'), r"missing field 'com_m'"),
    (lambda d: d.update(mass_kg=-0.5), r"field 'mass_kg' must be a finite number > 0 \[kg\]"),
    (lambda d: d.update(bias=[0.0] * 5), r"field 'bias' must be a list of 6 numbers"),
    (lambda d: d.update(com_m=[0.0, 'x', 0.0]), r"field 'com_m\[1\]' must be a finite number"),
    (lambda d: d.update(residuals=3), r"field 'residuals' must be a mapping with force_rms_n"),
    (lambda d: d.update(n_poses=2), r"field 'n_poses' must be an integer >= 3"),
    (lambda d: d.update(frame=''), r"field 'frame' must be a non-empty frame name"),
])
def test_yaml_errors_name_file_and_field(tmp_path, edit, pattern):
    rot = suggest_orientations(8)
    res = calibrate(static_readings(rot, 0.98, [0.0, 0.0, 0.1], BIAS), rot, G)
    mapping = res.to_dict()
    edit(mapping)
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(mapping))
    with pytest.raises(ValueError, match=r'bad\.yaml: ' + pattern):
        read_calibration(path)


def test_yaml_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match='missing.yaml not found'):
        read_calibration(tmp_path / 'missing.yaml')
    path = tmp_path / 'list.yaml'
    path.write_text('- 1\n- 2\n')
    with pytest.raises(ValueError, match=r'list\.yaml: expected a mapping'):
        read_calibration(path)
    path.write_text('mass_kg: [1\n')
    with pytest.raises(ValueError, match=r'list\.yaml: not valid YAML'):
        read_calibration(path)


def test_static_pose_collector_takes_still_distinct_poses():
    from lfd_ros.core.ft.calibration import StaticPoseCollector
    col = StaticPoseCollector(still_time=0.5, max_speed=0.01, min_angle=math.radians(15))
    r0, r1 = np.eye(3), rot_about([1.0, 0.0, 0.0], math.radians(40))
    a, b = np.arange(6.0), np.arange(6.0) + 10.0
    t = 0.0
    taken = []
    # 0.3 s still at r0, then a jump to r1 without motion (a sim reset): no mixed pose
    for k in range(300):
        taken.append(col.add(t, a, r0, 0.0)); t += 0.001
    for k in range(600):
        taken.append(col.add(t, b, r1, 0.0)); t += 0.001
    assert sum(taken) == 1 and np.allclose(col.raws[0], b) and np.allclose(col.rotations[0], r1)
    # moving, then still at an orientation only 5 deg away: not taken; at 40 deg: taken
    for speed in [0.5] * 10 + [0.0] * 600:
        col.add(t, a, rot_about([1.0, 0.0, 0.0], math.radians(35)), speed); t += 0.001
    assert len(col.raws) == 1 and math.degrees(col.last_rejected_angle) == pytest.approx(5.0)
    for k in range(600):
        col.add(t, a, r0, 0.0); t += 0.001
    assert len(col.raws) == 2 and np.allclose(col.raws[1], a)
