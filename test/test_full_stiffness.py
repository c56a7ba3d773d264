"""Full stiffness from the covariance (stiffness.model full): the learner, the model file,
the 1 kHz stepper and, at topic level, the arm's compliance under a push along and across
the direction in which the demonstrations varied."""
import math

import numpy as np
import pytest

from lfd_ros.pipeline import learn
from lfd_ros.core.robot_model import RobotModel
from lfd_ros.tasks import HOME_Q
from lfd_ros.core.stiffness import StiffnessParams
from lfd_ros.core.synthetic import spread_demonstrations
from lfd_ros.io.model_file import LfDModel, ModelError

P = StiffnessParams()
U = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)     # the direction of the spread
V = np.array([1.0, -1.0, 0.0]) / math.sqrt(2.0)    # across it, in x-y


def _home_tcp():
    m = RobotModel('none')
    m.update(np.asarray(HOME_Q['empty'], float), np.zeros(7))
    return m.tcp_position.copy(), m.tcp_quaternion.copy()


@pytest.fixture(scope='module')
def models():
    p0, q0 = _home_tcp()
    demos = spread_demonstrations(p0, q0, direction=U)
    return {kind: learn(demos, params={'stiffness.model': kind}, task='')
            for kind in ('diagonal', 'full')}


def test_the_learned_full_stiffness_is_soft_along_the_spread_only(models):
    full, diag = models['full'], models['diagonal']
    rf, rd = full.rollout(dt=0.01), diag.rollout(dt=0.01)
    assert rf.stiffness_matrix is not None and rd.stiffness_matrix is None
    k_end = rf.stiffness_matrix[-1, :3, :3]
    # the goal: spread 8 cm along U, ~0.5 mm across: K_min along, K_max across and on z
    assert U @ k_end @ U == pytest.approx(P.k_pos_min, rel=0.05)
    assert V @ k_end @ V == pytest.approx(P.k_pos_max, rel=0.02)
    assert k_end[2, 2] == pytest.approx(P.k_pos_max, rel=0.02)
    np.testing.assert_allclose(k_end, k_end.T, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(rf.stiffness_matrix[:, :3, :3]) > 0.9 * P.k_pos_min)
    # the start: the demonstrations agree, K_max everywhere (both models)
    np.testing.assert_allclose(rf.stiffness_matrix[0, :3, :3], P.k_pos_max * np.eye(3),
                               rtol=0.02, atol=1e-6)
    # the stiffness column of the rollout is the matrix's diagonal
    np.testing.assert_allclose(rf.stiffness, np.diagonal(rf.stiffness_matrix, axis1=1,
                                                         axis2=2))
    # per base axis (27): x and y both see 8 cm / sqrt 2 and get the same stiffness
    kd = rd.stiffness[-1]
    assert kd[0] == pytest.approx(kd[1], rel=0.02) and kd[0] < 0.5 * P.k_pos_max
    # the constant modes stay diagonal
    assert full.rollout(dt=0.01, mode='K_max').stiffness_matrix is None


def test_the_full_model_file_round_trip_and_the_stepper(models, tmp_path):
    full = models['full']
    path = str(tmp_path / 'full.npz')
    full.save(path)
    back = LfDModel.load(path)
    assert back.stiffness_model == 'full'
    a, b = full.rollout(dt=0.01), back.rollout(dt=0.01)
    np.testing.assert_array_equal(a.stiffness_matrix, b.stiffness_matrix)
    # the 1 kHz stepper (lfd_playback) renders the same covariance as the rollout
    st = back.dmp.stepper()
    traj = back.dmp.rollout(dt=0.01)
    for k in range(len(traj.t)):
        if k:
            st.step(0.01)
        np.testing.assert_allclose(st.covariance(), traj.covariance[k], atol=1e-12)
    # a diagonal model has none; a full file without its covariance is refused by name
    assert models['diagonal'].dmp.stepper().covariance() is None
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != 'covariance'}
    broken = str(tmp_path / 'broken.npz')
    with open(broken, 'wb') as f:
        np.savez(f, **arrays)
    with pytest.raises(ModelError, match='broken.npz.*covariance'):
        LfDModel.load(broken)


def test_the_learner_rejects_an_unknown_stiffness_model():
    p0, q0 = _home_tcp()
    with pytest.raises(ValueError, match='stiffness.model'):
        learn(spread_demonstrations(p0, q0), params={'stiffness.model': 'tensor'})


# ---------------------------------------------------------------- topic level

def _push_displacements(model_path, push=3.0, hold=2.5, settle=1.5):
    """lfd_sim (realtime, teach mode: the sim carries the arm's weight and applies the
    hand wrench at the TCP), lfd_controller and lfd_playback with the model, holding at
    its goal; then a push of ``push`` N along U, released, the same along V. Returns the
    steady displacements [m] (along U under the U push, along V under the V push) and
    the playback's stiffness messages' lengths."""
    import threading
    import time

    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from std_msgs.msg import Float64MultiArray

    from lfd_ros.experiment.processes import wait_until
    from lfd_ros.ros import qos
    from lfd_ros.ros.conversions import fill_wrench_msg, pose_from_msg
    from rclpy_harness import ros_session

    with ros_session() as (group, h, _):
        # joint friction off (a Franka compensates its own: config/franka_ros2.yaml): the
        # static displacement is then the stiffness' alone, not where stiction stopped it
        group.start('lfd_sim', params={'mode': 'realtime', 'scene': 'empty',
                                       'teach_mode': True, 'ee_pose_rate': 200.0,
                                       'joint_friction_scale': 0.0,
                                       'thread_priority': 0, 'lock_memory': False})
        # the sim compensates gravity in teach mode: the controller must not as well
        group.start('lfd_controller', params={'gravity_compensation': False,
                                              'friction_compensation': 0.0,
                                              'thread_priority': 0, 'lock_memory': False})
        poses = h.collect(PoseStamped, '/franka/ee_pose', qos.STATE)
        ks = h.collect(Float64MultiArray, '/lfd/stiffness', qos.SETPOINT)
        group.start('lfd_playback', params={'model_path': model_path, 'use_sim_time': True,
                                            'hold_after': 120.0, 'min_subscribers': 1})
        resp = h.start_playback()
        assert resp.success, resp.message
        pub = h.node.create_publisher(WrenchStamped, '/sim/hand_wrench', qos.STATE)
        force = np.zeros(3)
        stop = threading.Event()

        def hand():                    # 100 Hz: the sim drops a hand wrench after 0.2 s
            msg = WrenchStamped()
            msg.header.frame_id = 'base'
            while not stop.is_set():
                fill_wrench_msg(msg, np.r_[force, np.zeros(3)])
                pub.publish(msg)
                time.sleep(0.01)
        th = threading.Thread(target=hand, daemon=True)
        th.start()

        def mean_position(seconds):
            t_end = time.monotonic() + seconds
            n0 = len(poses)
            assert wait_until(lambda: time.monotonic() >= t_end, seconds + 5.0)
            rows = [pose_from_msg(m)[0] for _, m in list(poses)[n0:]]
            assert len(rows) > 5, 'no franka/ee_pose'
            return np.mean(rows, axis=0)
        try:
            tau = LfDModel.load(model_path).dmp.tau_
            time.sleep(tau + 2.0)                   # the motion, then the hold at the goal
            out = []
            for d in (U, V):
                force[:] = 0.0
                time.sleep(settle)
                p_rest = mean_position(0.5)
                force[:] = push * d
                time.sleep(hold)
                p_push = mean_position(0.5)
                out.append(float((p_push - p_rest) @ d))
            force[:] = 0.0
        finally:
            stop.set()
            th.join(2.0)
        return out, {len(m.data) for _, m in list(ks)}


def test_a_push_along_and_across_the_spread(models, tmp_path):
    """The issue's test: demonstrations spread 8 cm along a 45 deg direction in x-y. Full
    K: a 3 N push along it moves the arm >= 5 times as far as across it (K_min / K_max:
    15); per base axis (27): the same both ways (x and y get the same stiffness)."""
    ratios = {}
    for kind in ('full', 'diagonal'):
        path = str(tmp_path / f'{kind}.npz')
        models[kind].save(path)
        (d_along, d_across), lengths = _push_displacements(path)
        ratios[kind] = d_along / d_across
        print(f'{kind}: push along the spread {d_along * 1e3:.2f} mm, across '
              f'{d_across * 1e3:.2f} mm, ratio {ratios[kind]:.2f}; stiffness messages of '
              f'{sorted(lengths)} values')
        assert d_along > 0.0 and d_across > 0.0
        assert lengths == ({36} if kind == 'full' else {6})
    assert ratios['full'] >= 5.0, ratios
    assert 0.7 <= ratios['diagonal'] <= 1.4, ratios
