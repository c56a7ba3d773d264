"""The robot adapter's pure part against MuJoCo's sensor and Pinocchio references."""
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from lfd_ros.core import quaternion as Q
from lfd_ros.core.ft.compensation import ToolPayload, compensate
from lfd_ros.core.robot_adapter import RobotAdapter
from lfd_ros.core.robot_model import JOINT_NAMES, RobotModel
from lfd_ros.tasks import HOME_Q
from sim_bridge.sim.ft_sensor import FTSensor
from sim_bridge.sim.mujoco_model import build_model

OFFSET = np.array([0.8, -0.5, 1.5, 0.02, -0.015, 0.01])
FR3 = tuple(f'fr3_joint{i}' for i in range(1, 8))


@pytest.fixture(scope='module')
def watering():
    model = build_model('watering')
    return model, mujoco.MjData(model)


def configurations(model, data, n, seed=3):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = HOME_Q['watering'] + rng.uniform(-0.5, 0.5, 7)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        if data.ncon == 0:
            out.append(q)
    return out


def test_pose_and_wrench_match_the_simulated_sensor(watering):
    """Raw readings + joint states (FR3 names, shuffled, with gripper joints) give
    MuJoCo's TCP pose and FTSensor's gravity-compensated contact wrench."""
    model, data = watering
    tool = model.body('tool').id
    sensor = FTSensor(model, data, inertia_compensation=False, raw=True, raw_offset=OFFSET)
    payload = ToolPayload.from_tool('watering_can', bias=OFFSET)
    ad = RobotAdapter('watering_can', FR3, payload, frame_id='ft_sensor0')
    names = list(reversed(FR3)) + ['fr3_finger_joint1']
    tcp = model.site('tcp').id
    for k, q in enumerate(configurations(model, data, 4)):
        data.qpos[:], data.qvel[:], data.qacc[:] = q, 0.0, 0.0
        data.xfrc_applied[tool] = [2.0, -3.0, 4.0, 0.1, -0.2, 0.05]
        mujoco.mj_inverse(model, data)
        w_ref = sensor.read().copy()
        t = 1_000_000 * k                                        # [ns]
        assert ad.wrench(t, sensor.raw, 'ft_sensor0') == []      # waits for its state
        pos = list(reversed(q.tolist())) + [0.04]
        pose, ready = ad.joint_state(t, names, pos, [0.0] * 8)
        np.testing.assert_allclose(pose[0], data.site_xpos[tcp], atol=1e-9)
        r = Q.matrix_from_quat(pose[1])
        np.testing.assert_allclose(r, data.site_xmat[tcp].reshape(3, 3), atol=1e-9)
        (t_out, w), = ready
        assert t_out == t
        np.testing.assert_allclose(w, w_ref, atol=1e-6)
        assert np.abs(w[:3]).max() > 2.0
    data.xfrc_applied[tool] = 0.0
    assert ad.counters['wrenches_out'] == 4 and ad.calibrated


def test_a_rotated_sensor_mounting_and_a_negated_driver(watering):
    """The same contact, read by a sensor mounted 90 deg about z and 5 mm further out,
    whose driver reports the wrench the sensor exerts (negated): the configured mounting
    and sign give the same contact wrench."""
    model, data = watering
    rm = RobotModel('watering_can')
    payload = ToolPayload.from_tool('watering_can')
    t_m = np.array([0.0, 0.0, 0.005])
    r_m = Q.matrix_from_quat([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    mount = (t_m, r_m)
    np.testing.assert_allclose(r_m @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-12)
    contact = np.array([1.0, 2.0, -3.0, 0.05, 0.1, -0.02])
    q = HOME_Q['watering'] + 0.2
    p_s, rot = rm.frame_pose(q, 'tool')
    p_tcp, _ = rm.frame_pose(q, 'tcp')
    # reading of the mounted sensor: the wrench on it, in its axes, about its origin
    from lfd_ros.core.ft.compensation import raw_from_contact
    raw_tool = raw_from_contact(contact, rot, p_s, p_tcp, payload)    # at 'tool'
    f, tau = raw_tool[:3], raw_tool[3:]
    tau_m = tau - np.cross(t_m, f)                   # about the shifted origin
    raw_m = -np.r_[r_m.T @ f, r_m.T @ tau_m]
    # the payload's com is in the sensor's own frame
    com_m = r_m.T @ (payload.com - t_m)
    ad = RobotAdapter('watering_can', JOINT_NAMES, ToolPayload(payload.mass, com_m),
                      mounting=mount, sign=-1)
    ad.joint_state(0, JOINT_NAMES, q)
    (_, w), = ad.wrench(0, raw_m)
    np.testing.assert_allclose(w, contact, atol=1e-9)
    wrong = RobotAdapter('watering_can', JOINT_NAMES, ToolPayload(payload.mass, com_m),
                         sign=-1)
    wrong.joint_state(0, JOINT_NAMES, q)
    (_, w_wrong), = wrong.wrench(0, raw_m)
    assert np.abs(w_wrong - contact)[:3].max() > 1.0


def test_bad_input_is_counted_never_published():
    ad = RobotAdapter('pen', JOINT_NAMES, frame_id='ft_sensor0', force_range=100.0,
                      torque_range=5.0)
    q = HOME_Q['drawing']
    # joint states without the configured names (an FR3 while configured for the sim)
    pose, ready = ad.joint_state(0, FR3, q)
    assert pose is None and ad.counters['joint_names'] == 1
    assert 'fr3_joint1' in ad.last_problem['joint_names']
    assert ad.joint_state(0, JOINT_NAMES, [math.nan] + list(q[1:]))[0] is None
    assert ad.counters['joint_non_finite'] == 1
    pose, _ = ad.joint_state(0, JOINT_NAMES, q)
    assert pose is not None
    good = np.array([0.1, 0.2, -2.0, 0.0, 0.01, 0.0])
    assert ad.wrench(0, [math.nan] * 6, 'ft_sensor0') == []
    assert ad.wrench(0, good * [1, 1, 60, 1, 1, 1], 'ft_sensor0') == []   # 120 N
    assert ad.wrench(0, good, 'other_frame') == []
    assert ad.wrench(-10 ** 9, good, 'ft_sensor0') == []             # 1 s older: unpaired
    c = ad.counters
    assert (c['wrench_non_finite'], c['wrench_saturated'], c['wrench_frame'],
            c['wrench_unpaired'], c['wrenches_out']) == (1, 1, 1, 1, 0)
    assert "'other_frame'" in ad.last_problem['wrench_frame']
    assert len(ad.wrench(500_000, good, 'ft_sensor0')) == 0          # newer: held
    pose, ready = ad.joint_state(1_000_000, JOINT_NAMES, q)
    assert [t for t, _ in ready] == [500_000] and c['wrenches_out'] == 1
    with pytest.raises(ValueError, match='joint_names: expected 7 distinct'):
        RobotAdapter('pen', JOINT_NAMES[:6])
    with pytest.raises(ValueError, match="sensor_frame: no frame 'sensor'"):
        RobotAdapter('pen', sensor_frame='sensor')


def test_tare_recovers_the_offset():
    rm = RobotModel('watering_can')
    payload = ToolPayload.from_tool('watering_can', bias=OFFSET)
    from lfd_ros.core.ft.compensation import raw_from_contact
    ad = RobotAdapter('watering_can', JOINT_NAMES, ToolPayload.from_tool('watering_can'))
    raws, rots = [], []
    for dq in (0.0, 0.3):
        q = HOME_Q['watering'] + dq
        p_s, rot = rm.frame_pose(q, 'tool')
        p_tcp, _ = rm.frame_pose(q, 'tcp')
        raws.append(raw_from_contact(np.zeros(6), rot, p_s, p_tcp, payload))
        rots.append(rot)
    np.testing.assert_allclose(ad.tare(raws, rots), OFFSET, atol=1e-9)


def test_inertial_compensation_from_differentiated_velocities():
    """A smooth joint motion with the tool's inertial wrench in the reading: the adapter,
    differentiating dq itself, removes it nearly as well as the exact kinematics."""
    rm = RobotModel('watering_can')
    model, data = rm.model, rm.data
    payload = ToolPayload.from_tool('watering_can')
    fid = model.getFrameId('tool')
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    from lfd_ros.core.ft.compensation import raw_from_contact
    amp, om = np.array([0.3, 0.2, 0.0, 0.3, 0.0, 0.4, 0.5]), 2 * math.pi * 0.7
    ad_i = RobotAdapter('watering_can', JOINT_NAMES, payload, inertia_compensation=True)
    ad_g = RobotAdapter('watering_can', JOINT_NAMES, payload)
    err_i, err_g = [], []
    for k in range(1500):
        t = k * 0.001
        q = HOME_Q['watering'] + amp * np.sin(om * t)
        dq = amp * om * np.cos(om * t)
        ddq = -amp * om * om * np.sin(om * t)
        pin.forwardKinematics(model, data, q, dq, ddq)
        pin.updateFramePlacements(model, data)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, lwa)
        vel = pin.getFrameVelocity(model, data, fid, lwa)
        p_s, rot = np.array(data.oMf[fid].translation), np.array(data.oMf[fid].rotation)
        p_tcp = np.array(data.oMf[model.getFrameId('tcp')].translation)
        raw = raw_from_contact(np.zeros(6), rot, p_s, p_tcp, payload, accel=acc.linear,
                               omega=vel.angular, alpha=acc.angular)
        for ad, err in ((ad_i, err_i), (ad_g, err_g)):
            ad.wrench(k * 1_000_000, raw)
            _, ready = ad.joint_state(k * 1_000_000, JOINT_NAMES, q, dq)
            if k > 500:                         # past the filter's start-up
                err.append(ready[0][1])
    rms_i = np.sqrt(np.mean(np.square(err_i), axis=0))
    rms_g = np.sqrt(np.mean(np.square(err_g), axis=0))
    assert rms_g[:3].max() > 0.3                         # the inertial wrench is there
    assert rms_i[:3].max() < 0.05 * rms_g[:3].max()      # and mostly removed
    # exact kinematics would remove it all (the compensation's own test): the remainder
    # is the 30 Hz filter's lag on ddq
    assert np.abs(compensate(raw, rot, p_s, p_tcp, payload, accel=acc.linear,
                             omega=vel.angular, alpha=acc.angular)).max() < 1e-9
