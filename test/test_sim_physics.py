"""The simulation and its F/T sensor, in-process (no ROS): checked with physics."""
import mujoco
import numpy as np
import pytest

from lfd_ros.core.robot_model import TORQUE_LIMITS, RobotModel
from lfd_ros.tasks import HOME_Q
from sim_bridge.sim import scenes
from sim_bridge.sim.ft_sensor import contact_wrench_at_tcp
from sim_bridge.sim.mujoco_model import build_spec
from sim_bridge.sim.simulation import Simulation

G = 9.81


def contact_wrench_reference(sim):
    """Wrench the tool's geoms exert on everything they touch, at the TCP, base axes.

    Independent of the F/T sensor: summed from MuJoCo's contact forces.
    """
    m, d = sim.model, sim.data
    tool = m.body('tool').id
    p_tcp = d.site_xpos[sim.tcp_site_id]
    total = np.zeros(6)
    f6 = np.zeros(6)
    for i in range(d.ncon):
        con = d.contact[i]
        b1, b2 = m.geom_bodyid[con.geom[0]], m.geom_bodyid[con.geom[1]]
        if tool not in (b1, b2):
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        frame = con.frame.reshape(3, 3)          # rows: normal, tangents (world)
        f_world = frame.T @ f6[:3]
        # MuJoCo's contact force (normal along frame[0], from geom[0] to geom[1]) is the
        # force geom[0] exerts on geom[1].
        f_on_env = f_world if b1 == tool else -f_world
        total[:3] += f_on_env
        total[3:] += np.cross(con.pos - p_tcp, f_on_env)
    return total


def record_reference(sim):
    """Evaluate :func:`contact_wrench_reference` whenever the sensor is read (same instant:
    after the step's constraint solve, before the next kinematics); returns the list."""
    refs = []
    read = sim.sensor.read

    def read_and_reference():
        refs.append(contact_wrench_reference(sim))
        return read()

    sim.sensor.read = read_and_reference
    return refs


def settle_push(sim, rm, force, steps=1500):
    """Gravity + Coriolis compensation plus J^T F (a constant TCP force) for ``steps``."""
    wrench = np.r_[force, 0.0, 0.0, 0.0]
    for _ in range(steps):
        rm.update(sim.q, sim.dq)
        v = rm.jacobian @ sim.dq
        damping = np.r_[30.0 * v[:3], 1.0 * v[3:]]
        sim.step(rm.nonlinear + rm.jacobian.T @ (wrench - damping))


def test_push_on_board_reads_fx_positive_of_the_push_size():
    sim = Simulation('whiteboard', friction_scale=0.0)
    refs = record_reference(sim)
    rm = RobotModel('pen')
    settle_push(sim, rm, np.array([10.0, 0.0, 0.0]))
    assert sim.tcp_position()[0] == pytest.approx(scenes.BOARD_X, abs=1e-3)   # at the board
    w = sim.wrench
    assert w[0] == pytest.approx(10.0, rel=0.02)
    assert np.all(np.abs(w[1:3]) < 0.2) and np.all(np.abs(w[3:]) < 0.02)
    assert np.allclose(w, refs[-1], atol=2e-3)
    # the contact is steady at 1 kHz: no chatter over the last 200 steps
    fx = []
    for _ in range(200):
        rm.update(sim.q, sim.dq)
        sim.step(rm.nonlinear + rm.jacobian.T @ np.r_[10.0, 0, 0, 0, 0, 0])
        fx.append(sim.wrench[0])
    assert np.ptp(fx) < 0.05


def test_sensor_equals_contact_wrench_with_friction_and_sliding():
    """Joint friction on, the pen pressed and dragged along y: sensor = contact forces."""
    sim = Simulation('whiteboard')
    refs = record_reference(sim)
    rm = RobotModel('pen')
    settle_push(sim, rm, np.array([8.0, 0.0, 0.0]), steps=800)
    errs = []
    for _ in range(600):
        rm.update(sim.q, sim.dq)
        v = rm.jacobian @ sim.dq
        force = np.r_[8.0, 200.0 * (0.05 - v[1]), -40.0 * v[2], -0.5 * v[3:]]
        sim.step(rm.nonlinear + rm.jacobian.T @ force)
        errs.append(np.abs(sim.wrench - refs[-1]))
    assert sim.dq.any() and abs((rm.jacobian @ sim.dq)[1]) > 0.02   # it slid
    assert np.max(errs, axis=0)[:3].max() < 0.02 * 8.0
    # sliding along +y, the tool drags the board along +y with about mu * F_n
    assert sim.wrench[1] == pytest.approx(0.2 * sim.wrench[0], rel=0.05)


def test_hanging_weight_reads_back_its_weight():
    spec = build_spec('empty', 'none')
    weight = spec.body('tcp').add_body(name='weight', pos=[0.05, 0.0, 0.0])
    weight.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.02, 0.02], mass=0.5,
                    contype=0, conaffinity=0)
    sim = Simulation('empty', model=spec.compile())
    sim.set_hold(True)          # hold the arm still (gravcomp of the arm, not the weight)
    for _ in range(1500):
        sim.step()
    assert np.abs(sim.dq).max() < 0.01      # at rest (up to a slow wrist wobble)
    w = sim.wrench
    # the tool holds the weight up: it exerts +m g along z on it, 0.05 m off the TCP in x
    p_w = sim.data.xipos[sim.model.body('weight').id] - sim.tcp_position()
    assert w[2] == pytest.approx(0.5 * G, rel=0.02)
    assert np.allclose(w[:2], 0.0, atol=0.01 * 0.5 * G)
    assert np.allclose(w[3:], np.cross(p_w, [0.0, 0.0, 0.5 * G]), atol=0.02 * 0.5 * G * 0.05)


def test_inertia_compensation_removes_the_tools_inertial_wrench():
    """Free motion, no contact: compensated wrench ~ 0; gravity-only = m a_c (FD)."""
    sims = [Simulation('watering', friction_scale=0.0, ft_inertia_compensation=c)
            for c in (True, False)]
    rm = RobotModel('watering_can')
    tool = sims[0].model.body('tool').id
    mass = sims[0].model.body_mass[tool]
    com, w_comp, w_grav = [], [], []
    for k in range(400):
        t = k * 1e-3
        for sim in sims:
            rm.update(sim.q, sim.dq)
            excite = np.array([4.0, 6.0, 3.0, 5.0, 1.5, 1.5, 1.0]) * np.sin(12.0 * t)
            com_before = sim.data.xipos[tool].copy()
            sim.step(rm.nonlinear + excite)
        com.append(com_before)      # the wrench of a step belongs to the pre-step state
        w_comp.append(sims[0].wrench.copy())
        w_grav.append(sims[1].wrench.copy())
    com, w_comp, w_grav = map(np.array, (com, w_comp, w_grav))
    acc = (com[2:] - 2 * com[1:-1] + com[:-2]) / 1e-6
    assert np.abs(w_comp).max() < 1e-3
    assert np.abs(mass * acc).max() > 1.0         # a real inertial force to remove
    assert np.allclose(w_grav[1:-1, :3], mass * acc, atol=0.02)


def test_noise_and_bias_have_the_requested_size():
    bias = np.array([0.5, -0.2, 0.1, 0.01, 0.0, -0.02])
    sim = Simulation('empty', ft_noise=(0.03, 0.0015), ft_bias=bias, seed=4)
    sim.set_hold(True)
    readings = []
    for _ in range(3000):
        sim.step()
        readings.append(sim.wrench.copy())
    readings = np.array(readings)
    sem = np.r_[0.03, 0.03, 0.03, 0.0015, 0.0015, 0.0015] / np.sqrt(len(readings))
    assert np.all(np.abs(readings.mean(axis=0) - bias) < 4 * sem)
    assert np.allclose(readings.std(axis=0)[:3], 0.03, rtol=0.1)
    assert np.allclose(readings.std(axis=0)[3:], 0.0015, rtol=0.1)


def test_zero_torque_falls_and_gravity_torque_holds():
    sim = Simulation('empty', friction_scale=0.0)   # no stiction to hide a torque error
    rm = RobotModel('none')
    q0 = sim.q.copy()
    rm.update(q0, np.zeros(7))
    g0 = rm.gravity.copy()
    for _ in range(300):
        sim.step(np.zeros(7))
    dq = sim.q - q0
    moved = np.abs(g0) > 2.0      # joints with a real gravity load fall along -g
    assert np.all(np.sign(dq[moved]) == -np.sign(g0[moved]))
    assert np.linalg.norm(dq) > 0.05
    sim.reset()
    p0 = sim.tcp_position().copy()
    for _ in range(2000):
        rm.update(sim.q, sim.dq)
        sim.step(rm.nonlinear)
    assert np.linalg.norm(sim.tcp_position() - p0) < 1e-3


def test_teach_mode_hand_force_moves_the_arm_and_the_sensor_sees_only_contact():
    sim = Simulation('whiteboard', friction_scale=0.0)
    sim.set_teach_mode(True)
    p0 = sim.tcp_position().copy()
    for _ in range(300):      # no hand: gravity compensation holds the arm
        sim.step()
    assert np.linalg.norm(sim.tcp_position() - p0) < 1e-4
    sim.set_hand_wrench([0.0, 3.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(300):
        sim.step()
    assert sim.tcp_position()[1] - p0[1] > 0.005       # moved along +y
    assert np.abs(sim.wrench).max() < 1e-3              # no contact, no reading
    # now push the pen into the board by hand: the sensor reads the hand's push
    sim.reset()
    sim.set_hand_wrench([8.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(2500):
        sim.step(-2.0 * sim.dq)    # a little joint damping (a hand is not a spring)
    assert sim.tcp_position()[0] == pytest.approx(scenes.BOARD_X, abs=1e-3)
    assert sim.wrench[0] == pytest.approx(8.0, rel=0.02)


def test_hold_clip_and_step_split():
    sim = Simulation('empty')
    sim.step(np.full(7, 500.0))
    assert np.array_equal(sim.tau_command, TORQUE_LIMITS) and sim.n_clipped == 1
    sim.reset()
    q0 = sim.q.copy()
    sim.set_hold(True)
    for _ in range(1000):
        sim.step(np.full(7, 5.0))         # ignored while holding
    assert np.abs(sim.q - q0).max() < 2e-3
    # Simulation.step (mj_step2 + mj_step1) == mj_step on a copy
    sim2 = Simulation('empty', friction_scale=1.0)
    m, d = sim2.model, mujoco.MjData(sim2.model)
    d.qpos[:] = HOME_Q['empty']
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(0)
    for _ in range(50):
        tau = rng.normal(scale=3.0, size=7)
        sim2.step(tau)
        d.qfrc_applied[:] = tau
        mujoco.mj_step(m, d)
    assert np.allclose(sim2.q, d.qpos, atol=1e-12) and np.allclose(sim2.dq, d.qvel, atol=1e-10)


def test_a_numerical_blow_up_resets_to_the_initial_configuration():
    warnings = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warnings.append)    # not into ./MUJOCO_LOG.TXT
    try:
        _blow_up_twice()
    finally:
        mujoco.set_mju_user_warning(previous)
    assert len(warnings) == 2 and 'unstable' in warnings[0]


def _blow_up_twice():
    sim = Simulation('empty')
    for k in range(2):
        for _ in range(10):
            sim.step()
        t = sim.time
        sim.data.qvel[1] = 1e12                # as after a NaN: MuJoCo gives up
        sim.step()
        assert sim.n_diverged == k + 1
        assert sim.time == pytest.approx(t + 1e-3)     # time keeps running
        assert np.array_equal(sim.q, sim.q_initial) and not sim.dq.any()


def test_same_seed_same_run():
    runs = []
    for _ in range(2):
        sim = Simulation('whiteboard', ft_noise=(0.03, 0.0015), seed=9)
        rng = np.random.default_rng(1)
        for _ in range(200):
            sim.step(rng.normal(size=7))
        runs.append(np.r_[sim.q, sim.dq, sim.wrench])
    assert np.array_equal(runs[0], runs[1])


def test_fast_sensor_path_equals_the_reference_formula():
    sim = Simulation('watering', ft_noise=(0.0, 0.0))
    rng = np.random.default_rng(8)
    tool = sim.model.body('tool').id
    acc, vel = np.zeros(6), np.zeros(6)
    for _ in range(30):
        sim.step(rng.normal(scale=4.0, size=7))
    m, d = sim.model, sim.data
    mujoco.mj_forward(m, d)
    w = sim.sensor.read().copy()
    mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_BODY, tool, acc, 0)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, tool, vel, 0)
    rot = d.site_xmat[sim.sensor.site_id].reshape(3, 3)
    r_i = d.ximat[tool].reshape(3, 3)
    ref = contact_wrench_at_tcp(rot @ d.sensordata[:3], rot @ d.sensordata[3:6],
                                d.site_xpos[sim.sensor.site_id], d.xipos[tool],
                                d.site_xpos[sim.tcp_site_id], m.body_mass[tool], acc[3:],
                                (r_i * m.body_inertia[tool]) @ r_i.T, vel[:3], acc[:3])
    assert np.allclose(w, ref, atol=1e-12)


def test_contact_wrench_formula_static_cases():
    """The Newton-Euler formula on a hand-made case: resting tool, no contact -> 0."""
    mass, com, site, tcp = 0.7, np.array([0.1, 0.0, 0.3]), np.array([0.0, 0.0, 0.4]), \
        np.array([0.2, 0.0, 0.25])
    f_p = np.array([0.0, 0.0, mass * G])                   # sensor holds the weight
    tau_p = np.cross(com - site, f_p)                      # and its moment
    w = contact_wrench_at_tcp(f_p, tau_p, site, com, tcp, mass, np.array([0, 0, G]))
    assert np.allclose(w, 0.0, atol=1e-12)
    # an extra 5 N contact force at the TCP pointing -x (the board pushing back)
    f_env = np.array([-5.0, 0.0, 0.0])
    f_p2 = f_p - f_env
    tau_p2 = tau_p - np.cross(tcp - site, f_env)
    w = contact_wrench_at_tcp(f_p2, tau_p2, site, com, tcp, mass, np.array([0, 0, G]))
    assert np.allclose(w, [5.0, 0, 0, 0, 0, 0], atol=1e-12)


def test_sensor_low_pass_smooths_sliding_chatter_and_keeps_static_gain():
    """The sensor's internal low-pass (ft_filter_cutoff): unit static gain, and the
    make/break chatter of the rigid pen dragged along the rigid board is filtered to the
    mean contact force, as a real (filtering) F/T sensor reports it."""
    readings = {}
    for cutoff in (0.0, 60.0):
        sim = Simulation('whiteboard', ft_filter_cutoff=cutoff)
        rm = RobotModel('pen')
        settle_push(sim, rm, np.array([8.0, 0.0, 0.0]), steps=800)
        fx = []
        for _ in range(600):
            rm.update(sim.q, sim.dq)
            v = rm.jacobian @ sim.dq
            force = np.r_[8.0, 200.0 * (0.05 - v[1]), -40.0 * v[2], -0.5 * v[3:]]
            sim.step(rm.nonlinear + rm.jacobian.T @ force)
            fx.append(sim.wrench[0])
        readings[cutoff] = np.array(fx[200:])
    raw, filt = readings[0.0], readings[60.0]
    # same mean contact force (static gain 1)
    assert np.mean(filt) == pytest.approx(np.mean(raw), rel=0.05)
    # the raw reading chatters (measured std 4.0 N, 14 % zero samples); filtered: 0.4 N
    assert np.std(raw) > 1.0
    assert np.std(filt) < 0.25 * np.std(raw)
    assert np.min(filt) > 0.5 * np.mean(filt)
