"""lfd_playback as a real process, against lfd-rollout's CSV for the same model and goal.

The test publishes /clock (and a constant /franka/ee_pose where the playback starts from
the current pose), so the playback runs in simulated time and setpoint k (stamp
t_start + k / rate) is compared with the CSV row t = k / rate.
"""
import re
import subprocess
import sys
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Path
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import MarkerArray

from lfd_ros.ros import qos
from lfd_ros.core import quaternion as Q
from lfd_ros.pipeline import learn
from lfd_ros.experiment.processes import wait_until
from lfd_ros.io.model_file import LfDModel
from lfd_ros.ros.conversions import fill_pose_msg
from lfd_ros.core.synthetic import watering_demonstrations

from marker_check import ellipsoid_checked_axes
from rclpy_harness import ros_session, NS, FakeSim, wait_log

RATE = 100.0


@pytest.fixture
def ros():
    with ros_session() as session:
        yield session


@pytest.fixture(scope='module')
def pressing_model_path(tmp_path_factory):
    """A contact-task model (task drawing, S = diag(1, 0, ...)) with a pressing force
    that varies along the motion, so the wrench setpoints are not zero."""
    demos = watering_demonstrations(n_demos=3, duration=4.0, seed=3)
    rng = np.random.default_rng(3)
    for d in demos:
        u = d.t / d.t[-1]
        d.wrench[:, 0] = 5.0 + 2.0 * np.sin(2 * np.pi * u) + rng.normal(0, 0.05, len(u))
        d.wrench[:, 4] = 0.1 * u
        d.meta['has_wrench'] = True
    out = str(tmp_path_factory.mktemp('pressing') / 'drawing.npz')
    learn(demos, task='drawing').save(out)
    return out


def _ros_pose(p, q_wxyz):
    return [*map(float, p), *map(float, Q.xyzw_from_wxyz(q_wxyz))]


def _rollout_csv(model, out, dt, mode='K_var', start=None, goal=None, duration=None,
                 t_end=None):
    """Run the lfd-rollout CLI; returns the CSV table (rows t, x..qw, f.., k..)."""
    cmd = [sys.executable, '-m', 'lfd_ros.cli.rollout', model, '-o', out, '--dt', repr(dt),
           '--mode', mode]
    for name, pose in (('--start', start), ('--goal', goal)):
        if pose is not None:
            cmd += [name, ','.join(repr(v) for v in pose)]
    if duration is not None:
        cmd += ['--duration', repr(duration)]
    if t_end is not None:
        cmd += ['--t-end', repr(t_end)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return np.loadtxt(out, delimiter=',', skiprows=1)


class _Setpoints:
    """Subscriptions to the playback outputs."""

    def __init__(self, h):
        self.lock = h.lock
        self.pose = h.collect(PoseStamped, '/lfd/desired_pose', qos.SETPOINT)
        self.wrench = h.collect(WrenchStamped, '/lfd/desired_wrench', qos.SETPOINT)
        self.k = h.collect(Float64MultiArray, '/lfd/stiffness', qos.SETPOINT)
        self.state = h.collect(String, '/lfd/playback/state', qos.LATCHED)
        self.selection = h.collect(Float64MultiArray, '/lfd/selection', qos.LATCHED)

    def clear(self):
        for box in (self.pose, self.wrench, self.k):
            box.clear()

    def states(self):
        return [m.data for _, m in self.state]

    def settle(self, quiet=0.5, timeout=30.0):
        """Wait until no setpoint has come for ``quiet`` s of wall time: the latched
        ``done`` state can be delivered before the last setpoints, on their own readers."""
        def counts():
            with self.lock:
                return len(self.pose), len(self.wrench), len(self.k)
        deadline = time.monotonic() + timeout
        last, t_last = counts(), time.monotonic()
        while time.monotonic() - t_last < quiet and time.monotonic() < deadline:
            time.sleep(0.05)
            now = counts()
            if now != last:
                last, t_last = now, time.monotonic()

    def table(self):
        """(k, table in CSV column order) of the received setpoints, k = step index."""
        with self.lock:            # a snapshot: the subscriptions may still append
            pose, wrench, kmsgs = list(self.pose), list(self.wrench), list(self.k)
        n = min(len(pose), len(wrench), len(kmsgs))
        assert n == len(pose) == len(wrench) == len(kmsgs)
        stamps = np.array([m.header.stamp.sec * NS + m.header.stamp.nanosec
                           for _, m in pose])
        assert np.array_equal(stamps, [m.header.stamp.sec * NS + m.header.stamp.nanosec
                                       for _, m in wrench])
        assert {m.header.frame_id for _, m in pose} == {'base'}
        k = (stamps - stamps[0]) * RATE / NS
        np.testing.assert_allclose(k, np.round(k), atol=1e-6)  # stamps on the 1/rate grid
        rows = []
        for (_, mp), (_, mw), (_, mk) in zip(pose, wrench, kmsgs):
            p, o, f, t = mp.pose.position, mp.pose.orientation, mw.wrench.force, \
                mw.wrench.torque
            rows.append([p.x, p.y, p.z, o.x, o.y, o.z, o.w, f.x, f.y, f.z, t.x, t.y, t.z,
                         *mk.data])
        return np.round(k).astype(int), np.array(rows)


def _wait_done(sp, sim, seconds, node, n_states=None):
    """Wait for the playback's ``done`` (and ``n_states`` states): while FakeSim publishes
    ``seconds`` of simulated time (the run's own length: a loaded machine slows FakeSim's
    clock, not the run), then up to 60 s of wall time more. Bounds a hang, not the
    machine's speed."""
    def done():
        states = sp.states()
        return states[-1:] == ['done'] and (n_states is None or len(states) == n_states)
    t0 = sim.now
    wait_until(lambda: done() or sim.now >= t0 + seconds, 600.0)
    assert wait_until(done, 60.0), (sp.states(), sim.now - t0, node.log_text()[-3000:])
    sp.settle()


def _start_playback(group, h, model_path, **params):
    p = {'model_path': model_path, 'use_sim_time': True, 'rate': RATE}
    p.update(params)
    node = group.start('lfd_playback', params=p)
    h.wait_for_service('/playback/start')
    return node


SETPOINT_TOPICS = ('/lfd/desired_pose', '/lfd/desired_wrench', '/lfd/stiffness')


def _start_when_ready(h, timeout=15.0, wait_for=('no /clock', 'no /franka/ee_pose')):
    """playback/start, retried while the answer says the fresh node still waits for one of
    ``wait_for`` (FakeSim publishes /clock and the pose; which arrives first is up to the
    transport). First this test's readers must know the node's setpoint writers: a writer
    that has matched a reader sends to it, but a reader that has not yet discovered the
    writer drops what comes."""
    assert wait_until(lambda: all(h.node.count_publishers(t) for t in SETPOINT_TOPICS),
                      timeout), 'the setpoint publishers are not in the graph'
    return h.start_playback(timeout=timeout, wait_for=wait_for)


def _generalised_poses(model):
    """The thesis' generalisation test: start +0.05 m x, +pi/66 about y; goal +0.15 m z,
    -pi/16 about y (thesis 4.2.3)."""
    dmp = model.dmp
    start = (dmp.start_position_ + [0.05, 0.0, 0.0],
             Q.multiply(Q.quat_from_rotvec([0.0, np.pi / 66, 0.0]), dmp.start_quaternion_))
    goal = (dmp.goal_position_ + [0.0, 0.0, 0.15],
            Q.multiply(Q.quat_from_rotvec([0.0, -np.pi / 16, 0.0]), dmp.goal_quaternion_))
    return start, goal


def test_setpoints_equal_rollout_csv(pressing_model_path, tmp_path, ros):
    group, h, sims = ros
    model_path = pressing_model_path
    model = LfDModel.load(model_path)
    start, goal = _generalised_poses(model)
    sim = FakeSim(h, pose_fn=lambda t: start).start()
    sims.append(sim)
    sp = _Setpoints(h)
    live = h.collect(MarkerArray, '/lfd/live_markers', qos.INPUT)
    paths = h.collect(Path, '/lfd/mean_path', qos.LATCHED)
    duration, hold = 3.0, 1.0
    node = _start_playback(group, h, model_path, goal=_ros_pose(*goal), duration=duration,
                           hold_after=hold, stiffness_mode='K_var', start_from_current=True)
    assert wait_until(lambda: sp.states() == ['idle'], 10.0), sp.states()
    resp = _start_when_ready(h)
    assert resp.success, resp.message + node.log_text()
    assert 'start current pose, goal parameter' in resp.message
    _wait_done(sp, sim, duration + hold, node)
    assert sp.states() == ['idle', 'running', 'done']
    ks, got = sp.table()
    csv = _rollout_csv(model_path, str(tmp_path / 'r.csv'), 1.0 / RATE, 'K_var',
                       start=_ros_pose(*start), goal=_ros_pose(*goal), duration=duration,
                       t_end=duration + hold)
    assert ks[0] == 0 and ks[-1] == round((duration + hold) * RATE) == len(csv) - 1, \
        (f'received steps {ks[:3]} .. {ks[-3:]} ({len(ks)}), rollout {len(csv)} rows; '
         f'states {sp.states()}')
    # a late tick (loaded machine) re-sends the setpoints it passed that are still ahead of
    # the clock (lookahead 0.15 s: all of them for a stall shorter than that), never one
    # twice: every setpoint is there, or a gap is one of the late ticks the node counted
    assert np.all(np.diff(ks) > 0)
    log = wait_log(node, ' late tick(s)', 30.0)
    late = int(re.search(r'done: t = [0-9.]+ s, (\d+) late tick', log).group(1))
    assert np.sum(np.diff(ks) > 1) <= late, (late, ks[np.flatnonzero(np.diff(ks) > 1)])
    np.testing.assert_allclose(csv[ks, 0], ks / RATE, atol=1e-9)
    err = np.abs(got - csv[ks, 1:20])
    print(f'\nplayback vs lfd-rollout CSV: {len(ks)} of {len(csv)} setpoints, max |diff| '
          f'pose {err[:, :7].max():.2e}, wrench {err[:, 7:13].max():.2e}, stiffness '
          f'{err[:, 13:].max():.2e}')
    assert err[:, :7].max() < 1e-6 and err[:, 7:13].max() < 1e-6 and err[:, 13:].max() < 1e-6
    # setpoint 0 is the current pose the test published; stiffness really varies
    np.testing.assert_allclose(got[0, :3], start[0], atol=1e-12)
    assert np.ptp(got[:, 13]) > 50.0 and np.ptp(got[:, 7]) > 2.0 and got[:, 7].min() > 1.0
    assert [list(m.data) for _, m in sp.selection][-1] == [1.0] + [0.0] * 5  # drawing S
    # the live markers (10 Hz of the clock): each on a setpoint of its stamp, the
    # ellipsoid that setpoint's K, the arrow its force (0.01 m/N)
    by_stamp = {round(float(r[0]) * NS): r for r in np.column_stack([ks / RATE, got])}
    t_first = min(m.header.stamp.sec * NS + m.header.stamp.nanosec for _, m in sp.pose)
    assert len(live) >= 0.5 * (duration + hold) * 10.0, len(live)
    matched = 0
    for _, arr in live:
        by = {(m.ns, m.id): m for m in arr.markers}
        ell = by['desired_stiffness', 0]
        t_ns = ell.header.stamp.sec * NS + ell.header.stamp.nanosec - t_first
        row = by_stamp.get(t_ns)
        if row is None:                       # a setpoint this test's reader lost
            continue
        matched += 1
        np.testing.assert_allclose([ell.pose.position.x, ell.pose.position.y,
                                    ell.pose.position.z], row[1:4], atol=1e-12)
        ellipsoid_checked_axes(ell, np.diag(row[14:17]))
        tail, tip = ([pt.x, pt.y, pt.z] for pt in by['desired_force', 0].points)
        np.testing.assert_allclose(np.subtract(tip, tail), 0.01 * row[8:11], atol=1e-12)
    print(f'live markers: {len(live)}, {matched} on a received setpoint')
    assert matched >= 0.5 * len(live)
    # the learned mean path, latched at the start (the view draws it while the model plays)
    assert len(paths) == 1
    got_path = np.array([[ps.pose.position.x, ps.pose.position.y, ps.pose.position.z]
                         for ps in paths[0][1].poses])
    np.testing.assert_allclose(got_path, model.mean.position, atol=1e-15)

    # a constant stiffness mode, learned goal, shorter duration: still the CSV
    sp.clear()
    assert all(r.successful for r in h.set_params('playback', stiffness_mode='K_min',
                                                  goal=[], duration=1.0, hold_after=0.0))
    resp = h.call('/playback/start')
    assert resp.success, resp.message
    _wait_done(sp, sim, 1.0, node, n_states=5)
    ks, got = sp.table()
    csv = _rollout_csv(model_path, str(tmp_path / 'r2.csv'), 1.0 / RATE, 'K_min',
                       start=_ros_pose(*start), duration=1.0)
    assert np.abs(got - csv[ks, 1:20]).max() < 1e-6
    np.testing.assert_allclose(got[:, 13:], np.tile([40.0] * 3 + [3.0] * 3, (len(ks), 1)))
    assert node.alive()


def test_goal_change_is_continuous_and_bad_goals_rejected(model_path, tmp_path, ros):
    group, h, sims = ros
    model = LfDModel.load(model_path)
    sim = FakeSim(h, publish_state=False).start()
    sims.append(sim)
    sp = _Setpoints(h)
    goal_pub = h.node.create_publisher(PoseStamped, '/lfd/goal_pose', qos.INPUT)
    duration, hold = 3.0, 0.5
    node = _start_playback(group, h, model_path, duration=duration, hold_after=hold,
                           start_from_current=False, goal=[])
    wait_until(lambda: goal_pub.get_subscription_count() > 0, 10.0)
    resp = _start_when_ready(h)
    assert resp.success, resp.message
    t_start = sim.now

    def goal_msg(p, q_wxyz, frame='base'):
        msg = PoseStamped()
        msg.header.frame_id = frame
        fill_pose_msg(msg, p, q_wxyz)
        return msg

    g0, qg0 = model.dmp.goal_position_, model.dmp.goal_quaternion_
    new_goal = (g0 + [0.0, 0.05, 0.10], Q.multiply(Q.quat_from_rotvec([np.pi / 20, 0, 0]), qg0))
    assert wait_until(lambda: sim.now - t_start > 0.4, 60.0)
    goal_pub.publish(goal_msg(g0, [0.0, 0.0, 0.0, 0.0]))            # zero quaternion
    goal_pub.publish(goal_msg([np.nan, 0.0, 0.0], qg0))              # NaN position
    goal_pub.publish(goal_msg(g0 + 0.1, qg0, frame='tool'))          # another frame
    assert wait_until(lambda: sim.now - t_start > 1.0, 60.0)
    goal_pub.publish(goal_msg(*new_goal))
    _wait_done(sp, sim, duration + hold, node)
    log = wait_log(node, 'goal changed at t = ', 30.0)
    assert log.count('/lfd/goal_pose rejected') == 3, log
    for reason in ('zero quaternion', 'non-finite', "frame 'tool'"):
        assert reason in log
    assert node.alive()

    ks, got = sp.table()
    csv = _rollout_csv(model_path, str(tmp_path / 'ref.csv'), 1.0 / RATE, duration=duration,
                       t_end=duration + hold)
    dev = np.abs(got[:, :7] - csv[ks, 1:8]).max(axis=1)
    k_dev = ks[np.argmax(dev > 1e-7)]  # the stepper and the rollout agree to rounding
    # the rejected goals (at ~0.4 s) changed nothing: the CSV up to the real change, sent
    # after 1 s (taken when it arrived: during the motion, a late arrival on a loaded
    # machine aside)
    assert 0.9 * RATE <= k_dev <= ks[-1] - 25, k_dev

    # after the change: exactly the stepper with set_goal at that step (an offline replay)
    def replay(k_change):
        # the node's (the DMP's) default substep: the goal filter is discretised per substep
        st = model.dmp.stepper(tau=duration, goal_time_constant=0.1)
        outs = [st.output()]
        for k in range(1, ks[-1] + 1):
            if k == k_change:
                st.set_goal(*new_goal)
            outs.append(st.step(1.0 / RATE))
        return np.array([[*o[0], *o[1][1:], o[1][0]] for o in outs])

    errs = {kc: np.abs(replay(kc)[ks] - got[:, :7]).max() for kc in range(k_dev - 4, k_dev + 2)}
    k_change = min(errs, key=errs.get)
    assert errs[k_change] < 1e-9, errs
    assert dev[ks < k_change].max() < 1e-6

    # continuous: no step at the change larger than the normal per-step motion (the replay
    # equals the published setpoints, so it stands in for any skipped by a late tick)
    def steps(table):
        dp = np.linalg.norm(np.diff(table[:, :3], axis=0), axis=1)
        q = np.column_stack([table[:, 6], table[:, 3:6]])
        dq = Q.rotation_angle(q[1:], q[:-1])
        return dp, dq
    dp, dq = steps(replay(k_change))
    dp_ref, dq_ref = steps(csv[:, 1:8])
    window = slice(k_change - 2, k_change + 20)
    print(f'\ngoal change at step {k_change}: max step there {dp[window].max():.2e} m, '
          f'{dq[window].max():.2e} rad; unperturbed max {dp_ref.max():.2e} m, '
          f'{dq_ref.max():.2e} rad; max change of the step {np.abs(np.diff(dp))[window].max():.2e}'
          f' m (unperturbed {np.abs(np.diff(dp_ref)).max():.2e})')
    assert dp[window].max() <= 1.5 * dp_ref.max() and dq[window].max() <= 1.5 * dq_ref.max()
    assert np.abs(np.diff(dp))[window].max() <= 2.0 * np.abs(np.diff(dp_ref)).max()
    # and the motion ends at the new goal, not the learned one
    q_end = np.array([got[-1, 6], *got[-1, 3:6]])
    assert np.linalg.norm(got[-1, :3] - new_goal[0]) < np.linalg.norm(got[-1, :3] - g0)
    assert Q.rotation_angle(q_end, new_goal[1]) < Q.rotation_angle(q_end, qg0)


def test_bad_input_keeps_node_up(model_path, tmp_path, ros):
    group, h, sims = ros
    sp = _Setpoints(h)
    missing = str(tmp_path / 'nope.npz')
    node = _start_playback(group, h, missing, use_sim_time=False)
    resp = h.call('/playback/start')
    assert not resp.success and resp.message == f'cannot start: {missing}: no such model file'
    assert all(r.successful for r in h.set_params('playback', model_path=model_path))
    resp = h.call('/playback/start')  # start_from_current, but no pose is published
    assert not resp.success and 'no /franka/ee_pose received' in resp.message, resp.message
    bad = h.set_params('playback', goal=[1.0, 2.0, 3.0])
    assert not bad[0].successful and 'expected 7' in bad[0].reason
    assert all(r.successful for r in h.set_params(
        'playback', start_from_current=False, goal=[0.5, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]))
    resp = h.call('/playback/start')
    assert not resp.success and 'zero quaternion' in resp.message, resp.message
    bad = h.set_params('playback', stiffness_mode='K_huge')
    assert not bad[0].successful
    stop = h.call('/playback/stop')
    assert not stop.success and stop.message == 'not running (state idle)'
    assert all(r.successful for r in h.set_params('playback', goal=[], duration=5.0))
    resp = h.call('/playback/start')
    assert resp.success, resp.message
    again = h.call('/playback/start')
    assert not again.success and 'already running' in again.message
    stop = h.call('/playback/stop')
    assert stop.success and stop.message.startswith('stopped at t = ')
    assert wait_until(lambda: sp.states() == ['idle', 'running', 'idle'], 5.0), sp.states()
    assert node.alive()


def test_no_start_before_the_first_clock(model_path, ros):
    """use_sim_time without any /clock yet: the node's time is 0, so a start then would
    stamp the motion at t = 0 and replay it at once when the clock arrives (seen in CI
    when /franka/ee_pose came before /clock). Refused with a clear message instead."""
    group, h, _ = ros
    _start_playback(group, h, model_path, start_from_current=False)
    resp = h.start_playback(wait_for=())      # (a lost reply is asked again, not a refusal)
    assert not resp.success and 'no /clock received yet' in resp.message, resp.message


def test_no_start_before_the_controller_is_matched(model_path, ros):
    """min_subscribers: setpoints are volatile, so a start before the controller's
    subscription is matched loses the beginning of the motion (seen: a fresh controller
    got its first setpoint 2 s late). Refused while fewer are matched; the same node
    starts once the required number is there (here: the test's own subscription)."""
    group, h, sims = ros
    sims.append(FakeSim(h).start())
    sp = _Setpoints(h)
    _start_playback(group, h, model_path, start_from_current=False, min_subscribers=2)
    resp = _start_when_ready(h, wait_for=('no /clock', 'only 0 subscriber(s)'))
    assert not resp.success and 'only 1 subscriber(s) matched' in resp.message, resp.message
    assert all(r.successful for r in h.set_params('playback', min_subscribers=1))
    # match_settle: refused until the count has held for 0.5 s
    t0 = time.monotonic()
    resp = _start_when_ready(h, wait_for=('no /clock', 'no /franka/ee_pose', 'try again'))
    assert resp.success, resp.message
    assert time.monotonic() - t0 >= 0.5
    assert wait_until(lambda: sp.states()[-1:] == ['running'], 10.0), sp.states()


def test_reproduction_mapped_onto_a_tilted_surface(tmp_path, ros):
    """surface.pose: a model learned from contact on an upright board, reproduced on the
    board tilted 30 deg about y and 20 deg about z and moved: every setpoint is the
    rollout moved with the board (pose, wrench, the 36-value stiffness R6 K R6^T), the
    frame S acts in on lfd/constraint_frame is the board's rotation; the demonstrated
    surface is the identified one. The map is rebuilt here from scipy's rotation."""
    from geometry_msgs.msg import QuaternionStamped
    from scipy.spatial.transform import Rotation

    from lfd_ros.core.task_frame import demonstrated_surface_pose
    from test_constraint_frame import contact_demo
    group, h, sims = ros
    demos = [contact_demo(np.eye(3), seed=k, press=5.0 + 0.5 * k)[0] for k in range(3)]
    model = learn(demos, task='drawing')
    path = str(tmp_path / 'board.npz')
    model.save(path)
    p_d, q_d = demonstrated_surface_pose(model)
    assert Q.rotation_angle(q_d, Q.IDENTITY) < np.radians(2.0)   # upright: ~ base axes
    rot = Rotation.from_euler('zy', [20.0, 30.0], degrees=True)
    q_n = Q.multiply(Q.wxyz_from_xyzw(rot.as_quat()), q_d)
    p_n = p_d + np.array([0.02, 0.01, -0.03])
    sim = FakeSim(h).start()
    sims.append(sim)
    sp = _Setpoints(h)
    frames = h.collect(QuaternionStamped, '/lfd/constraint_frame', qos.SETPOINT)
    hold = 0.5
    node = _start_playback(group, h, path, start_from_current=False, hold_after=hold,
                           **{'surface.pose': _ros_pose(p_n, q_n)})
    assert wait_until(lambda: sp.states() == ['idle'], 10.0), sp.states()
    resp = _start_when_ready(h)
    assert resp.success, resp.message + node.log_text()
    _wait_done(sp, sim, float(model.dmp.tau_) + hold, node)
    ks, got = sp.table()
    rep = model.rollout(dt=1.0 / RATE, t_end=float(model.dmp.tau_) + hold)
    # the map T = T_n T_d^-1 by hand: R = R_n R_d^T, t = p_n - R p_d
    r = Rotation.from_quat(Q.xyzw_from_wxyz(q_n)) * Rotation.from_quat(
        Q.xyzw_from_wxyz(q_d)).inv()
    rm = r.as_matrix()
    want_p = rep.position[ks] @ rm.T + (p_n - rm @ p_d)
    want_q = (r * Rotation.from_quat(Q.xyzw_from_wxyz(rep.quaternion[ks]))).as_quat()
    got_q = got[:, 3:7]
    dq = np.minimum(np.abs(got_q - want_q).max(1), np.abs(got_q + want_q).max(1))
    r6 = np.kron(np.eye(2), rm)
    want_w = rep.wrench[ks] @ r6.T
    want_k = np.einsum('ij,njk,lk->nil', r6, np.array([np.diag(k) for k in rep.stiffness[ks]]),
                       r6).reshape(len(ks), 36)
    assert got.shape[1] == 13 + 36                  # the rotated stiffness: 36 values
    print(f'\nmapped playback: {len(ks)} setpoints, max |diff| position '
          f'{np.abs(got[:, :3] - want_p).max():.2e} m, orientation {dq.max():.2e}, wrench '
          f'{np.abs(got[:, 7:13] - want_w).max():.2e}, stiffness '
          f'{np.abs(got[:, 13:] - want_k).max():.2e}')
    assert np.abs(got[:, :3] - want_p).max() < 1e-6 and dq.max() < 1e-6
    assert np.abs(got[:, 7:13] - want_w).max() < 1e-6
    assert np.abs(got[:, 13:] - want_k).max() < 1e-4
    # the pressing force now points along the tilted normal
    f = got[np.argmax(np.linalg.norm(got[:, 7:10], axis=1)), 7:10]
    normal = rm @ Q.matrix_from_quat(q_d)[:, 0]
    assert np.degrees(np.arccos(f @ normal / np.linalg.norm(f))) < 20.0   # + friction
    # S's axes: the board's rotation with every setpoint, same stamps
    qf = np.array([[m.quaternion.x, m.quaternion.y, m.quaternion.z, m.quaternion.w]
                   for _, m in frames])
    assert len(qf) == len(ks)
    err = np.minimum(np.abs(qf - r.as_quat()).max(1), np.abs(qf + r.as_quat()).max(1))
    assert err.max() < 1e-9
    assert f'turned {np.degrees(r.magnitude()):.1f} deg from the demonstrated one ' \
        '(identified)' in node.log_text(), node.log_text()


def test_the_stiffness_profile_parameter_takes_its_deprecated_name_with_a_warning():
    """stiffness_profile is the parameter; stiffness_mode, its old name, still works when
    set (it wins, with one warning) and is checked against the same choices."""
    from lfd_ros.nodes.playback import PARAMS, stiffness_profile
    warned = []
    assert stiffness_profile({'stiffness_profile': 'K_min', 'stiffness_mode': ''},
                             warned.append) == 'K_min'
    assert warned == []
    assert stiffness_profile({'stiffness_profile': 'K_min', 'stiffness_mode': 'K_max'},
                             warned.append) == 'K_max'
    assert len(warned) == 1 and 'stiffness_mode is deprecated' in warned[0]
    assert PARAMS['stiffness_profile'].default == 'K_var'
    assert PARAMS['stiffness_mode'].default == ''
    assert PARAMS['stiffness_mode'].check('stiffness_mode', 'K_const') == 'K_const'
    with pytest.raises(ValueError):
        PARAMS['stiffness_mode'].check('stiffness_mode', 'K_huge')
