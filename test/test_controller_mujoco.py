"""The control law in closed loop with the MuJoCo simulation (sim_bridge.Simulation), no ROS.

The controller side uses only lfd_ros.core.robot_model (Pinocchio) and lfd_ros.core.control.law,
exactly as lfd_controller does; the plant is the simulation with joint friction, the
whiteboard contact and the simulated F/T sensor. This checks the wrench sign convention
with physics (desired F_x = +5 N into the board at +x reads back +5 N) and the force
feedback (26) with the gains of config/controller_drawing.yaml.
"""
import dataclasses
import os

import numpy as np
import pytest

from lfd_ros.core.control import law as CL
from lfd_ros.io.params import config_dir, load_params
from lfd_ros.core.robot_model import JOINT_DAMPING, JOINT_FRICTION, RobotModel
from lfd_ros.tasks import HOME_Q
from sim_bridge.sim import scenes
from sim_bridge.sim.simulation import Simulation

DT = 0.001


def law_config(task_file=None, **changes):
    """lfd_controller's law settings: the schema's defaults (LawConfig, the node's),
    overridden by the params file ``task_file`` of config/, then by ``changes``."""
    p = load_params(os.path.join(config_dir(), task_file), 'controller') if task_file else {}
    return dataclasses.replace(CL.LawConfig.from_params(p), **changes)


def controller_law(config, selection, q_nullspace):
    """The law as lfd_controller builds it (ControllerNode.build_law): the robot model's
    joint friction for the feed-forward."""
    return CL.HybridForceImpedanceLaw(config, selection=selection, q_nullspace=q_nullspace,
                                      friction_coulomb=JOINT_FRICTION,
                                      friction_viscous=JOINT_DAMPING)


def run_whiteboard(feedback, t_end, path, fd=5.0, ft_noise=(0.03, 0.0015), q0=None,
                   law_kw=None):
    """Press on the board with F_d along +x while following ``path(t) -> dy, dz``, from
    ``q0`` (default HOME_Q['whiteboard']), with lfd_controller's settings of
    config/controller_drawing.yaml (``feedback`` False: its PI gains zeroed); ``law_kw``
    changes further settings."""
    sim = Simulation('whiteboard', ft_noise=ft_noise, seed=3)
    rm = RobotModel('pen')
    q_home = HOME_Q['whiteboard'] if q0 is None else np.asarray(q0, float)
    sim.reset(q_home)
    kw = dict(law_kw or {})
    if not feedback:
        kw.update(force_kp=[0.0] * 6, force_ki=[0.0] * 6)
    cfg = law_config('controller_drawing.yaml', stiffness=[600.0] * 3 + [15.0] * 3, **kw)
    law = controller_law(cfg, [1, 0, 0, 0, 0, 0], q_home)
    rm.update(sim.q.copy(), sim.dq.copy())
    x0, quat0 = rm.tcp_position.copy(), rm.tcp_quaternion.copy()
    law.reset(tau_init=rm.gravity)
    k = CL.stiffness_matrix([600.0] * 3 + [15.0] * 3)
    wrench_d = np.array([fd, 0, 0, 0, 0, 0])
    n = int(round(t_end / DT))
    force, pos, ref = np.zeros((n, 6)), np.zeros((n, 3)), np.zeros((n, 3))
    twist, accel, h = np.zeros(6), np.zeros(6), 1e-4
    for i in range(n):
        q, dq = sim.q.copy(), sim.dq.copy()
        rm.update(q, dq)
        t = i * DT
        x_d = x0.copy()
        x_d[1:] += path(t)
        # the reference twist and acceleration, as lfd_controller derives them from the
        # setpoints (central differences of the path)
        twist[1:3] = (path(t + h) - path(t - h)) / (2.0 * h)
        accel[1:3] = (path(t + h) - 2.0 * path(t) + path(t - h)) / (h * h)
        tau = law.compute(q, dq, rm.jacobian, rm.mass_matrix, rm.nonlinear, rm.gravity,
                          rm.tcp_position, rm.tcp_quaternion, x_d, quat0, wrench_d, k,
                          sim.wrench.copy(), DT, twist, accel)
        sim.step(tau)
        force[i] = sim.sensor.wrench_true
        pos[i] = rm.tcp_position
        ref[i] = x_d
    return dict(force=force, pos=pos, ref=ref, x0=x0, law=law)


def moving_average(x, n):
    return np.convolve(x, np.ones(n) / n, mode='valid')


def _path(t):
    """Rest 3 s (reach the board), then 0.25 m along +y with a z wave in 5 s."""
    s = np.clip((t - 3.0) / 5.0, 0.0, 1.0)
    s = 0.5 - 0.5 * np.cos(np.pi * s)
    return np.array([0.25 * s, -0.05 * np.sin(np.pi * s)])


@pytest.fixture(scope='module')
def runs():
    return {'ff': run_whiteboard(False, 8.2, _path), 'fb': run_whiteboard(True, 8.2, _path)}


def test_pen_starts_in_front_of_the_board():
    rm = RobotModel('pen')
    rm.update(HOME_Q['whiteboard'], np.zeros(7))
    assert rm.tcp_position[0] < scenes.BOARD_X     # free space between tip and board


def test_desired_force_into_board_reads_back_positive(runs):
    """Sign convention with physics: F_d = +5 N along +x (the board's side) is measured
    as +5 N on the simulated F/T sensor (wrench the tool exerts on the environment)."""
    for name in ('ff', 'fb'):
        r = runs[name]
        static = r['force'][2500:3000, 0]            # pressed, not moving yet
        print(f'{name}: static F_x {static.mean():.3f} N (desired 5 N)')
        assert static.mean() > 1.0                  # pushing on the board, not pulling
        assert np.all(r['pos'][2500:3000, 0] > scenes.BOARD_X - 0.002)   # at the board
    # with feedback the static force is the desired one (joint stiction is removed)
    assert abs(runs['fb']['force'][2500:3000, 0].mean() - 5.0) < 0.1


def test_force_feedback_holds_force_while_drawing(runs):
    """Moving in y-z along the board: the 100 ms mean of F_x stays within +-0.5 N of
    5 N with feedback; the feed-forward-only error is printed (thesis: open loop)."""
    res = {}
    for name in ('ff', 'fb'):
        f = runs[name]['force'][3200:7800, 0]       # steady sliding (excludes start/stop)
        ma = moving_average(f, 100)
        res[name] = np.abs(ma - 5.0).max()
        rms = np.sqrt(np.mean((f - 5.0) ** 2))
        yz = runs[name]['pos'][3200:7800, 1:] - runs[name]['ref'][3200:7800, 1:]
        print(f'{name}: F_x mean {f.mean():.3f} N, |100 ms mean - 5| max {res[name]:.3f} N, '
              f'raw RMS error {rms:.3f} N, y-z RMS error {np.sqrt(np.mean(yz ** 2)) * 1e3:.2f} mm')
    assert res['fb'] <= 0.5
    assert res['ff'] > 2 * res['fb']                # feedback is what does it


def test_impact_and_saturation_bounded(runs):
    r = runs['fb']
    first = np.argmax(r['force'][:, 0] > 0.5)
    peak = r['force'][first:first + 300, 0].max()
    print(f'approach: contact at {first * DT:.3f} s, impact peak {peak:.2f} N')
    assert peak < 25.0
    assert r['law'].n_nonfinite == 0


def run_approach(gap, fd, approach, t_end=2.0):
    """Pen ``gap`` [m] in front of the board, F_d = ``fd`` [N] along +x from t = 0, the
    drawing configuration (PI on, friction_sign 'reference'), ``approach`` =
    friction_approach. Returns F_x (n,) [N]."""
    rm = RobotModel('pen')
    rm.update(HOME_Q['whiteboard'], np.zeros(7))
    q0 = rm.inverse_kinematics(np.array([scenes.BOARD_X - gap, -0.15, 0.55]),
                               rm.tcp_quaternion.copy(), q_init=HOME_Q['whiteboard'])
    r = run_whiteboard(True, t_end, lambda t: np.zeros(2), fd=fd, q0=q0,
                       law_kw={'friction_approach': approach})
    return r['force'][:, 0]


def test_a_small_desired_force_reaches_the_board_through_joint_stiction():
    """Pen 5 mm off the board, F_d = 1 N: J^T F_d is below the joints' Coulomb friction, so
    without the approach feed-forward (friction_approach false) stiction holds the pen in
    the air; with it (the default) the pen reaches the board and presses with 1 N (the
    PI feedback acts from its 1 N contact threshold on)."""
    stuck = run_approach(0.005, 1.0, approach=False)
    free = run_approach(0.005, 1.0, approach=True)
    t_contact = np.argmax(free > 0.8) * DT
    print(f'5 mm gap, F_d 1 N: without approach ff max F_x {stuck.max():.3f} N; with it '
          f'0.8 N at {t_contact:.3f} s, F_x over 1-2 s {free[1000:].mean():.3f} '
          f'+- {free[1000:].std():.3f} N, impact peak {free.max():.2f} N')
    assert stuck.max() < 0.1
    assert free.max() > 0.8 and t_contact < 1.0
    assert abs(free[1000:].mean() - 1.0) < 0.1


def run_empty(k, t_end, step=np.zeros(3), push=np.zeros(3), friction_scale=None):
    """Empty scene, stiffness k: desired pose = start + ``step``, while a constant force
    ``push`` [N] acts on the tool (MuJoCo xfrc_applied on the tool body: a physical push
    the controller does not know about). Returns (start position, positions (n, 3))."""
    sim = Simulation('empty')
    rm = RobotModel('none')
    cfg = law_config(stiffness=[k] * 3 + [15.0] * 3)
    if friction_scale is not None:
        cfg = dataclasses.replace(cfg, friction_compensation=friction_scale)
    law = controller_law(cfg, [0] * 6, HOME_Q['empty'])
    rm.update(sim.q.copy(), sim.dq.copy())
    x0, quat0 = rm.tcp_position.copy(), rm.tcp_quaternion.copy()
    law.reset(tau_init=rm.gravity)
    kk = CL.stiffness_matrix([k] * 3 + [15.0] * 3)
    tool = sim.model.body('tool').id
    n = int(round(t_end / DT))
    pos = np.zeros((n, 3))
    for i in range(n):
        q, dq = sim.q.copy(), sim.dq.copy()
        rm.update(q, dq)
        tau = law.compute(q, dq, rm.jacobian, rm.mass_matrix, rm.nonlinear, rm.gravity,
                          rm.tcp_position, rm.tcp_quaternion, x0 + step, quat0, np.zeros(6), kk,
                          np.zeros(6), DT)
        sim.data.xfrc_applied[tool, :3] = push
        sim.step(tau)
        pos[i] = rm.tcp_position
    return x0, pos


def run_step(step, k, friction_scale=None, t_end=2.5):
    """Step response: (overshoot fraction, final error [m])."""
    x0, pos = run_empty(k, t_end, step=step, friction_scale=friction_scale)
    axis = int(np.argmax(np.abs(step)))
    prog = (pos[:, axis] - x0[axis]) / step[axis]
    err = np.linalg.norm(pos - (x0 + step), axis=1)
    return max(prog.max() - 1.0, 0.0), err[-1]


def test_step_with_joint_friction():
    """5 cm step at K = 600 N/m against the simulated joint friction: without the friction
    feed-forward the arm sticks ~9 mm short (Coulomb friction / K); with it (config
    default) it settles within 2 mm, without overshoot."""
    step = np.array([0.05, 0.0, 0.0])
    over0, err0 = run_step(step, 600.0, friction_scale=0.0)
    over, err = run_step(step, 600.0)
    print(f'step 5 cm, K=600, MuJoCo friction: no friction ff: final error {err0 * 1e3:.2f} mm, '
          f'overshoot {over0 * 100:.2f} %; with ff: final error {err * 1e3:.2f} mm, '
          f'overshoot {over * 100:.2f} %')
    assert err < 2e-3 and over <= 0.05
    assert err0 > 2 * err


def run_push(k, push, t_end=4.0):
    """Final deflection (3,) [m] under ``push`` while holding the start pose."""
    x0, pos = run_empty(k, t_end, push=push)
    return pos[-1] - x0


def test_low_stiffness_is_visibly_softer_under_a_push():
    """The same 4 N push along y: the arm yields like a spring of the commanded stiffness,
    d = F_eff / K, with the same effective force F_eff at both stiffness levels (the
    joint stiction left after the friction feed-forward takes ~1 N of the push)."""
    push = np.array([0.0, 4.0, 0.0])
    d40, d600 = run_push(40.0, push, 6.0), run_push(600.0, push)
    f40, f600 = 40.0 * d40[1], 600.0 * d600[1]
    print(f'4 N push along y: deflection at K=40 N/m {d40[1] * 1e3:.1f} mm, at K=600 N/m '
          f'{d600[1] * 1e3:.2f} mm; K * d = {f40:.2f} N and {f600:.2f} N')
    assert d40[1] > 10 * d600[1] > 0
    assert f40 == pytest.approx(f600, rel=0.15)
    assert 2.0 < f40 < 4.05 and 2.0 < f600 < 4.05
