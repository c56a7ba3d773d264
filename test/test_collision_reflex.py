"""The arm's collision reflex in lfd_sim (sim_bridge/sim/reflex.py) and the push input.

In-process: the external-load estimate against an independent reference (the joint
torques ``J^T F`` of a known push on a known body, from MuJoCo's body Jacobian, and the
pushed wrench itself at the TCP), the thresholds' latch and recovery, and the brake's stop
time. Over topics (lfd_sim lockstep + lfd_controller): a push below the thresholds is
yielded to with the commanded stiffness, one above them stops the arm within 50 ms of
simulated time, the event is published on ``reflex``, lfd_controller holds (its stats count the reflex
and its held ticks), ``reflex/recover`` refuses while the push lasts and resumes after
it, and the controller resumes from the measured pose through its speed limit.
"""
import math
import threading

import mujoco
import numpy as np
import pytest

from sim_bridge.sim.reflex import (FORCE_THRESHOLDS, TORQUE_THRESHOLDS, CollisionReflex,
                                   ExternalLoadEstimator)
from sim_bridge.sim.simulation import Simulation


def _held_sim():
    """The empty scene's arm held still (gravity compensation + joint spring), no joint
    friction (which the estimate cannot know of), estimate unfiltered."""
    sim = Simulation('empty', None, friction_scale=0.0)
    est = ExternalLoadEstimator(sim._dt, cutoff=0.0)
    sim.enable_estimator(est)
    sim.set_hold(True)
    for _ in range(20):
        sim.step(None)
    return sim, est


def test_estimate_at_rest_is_zero_and_a_push_gives_its_joint_torques():
    sim, est = _held_sim()
    assert np.abs(est.tau_ext).max() < 1e-6 and np.abs(est.wrench).max() < 1e-6
    m, d = sim.model, sim.data
    bid = m.body('tcp').id
    force = np.array([4.0, -12.0, 7.0])
    sim.set_push('tcp', np.r_[force, 0.0, 0.0, 0.0])
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for _ in range(3):
        mujoco.mj_jac(m, d, jp, jr, d.xpos[bid], bid)      # at the state the step starts
        ref = jp[:, :7].T @ force
        sim.step(None)
        np.testing.assert_allclose(est.tau_ext, ref, atol=1e-6 * np.abs(ref).max())
    # the TCP body's origin is the TCP site: the estimated wrench is the push itself
    assert np.allclose(d.xpos[bid], sim.tcp_position(), atol=1e-9)
    np.testing.assert_allclose(est.wrench[:3], force, atol=0.02)
    assert np.abs(est.wrench[3:]).max() < 0.02
    # and it can fail: another force gives other torques
    assert np.abs(est.tau_ext - jp[:, :7].T @ (force + [3.0, 0.0, 0.0])).max() > 0.5


def test_push_input_names_an_unknown_body_and_zero_ends_it():
    sim, est = _held_sim()
    with pytest.raises(ValueError, match="unknown body 'nope'"):
        sim.set_push('nope', np.ones(6))
    sim.set_push('panda_link7', [0.0, 5.0, 0.0, 0.0, 0.0, 0.0])
    assert sim.push_body_id is not None
    sim.set_push('panda_link7', np.zeros(6))
    assert sim.push_body_id is None
    sim.step(None)
    assert np.abs(sim.data.xfrc_applied).max() == 0.0


def test_reflex_latches_above_a_threshold_and_recovers_only_below():
    r = CollisionReflex()
    assert r.check(np.r_[19.9, 0, 0, 0, 0, 0, 0], np.zeros(6), 1.0) is None
    ev = r.check(np.r_[0, 0, 0, -23.1, 0, 0, 0], np.zeros(6), 2.0)
    assert ev['trigger'] == 'joint_torque' and ev['index'] == 3
    assert ev['message'] == 'joint 4 external torque -23.1 Nm > 18 Nm' and ev['stamp'] == 2.0
    assert r.active and r.check(np.full(7, 99.0), np.zeros(6), 3.0) is None   # latched
    ok, why = r.recover(np.zeros(7), np.r_[0, 0, 21.0, 0, 0, 0])
    assert not ok and 'TCP external force z 21.0 N > 20 N' in why and r.active
    ok, _ = r.recover(np.zeros(7), np.zeros(6))
    assert ok and not r.active and r.count == 1
    ev = r.check(np.zeros(7), np.r_[0, 0, 0, 0, 26.0, 0], 4.0)
    assert ev['trigger'] == 'tcp_wrench' and ev['index'] == 4 and r.count == 2
    assert TORQUE_THRESHOLDS == (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
    assert FORCE_THRESHOLDS == (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)


def test_the_brake_stops_a_fast_arm_within_50_ms():
    from sim_bridge.nodes.sim import PARAMS
    sim = Simulation('empty', None)
    sim.data.qvel[:7] = [0.5, 0.5, 0.5, -0.8, 0.8, 0.8, 1.0]   # ~1 m/s at the TCP
    mujoco.mj_forward(sim.model, sim.data)
    sim.set_brake(True, PARAMS['reflex.brake_damping'].default,
                  PARAMS['reflex.brake_stiffness'].default)
    for _ in range(50):
        sim.step(np.full(7, 5.0))            # the controller keeps commanding: ignored
    assert np.abs(sim.dq).max() < 0.01
    sim.set_brake(False)
    assert np.array_equal(sim.model.dof_damping[:7], sim._damping_nominal)


# -- over topics ------------------------------------------------------------------------

class _ReflexListener:
    def __init__(self, node):
        from diagnostic_msgs.msg import DiagnosticStatus
        from lfd_ros.ros import qos
        self.msgs = []
        self.lock = threading.Lock()
        node.create_subscription(DiagnosticStatus, 'reflex', self._on, qos.LATCHED)

    def _on(self, msg):
        with self.lock:
            self.msgs.append(msg)

    def last(self):
        with self.lock:
            return self.msgs[-1] if self.msgs else None


def test_push_below_is_yielded_to_and_above_stops_the_arm_and_recovers():
    from diagnostic_msgs.msg import DiagnosticStatus
    from geometry_msgs.msg import WrenchStamped
    from std_srvs.srv import Trigger

    from lfd_ros.experiment.processes import wait_until
    from lfd_ros.ros import qos
    from lfd_ros.ros.conversions import fill_wrench_msg
    from test_controller_topics import Rig, constant

    # no joint friction: the static displacement is the stiffness' alone (a Franka
    # compensates its friction), so a push below the thresholds moves the TCP by F / K
    rig = Rig('empty', sim_params={'collision_reflex': True, 'joint_friction_scale': 0.0})
    try:
        c = rig.client
        listener = _ReflexListener(c.node)
        pub = c.node.create_publisher(WrenchStamped, 'push', qos.INPUT)
        msg = WrenchStamped()
        msg.header.frame_id = 'tcp'

        def push(f):
            fill_wrench_msg(msg, np.r_[f, 0.0, 0.0, 0.0])
            pub.publish(msg)

        p0, q0 = c.current_pose()
        k = 600.0
        c.drive(constant(p0, q0, stiffness=[k] * 3 + [30.0] * 3))
        c.wait_sim(0.5)
        assert wait_until(lambda: listener.last() is not None, 20.0), 'no reflex status'
        assert listener.last().level == DiagnosticStatus.OK
        p_rest = c.current_pose()[0]
        # below the thresholds: 8 N along y at the TCP -> F / K = 13.3 mm
        f_low = np.array([0.0, 8.0, 0.0])
        push(f_low)
        c.wait_sim(1.5)
        t, pos, _ = c.poses_since(c.t_sim - 0.3)
        d_low = float((pos.mean(axis=0) - p_rest) @ (f_low / np.linalg.norm(f_low)))
        print(f'push 8 N below the thresholds: displacement {d_low * 1e3:.2f} mm, F/K '
              f'{8.0 / k * 1e3:.2f} mm')
        # the Cartesian impedance renders K at the TCP; what else holds the arm (the
        # nullspace posture spring, not exactly decoupled from the task space, and the
        # controller's own model, Pinocchio's against MuJoCo's) stiffens it a little
        # (docs/simulation.md: 11.3 mm measured): 25 %, while a reflex would stop it at
        # well under a millimetre and a limp arm run away
        assert d_low == pytest.approx(8.0 / k, rel=0.25)
        assert listener.last().level == DiagnosticStatus.OK, listener.last().message
        push(np.zeros(3))
        c.wait_sim(1.0)
        # above: 35 N along y (tcp_wrench threshold 20 N)
        push(np.array([0.0, 35.0, 0.0]))
        assert wait_until(lambda: listener.last().level == DiagnosticStatus.ERROR, 60.0), \
            'no reflex event'
        ev = listener.last()
        values = {kv.key: kv.value for kv in ev.values}
        print(f'reflex: {ev.message}; {values}')
        assert values['trigger'] in ('tcp_wrench', 'joint_torque')
        t_ev = float(values['stamp'])
        # the setpoints move on by 5 cm: while the reflex holds none is applied
        target = p0 + np.array([0.05, 0.0, 0.0])
        c.drive(constant(target, q0, stiffness=[k] * 3 + [30.0] * 3))
        c.wait_sim(0.4)                                 # the push goes on
        t, pos, _ = c.poses_since(t_ev)
        after = t >= t_ev + 0.05
        speed = np.linalg.norm(np.diff(pos[after], axis=0), axis=1) / np.diff(t[after])
        drift = np.linalg.norm(pos[after] - pos[after][0], axis=1).max()
        print(f'after the reflex + 50 ms: peak TCP speed {speed.max() * 1e3:.2f} mm/s, '
              f'drift {drift * 1e3:.2f} mm (push still on)')
        # the brake (a stiff joint spring, heavy damping) against a 35 N push: in-process
        # 2.8 mm/s and 0.1 mm at most after 50 ms; not braked the push would move the
        # arm 35 N / 600 N/m = 58 mm
        assert speed.max() < 0.01 and drift < 0.001
        cli = c.node.create_client(Trigger, 'reflex/recover')
        assert cli.wait_for_service(timeout_sec=10.0)

        def call():
            fut = cli.call_async(Trigger.Request())
            assert wait_until(fut.done, 20.0), 'reflex/recover: no answer'
            return fut.result()
        res = call()
        assert not res.success and 'above the threshold' in res.message, res.message
        push(np.zeros(3))
        c.wait_sim(0.2)
        res = call()
        assert res.success, res.message
        assert wait_until(lambda: listener.last().level == DiagnosticStatus.OK, 20.0)
        t_ok = c.t_sim
        c.wait_sim(1.5)
        t, pos, _ = c.poses_since(t_ok)
        ok = np.diff(t) > 1e-4
        v_rec = np.linalg.norm(np.diff(pos, axis=0), axis=1)[ok] / np.diff(t)[ok]
        p_end = c.current_pose()[0]
        print(f'after recovery: peak TCP speed {v_rec.max():.3f} m/s, '
              f'{np.linalg.norm(p_end - target) * 1e3:.2f} mm from the new setpoint')
        assert np.linalg.norm(p_end - target) < 0.003   # the arm follows its controller again
        # the controller resumed from the measured pose: the 5 cm it missed are approached
        # through its speed limit (0.3 m/s), no jump
        assert 0.05 < v_rec.max() <= 0.5, v_rec.max()
        # the controller held: it saw the one reflex and counted its held ticks (a stats
        # message after the recovery: they come every 2 s of simulated time)
        c.wait_sim(2.1)
        stats = c.stats or {}
        print(f"controller: reflexes {stats.get('reflexes')}, reflex_ticks "
              f"{stats.get('reflex_ticks')}")
        assert stats.get('reflexes') == 1, stats
        # ~1 tick per ms from the event to the recovery (>= 0.6 s of simulated time)
        assert stats.get('reflex_ticks', 0) >= 500, stats
    finally:
        print(rig.sim.log_text()[-1500:])
        rig.close()
