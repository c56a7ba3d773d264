"""The crisp_controllers path: lfd_playback's ``output: crisp`` streams and lfd_controller's
``interpolation.timing: arrival`` (docs/crisp.md).

* unit: the stiffness clamp (symmetric PSD, crisp's limits, the same in any axes, crisp's
  own entry-wise clamp then a no-op) and the wrench conversion (crisp's J^T w equals
  lfd_controller's J^T S F for the same setpoint, in base and end-effector axes);
* topic level, lfd_playback against a fake /clock: names, types and QoS of the three
  streams, 6 / 36 stiffness values within the clamps, stamps = publication time (no
  look-ahead), values against lfd-rollout's CSV of the same model converted by hand;
* topic level, lfd_sim (lockstep) + lfd_controller + lfd_playback: watering reproduced
  once by stamp (output lfd) and once by arrival from the crisp streams
  (config/playback_crisp.yaml + config/controller_crisp_topics.yaml), the tracking errors
  against the model's rollout compared; the watchdog trips once the crisp stream ends.
"""
import json
import os
import re
import threading
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from scipy.spatial.transform import Rotation
from std_msgs.msg import Float64MultiArray, String

from lfd_ros.core import quaternion as Q
from lfd_ros.core.control.crisp import clamp_stiffness, crisp_stiffness, crisp_wrench
from lfd_ros.pipeline import learn
from lfd_ros.core.synthetic import watering_demonstrations
from lfd_ros.experiment.processes import wait_until
from lfd_ros.io.model_file import LfDModel
from lfd_ros.io.params import config_dir
from lfd_ros.ros import qos
from lfd_ros.ros.conversions import pose_from_msg, stamp_to_sec

from rclpy_harness import FakeSim, ros_session, wait_log
from test_playback import _rollout_csv

RATE = 100.0
LIMITS = (900.0, 60.0, 500.0)


# ------------------------------------------------------------------------------ unit
def crisp_entrywise_clamp(k, kt=900.0, kr=60.0, kc=500.0):
    """What crisp_controllers does to a 36-value target_stiffness (parse_target_stiffness_,
    as read in its source): diagonal to [0, max], block entries to +-max, cross +-kc."""
    k = np.array(k, dtype=float).reshape(6, 6)
    lim = np.block([[np.full((3, 3), kt), np.full((3, 3), kc)],
                    [np.full((3, 3), kc), np.full((3, 3), kr)]])
    out = np.clip(k, -lim, lim)
    d = np.diag(k)
    np.fill_diagonal(out, np.clip(d, 0.0, np.diag(lim)))
    return out


def block_rotation(r):
    r6 = np.zeros((6, 6))
    r6[:3, :3] = r6[3:, 3:] = r
    return r6


def test_clamp_of_a_diagonal_is_crisps_per_axis_clamp():
    k = [1200.0, 300.0, -5.0, 80.0, 20.0, 0.0]
    np.testing.assert_array_equal(clamp_stiffness(k), np.diag([900, 300, 0, 60, 20, 0]))
    np.testing.assert_array_equal(clamp_stiffness(k, 100.0, 10.0),
                                  np.diag([100, 100, 0, 10, 10, 0]))


def test_clamp_keeps_psd_where_an_entrywise_clamp_does_not():
    # rank one, PSD: [[1000, 900], [900, 810]]; crisp's entry-wise clamp gives
    # [[900, 900], [900, 810]], determinant < 0: indefinite
    v = np.array([1000.0, 900.0, 0, 0, 0, 0]) / np.sqrt(1000.0)
    k = np.outer(v, v)
    assert np.linalg.eigvalsh(crisp_entrywise_clamp(k)).min() < -10.0
    kc = clamp_stiffness(k)
    lam = np.linalg.eigvalsh(kc)
    assert lam.min() > -1e-9 and np.isclose(lam.max(), 900.0)        # eigenvalue clamped
    # eigenvector kept: still rank one along v
    np.testing.assert_allclose(kc, 900.0 * np.outer(v, v) / (v @ v), atol=1e-9)


def test_clamp_random_full_matrices():
    rng = np.random.default_rng(4)
    for i in range(300):
        a = rng.normal(size=(6, 6)) * rng.uniform(1.0, 60.0)
        k = a @ a.T if i % 3 else a + a.T            # every third one indefinite
        lim = LIMITS if i % 2 else (rng.uniform(10, 900), rng.uniform(1, 60),
                                    rng.uniform(0.5, 50))
        kc = clamp_stiffness(k, *lim)
        assert np.array_equal(kc, kc.T)                       # crisp: |K - K^T| <= 1e-6
        scale = max(np.abs(kc).max(), 1.0)
        assert np.linalg.eigvalsh(kc).min() >= -1e-10 * scale, i
        # within crisp's limits, so its own clamp changes nothing
        np.testing.assert_allclose(crisp_entrywise_clamp(kc, *lim), kc, rtol=0, atol=1e-9)
        for blk, hi in ((kc[:3, :3], lim[0]), (kc[3:, 3:], lim[1])):
            assert np.linalg.eigvalsh(blk).max() <= hi * (1 + 1e-12) + 1e-9
        # a K already inside the limits (with margin) is kept
        if i % 3 and np.linalg.eigvalsh(k[:3, :3]).max() < lim[0] and \
                np.linalg.eigvalsh(k[3:, 3:]).max() < lim[1] and \
                np.abs(k[:3, 3:]).max() < lim[2]:
            np.testing.assert_allclose(kc, k, atol=1e-9 * scale)


def test_clamp_is_the_same_in_any_axes():
    """For a block-diagonal K the clamp commutes with a rotation of the axes: base-axis
    clamping, then rotating into the end-effector axes, is the rotated clamp."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        r6 = block_rotation(Rotation.random(random_state=rng).as_matrix())
        k = np.diag(rng.uniform(0.0, 2000.0, 3).tolist() + rng.uniform(0.0, 120.0, 3).tolist())
        np.testing.assert_allclose(clamp_stiffness(r6.T @ k @ r6),
                                   r6.T @ clamp_stiffness(k) @ r6, atol=1e-9)


def test_crisp_stiffness_selection_and_axes():
    k = np.array([600.0, 1200.0, 300.0, 15.0, 90.0, 5.0])
    s = [1, 0, 0, 0, 0, 0]
    np.testing.assert_allclose(crisp_stiffness(k, s), np.diag([0, 900, 300, 15, 60, 5]))
    np.testing.assert_allclose(crisp_stiffness(k, s, force_axis_stiffness=50.0),
                               np.diag([50, 900, 300, 15, 60, 5]))
    r = Rotation.from_rotvec([0.3, -0.8, 1.2]).as_matrix()
    r6 = block_rotation(r)
    local = crisp_stiffness(k, s, r)
    np.testing.assert_allclose(local, r6.T @ np.diag([0, 900, 300, 15, 60, 5]) @ r6,
                               atol=1e-9)
    # the force axis (base x, in the end-effector axes r^T e_x) carries no spring there
    np.testing.assert_allclose(local[:, :3] @ (r.T @ [1.0, 0.0, 0.0]), 0.0, atol=1e-9)


def test_wrench_conversion_gives_lfd_controllers_force_torque():
    """crisp: tau = J_e^T w with J_e the end-effector Jacobian in LOCAL_WORLD_ALIGNED
    (base axes) or LOCAL (end-effector axes, use_local_jacobian); lfd_controller's force
    part: tau = J^T S F_d, J at the TCP in base axes. With crisp's end_effector_frame at
    the TCP both give the same torques for the converted wrench: no sign flip."""
    from lfd_ros.core.robot_model import RobotModel
    from lfd_ros.tasks import HOME_Q
    m = RobotModel('pen')
    rng = np.random.default_rng(6)
    s = np.array([1.0, 0, 0, 0, 0, 1.0])
    for _ in range(5):
        q = np.asarray(HOME_Q['whiteboard']) + rng.normal(0, 0.2, 7)
        m.update(q, np.zeros(7))
        j = m.jacobian.copy()
        w = rng.normal(0, 5, 6)
        tau_lfd = j.T @ (s * w)
        r = Q.matrix_from_quat(m.tcp_quaternion)
        np.testing.assert_allclose(j.T @ crisp_wrench(w, s), tau_lfd, atol=1e-12)
        j_local = block_rotation(r).T @ j
        np.testing.assert_allclose(j_local.T @ crisp_wrench(w, s, r), tau_lfd, atol=1e-12)
    np.testing.assert_array_equal(crisp_wrench([5, 1, 2, 3, 4, 6], s), [5, 0, 0, 0, 0, 6])


def test_controller_default_joint_names_are_the_robot_models():
    from lfd_ros.core.robot_model import JOINT_NAMES
    from lfd_ros.nodes.controller import PARAMS
    assert tuple(PARAMS['joint_names'].default) == JOINT_NAMES


# ----------------------------------------------------------------- topic level: playback
@pytest.fixture
def ros():
    with ros_session() as session:
        yield session


@pytest.fixture(scope='module')
def pressing_model_path(tmp_path_factory):
    """A contact-task model (task drawing, S = diag(1, 0, ...)) with a pressing force
    that varies along the motion (as test_playback's)."""
    demos = watering_demonstrations(n_demos=3, duration=3.0, seed=3)
    rng = np.random.default_rng(3)
    for d in demos:
        u = d.t / d.t[-1]
        d.wrench[:, 0] = 5.0 + 2.0 * np.sin(2 * np.pi * u) + rng.normal(0, 0.05, len(u))
        d.wrench[:, 4] = 0.1 * u
        d.meta['has_wrench'] = True
    out = str(tmp_path_factory.mktemp('pressing') / 'drawing.npz')
    learn(demos, task='drawing').save(out)
    return out


class _CrispStreams:
    """The three crisp streams, each message with the simulated time of its receipt."""

    def __init__(self, h, sim, names):
        self.boxes = {}
        self.lock = threading.Lock()
        for key, typ in (('pose', PoseStamped), ('wrench', WrenchStamped),
                         ('k', Float64MultiArray)):
            box = self.boxes[key] = []

            def cb(msg, box=box):
                with self.lock:
                    box.append((sim.now, msg))
            # the same QoS as crisp's subscriptions (reliable, depth 1) would drop messages
            # while this test's executor is busy; a deep reliable queue records them all
            h.node.create_subscription(typ, names[key], cb, QoSProfile(
                depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.state = h.collect(String, '/lfd/playback/state', qos.LATCHED)

    def states(self):
        return [m.data for _, m in self.state]


def _play(group, h, model_path, sim, names, params):
    streams = _CrispStreams(h, sim, names)
    node = group.start('lfd_playback', params_file=os.path.join(config_dir(),
                                                                'playback_crisp.yaml'),
                       params=dict({'model_path': model_path, 'use_sim_time': True,
                                    'rate': RATE, 'start_from_current': False,
                                    'min_subscribers': 1}, **params))
    h.wait_for_service('/playback/start')
    assert wait_until(lambda: streams.states() == ['idle'], 10.0), streams.states()
    # this test's readers must know the writers, or they drop the first setpoints
    assert wait_until(lambda: all(h.node.count_publishers(names[k]) for k in names), 30.0)
    resp = h.start_playback()
    assert resp.success, resp.message + node.log_text()
    t_sim = sim.now       # done within the run's simulated time, then 60 s: a hang bound
    wait_until(lambda: streams.states()[-1:] == ['done'] or
               sim.now > t_sim + params['duration'] + params['hold_after'], 600.0)
    assert wait_until(lambda: streams.states()[-1:] == ['done'], 60.0), streams.states()
    time.sleep(0.3)                     # the release wrench after "done"
    # a lost reply: the node logs the same summary line
    return node, streams, resp.message if 'reply lost' not in resp.message else node.log_text()


def _graph_check(h, names, values_topic_type=Float64MultiArray):
    """Types and QoS of the playback's publishers on ``names``."""
    types = dict(h.node.get_topic_names_and_types())
    for key, typ in (('pose', 'geometry_msgs/msg/PoseStamped'),
                     ('wrench', 'geometry_msgs/msg/WrenchStamped'),
                     ('k', 'std_msgs/msg/Float64MultiArray')):
        assert types.get(names[key]) == [typ], (names[key], types.get(names[key]))
        pubs = [i for i in h.node.get_publishers_info_by_topic(names[key])
                if i.node_name == 'playback']
        assert len(pubs) == 1, pubs                              # crisp: one publisher only
        prof = pubs[0].qos_profile
        # (the history depth is not in the discovery data: CRISP_TARGET is checked below)
        assert prof.reliability == ReliabilityPolicy.RELIABLE
        assert prof.durability == DurabilityPolicy.VOLATILE
    from lfd_ros.nodes.playback import CRISP_TARGET
    assert CRISP_TARGET.depth == 1 and CRISP_TARGET.history == HistoryPolicy.KEEP_LAST
    assert not [i for i in h.node.get_publishers_info_by_topic('/lfd/desired_pose')
                if i.node_name == 'playback']                   # instead, not beside


def _table(streams, model, csv, n_k):
    """Per message: k, stamp - t0, receipt - stamp, and the values; checked for timing."""
    with streams.lock:
        poses, wrenches, ks = (list(streams.boxes[k]) for k in ('pose', 'wrench', 'k'))
    # the last wrench is the release after "done" (zero), not a setpoint
    rel_t, rel = wrenches[-1]
    assert np.allclose([rel.wrench.force.x, rel.wrench.force.y, rel.wrench.force.z,
                        rel.wrench.torque.x, rel.wrench.torque.y, rel.wrench.torque.z], 0.0)
    wrenches = wrenches[:-1]
    assert len(poses) == len(wrenches) == len(ks)
    stamps = np.array([stamp_to_sec(m.header.stamp) for _, m in poses])
    assert np.array_equal(stamps, [stamp_to_sec(m.header.stamp) for _, m in wrenches])
    recv = np.array([t for t, _ in poses])
    t0 = stamps[0]
    # the last setpoint (k_end) is also the one of any tick after its time
    k = np.minimum(np.floor((stamps - t0) * RATE + 1e-6).astype(int), n_k - 1)
    return t0, stamps, recv, k, poses, wrenches, ks


def test_playback_crisp_streams(pressing_model_path, tmp_path, ros):
    group, h, sims = ros
    sim = FakeSim(h, publish_state=False).start()
    sims.append(sim)
    model = LfDModel.load(pressing_model_path)
    s = np.asarray(model.selection)
    assert s.tolist() == [1, 0, 0, 0, 0, 0]
    duration, hold = 2.0, 0.5
    csv = _rollout_csv(pressing_model_path, str(tmp_path / 'r.csv'), 1.0 / RATE, 'K_var',
                       duration=duration, t_end=duration + hold)
    n_k = len(csv)
    results = {}
    for run, (names, params) in enumerate((
            ({'pose': '/target_pose', 'wrench': '/target_wrench', 'k': '/target_stiffness'},
             {}),
            # pointed at a controller's own topics, crisp's use_local_jacobian (end-effector
            # axes, 36 values) and lower limits that bind (K_var reaches above them)
            ({'pose': '/crisp_ctl/target_pose', 'wrench': '/crisp_ctl/target_wrench',
              'k': '/crisp_ctl/target_stiffness'},
             {'crisp.target_pose_topic': '/crisp_ctl/target_pose',
              'crisp.target_wrench_topic': '/crisp_ctl/target_wrench',
              'crisp.target_stiffness_topic': '/crisp_ctl/target_stiffness',
              'crisp.frame': 'end_effector', 'crisp.max_translational_stiffness': 300.0,
              'crisp.max_rotational_stiffness': 5.0}))):
        params = dict({'duration': duration, 'hold_after': hold}, **params)
        node, streams, msg = _play(group, h, pressing_model_path, sim, names, params)
        _graph_check(h, names)
        assert 'crisp targets on ' + names['pose'] in msg, msg
        t0, stamps, recv, k, poses, wrenches, ks = _table(streams, model, csv, n_k)
        # published when meant: setpoint k (t = k / rate of the motion) carries its
        # publication time, within one period after t0 + k / rate (a tick is late by up to
        # a period), and arrives with the clock at or after its stamp: no look-ahead
        off = stamps - t0 - k / RATE
        lag = recv - stamps
        assert k[0] == 0 and k[-1] == n_k - 1 and np.all(np.diff(k) > 0)
        assert off.min() > -1e-9 and off[:-1].max() < 1.0 / RATE + 1e-9
        # (the median: stamped at publication, not ahead by a look-ahead nor stale by one;
        # the delivery itself takes what the machine gives it)
        assert lag.min() >= -1e-9 and np.percentile(lag, 50) < 0.15, lag
        # after a late tick only the newest one is sent: a gap only where the node counted
        # a late tick (how many a loaded machine has is its matter)
        log = wait_log(node, ' late tick(s)', 30.0)
        late = int(re.search(r'done: t = [0-9.]+ s, (\d+) late tick', log).group(1))
        assert np.sum(np.diff(k) > 1) <= late, (late, np.flatnonzero(np.diff(k) > 1))
        ref = csv[k]
        got_p = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z,
                           m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                           m.pose.orientation.w] for _, m in poses])
        np.testing.assert_allclose(got_p, ref[:, 1:8], atol=1e-6)
        got_w = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                           m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]
                          for _, m in wrenches])
        got_k = [np.array(m.data) for _, m in ks]
        # the independent reference: the CSV converted by hand (scipy's rotation, clip)
        kt, kr = params.get('crisp.max_translational_stiffness', 900.0), \
            params.get('crisp.max_rotational_stiffness', 60.0)
        k_base = np.clip(ref[:, 14:20] * (1.0 - s), 0.0, [kt] * 3 + [kr] * 3)
        w_base = ref[:, 8:14] * s
        if run == 0:
            assert {len(v) for v in got_k} == {6}
            np.testing.assert_allclose(np.array(got_k), k_base, atol=1e-6)
            np.testing.assert_allclose(got_w, w_base, atol=1e-6)
        else:
            assert {len(v) for v in got_k} == {36}
            rot = Rotation.from_quat(ref[:, 4:8]).as_matrix()      # x, y, z, w: ROS order
            for i in range(len(k)):
                r6 = block_rotation(rot[i])
                kk = got_k[i].reshape(6, 6)
                assert np.array_equal(kk, kk.T)
                assert np.linalg.eigvalsh(kk).min() > -1e-9
                np.testing.assert_allclose(kk, r6.T @ np.diag(k_base[i]) @ r6, atol=1e-6)
                np.testing.assert_allclose(got_w[i], r6.T @ w_base[i], atol=1e-6)
        # within crisp's clamps, and the clamps did bind where the model asks for more
        diag = np.array([np.diag(v.reshape(6, 6)) if v.size == 36 else v for v in got_k])
        assert diag.min() >= 0.0 and diag[:, :3].max() <= kt and diag[:, 3:].max() <= kr
        # no spring on the force axis (base x; in end-effector axes r^T e_x)
        if run == 0:
            assert np.all(diag[:, 0] == 0.0)
        else:
            for i in range(len(k)):
                np.testing.assert_allclose(got_k[i].reshape(6, 6)[:, :3] @ rot[i][0],
                                           0.0, atol=1e-6)     # the CSV's rounding
        bound = np.mean(ref[:, 15:20] > [kt, kt, kr, kr, kr])
        assert np.ptp(got_w[:, 0] if run == 0 else np.linalg.norm(got_w[:, :3], axis=1)) > 1.0
        results[run] = (len(k), lag, off, bound)
        print(f'\ncrisp streams run {run}: {len(k)} of {n_k} setpoints on {names["pose"]}, '
              f'{len(got_k[0])} stiffness values; stamp - meant time max '
              f'{off[:-1].max() * 1e3:.2f} ms, receipt - stamp median '
              f'{np.median(lag) * 1e3:.2f} ms max {lag.max() * 1e3:.2f} ms; '
              f'{100 * bound:.0f} % of the K entries clamped')
        node.stop()
        assert wait_until(lambda: not h.node.get_publishers_info_by_topic(names['pose']),
                          10.0)
    assert results[1][3] > 0.05                          # the lower limits did bind


# ----------------------------------------------------------- topic level: reproduction
# The lockstep pair (lfd_sim, lfd_controller) shares one CPU, lfd_playback gets the other:
# in lockstep simulated time runs as fast as the pair computes, so a playback that gets the
# CPU late publishes late in *simulated* time by that delay times the pair's speed. The
# stamped path bridges it (look-ahead); the arrival path, like crisp, cannot. On its own
# CPU the playback answers sooner, and the pair runs slower; and the controller runs with
# the lockstep overrides, as lfd-experiment's (a tick waits for a setpoint stream that fell
# behind the simulated clock: by its look-ahead, or on arrival by its send stamps).
_CPUS = sorted(os.sched_getaffinity(0))
PAIR_CPUS = tuple(_CPUS[:1]) if len(_CPUS) > 1 else None
OTHER_CPUS = tuple(_CPUS[1:]) if len(_CPUS) > 1 else None


@pytest.fixture(scope='module')
def watering_model_path(tmp_path_factory):
    """A short watering model (synthetic demonstrations, 3 s)."""
    demos = watering_demonstrations(n_demos=3, duration=3.0, seed=1)
    out = str(tmp_path_factory.mktemp('watering') / 'watering.npz')
    learn(demos, task='watering').save(out)
    return out


def _reproduce(group, h, model_path, q0, crisp, tag, stats_dir, ctl_params=None):
    """One reproduction from the learned start; returns (t_start, poses, stats, log, the
    number of setpoints this test received)."""
    h.call('/sim/reset')
    cfg = config_dir()
    ctl_files = [os.path.join(cfg, 'controller_lockstep.yaml')] + \
        ([os.path.join(cfg, 'controller_crisp_topics.yaml')] if crisp else [])
    stats_file = os.path.join(stats_dir, f'controller_{tag}.json')
    ctl = group.start('lfd_controller', params_file=ctl_files, log_name=f'controller_{tag}',
                      cpus=PAIR_CPUS,
                      params={'task': 'watering', 'thread_priority': 0, 'lock_memory': False,
                              'watchdog_timeout': 0.5, 'stats_file': stats_file,
                              **(ctl_params or {})})
    pb_files = [os.path.join(cfg, 'playback_crisp.yaml')] if crisp else None
    topic = '/target_pose' if crisp else '/lfd/desired_pose'
    poses, setpoints, lock = [], [], threading.Lock()

    def on_pose(msg):
        p, q = pose_from_msg(msg)
        with lock:
            poses.append((stamp_to_sec(msg.header.stamp), p, q))

    def on_setpoint(msg):
        with lock:
            setpoints.append(stamp_to_sec(msg.header.stamp))
    subs = [h.node.create_subscription(PoseStamped, '/franka/ee_pose', on_pose, QoSProfile(
                depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)),
            h.node.create_subscription(PoseStamped, topic, on_setpoint, QoSProfile(
                depth=1000, reliability=ReliabilityPolicy.RELIABLE))]
    states = []
    subs.append(h.node.create_subscription(String, '/lfd/playback/state',
                                           lambda m: states.append(m.data), qos.LATCHED))
    pb = group.start('lfd_playback', params_file=pb_files, log_name=f'playback_{tag}',
                     cpus=OTHER_CPUS, params={
        'model_path': model_path, 'use_sim_time': True, 'start_from_current': False,
        'hold_after': 0.5, 'min_subscribers': 2})
    # this test's reader must know the writer (t_start is the first setpoint it receives)
    assert wait_until(lambda: h.node.count_publishers(topic) > 0, 30.0)
    resp = h.start_playback()
    assert resp.success, resp.message
    assert wait_until(lambda: states[-1:] == ['done'], 600.0), states    # a hang bound
    with lock:
        t_done = poses[-1][0]
    # the stream has ended: the controller's watchdog must trip (0.5 s)
    assert wait_until(lambda: poses[-1][0] > t_done + 1.0, 60.0)
    pb.stop()
    ctl.stop()
    for s in subs:
        h.node.destroy_subscription(s)
    with open(stats_file, encoding='utf-8') as f:
        stats = json.load(f)
    with lock:
        # stamped: setpoint k is stamped t_start + k / rate, when the arm should be there
        # (published lookahead earlier); crisp: published, and stamped, at that time
        t_start = setpoints[0]
        return t_start, list(poses), stats, ctl.log_text(), len(setpoints)


#: arrival timing in lockstep: a setpoint is sent at its stamp, the tick past the next one's
#: time (newest stamp + one period + two 1 ms ticks) waits for it, and it is placed at most
#: two ramps (config/controller_crisp_topics.yaml: 0.01 s) behind its arrival
ARRIVAL_LAG_BOUND = 1.0 / RATE + 0.002 + 2 * 0.01


def _lag_rms(rep, arrival):
    """RMS over the rollout of how far it moves in ARRIVAL_LAG_BOUND: (position [m],
    rotation [rad]); zero by stamp."""
    if not arrival:
        return 0.0, 0.0
    n = int(np.ceil(ARRIVAL_LAG_BOUND / (rep.t[1] - rep.t[0]) - 1e-9))
    dp = np.linalg.norm(rep.position[n:] - rep.position[:-n], axis=1)
    do = Q.rotation_angle(rep.quaternion[n:], rep.quaternion[:-n])
    return np.sqrt(np.mean(dp ** 2)), np.sqrt(np.mean(do ** 2))


def test_arrival_timing_from_the_crisp_streams_reproduces_watering(watering_model_path,
                                                                   tmp_path, ros):
    from lfd_ros.core.robot_model import RobotModel
    from lfd_ros.tasks import get_task
    group, h, _ = ros
    model = LfDModel.load(watering_model_path)
    task = get_task('watering')
    dmp = model.dmp
    q0 = RobotModel(task.tool).inverse_kinematics(dmp.start_position_, dmp.start_quaternion_,
                                                  q_init=task.home_q)
    group.start('lfd_sim', cpus=PAIR_CPUS, params={'mode': 'lockstep', 'scene': task.scene,
                                   'initial_q': [float(v) for v in q0], 'clock_rate': 200.0,
                                   'ee_pose_rate': 200.0, 'stats_period': 5.0})
    h.wait_for_service('/sim/reset')
    rep = model.rollout(dt=1.0 / RATE, t_end=float(dmp.tau_) + 0.5)
    errors, lag_rms = {}, {}
    for crisp in (False, True):
        tag = 'crisp_arrival' if crisp else 'stamped'
        t_start, poses, stats, log, n_sent = _reproduce(group, h, watering_model_path, q0,
                                                        crisp, tag, str(tmp_path))
        t = np.array([p[0] for p in poses]) - t_start
        sel = (t >= 0.0) & (t <= rep.t[-1])
        pos = np.array([p[1] for p in poses])[sel]
        quat = np.array([p[2] for p in poses])[sel]
        t = t[sel]
        ref_p = np.column_stack([np.interp(t, rep.t, rep.position[:, i]) for i in range(3)])
        ref_q = Q.interpolate(rep.t, rep.quaternion, t)
        e_p = np.linalg.norm(pos - ref_p, axis=1)
        e_o = Q.rotation_angle(quat, ref_q)
        errors[tag] = (np.sqrt(np.mean(e_p ** 2)), np.sqrt(np.mean(e_o ** 2)))
        print(f'\nwatering, {tag}: {len(t)} poses over {t[-1]:.2f} s; RMS error against the '
              f'rollout: position {errors[tag][0] * 1e3:.2f} mm, orientation '
              f'{np.degrees(errors[tag][1]):.3f} deg; watchdog trips '
              f'{stats["watchdog_trips"]}, rejected stiffness {stats["rejected_stiffness"]}, '
              f'restamped {stats["restamped_setpoints"]}, late {stats["late_setpoints"]}, '
              f'setpoint waits {stats["setpoint_sync_waits"]} (timed out '
              f'{stats["setpoint_sync_timeouts"]})')
        # the poses this test received (best effort: how many is the machine's matter) are
        # on the sim's 5 ms grid and cover the motion, no gap over 0.5 s of simulated time
        k = (t + t_start) * 200.0
        assert np.all(np.abs(k - np.round(k)) < 1e-6)
        assert np.diff(np.r_[0.0, t, rep.t[-1]]).max() < 0.5 and t[-1] > rep.t[-1] - 0.1
        assert stats['rejected_stiffness'] == 0 and stats['rejected_pose'] == 0
        # every setpoint sent reached the controller (both readers reliable); stamped, the
        # sync holds the clock within the look-ahead, so no tick passes one (crisp's
        # stream skips the ones a late tick passed: arrival has no use for them) -- unless
        # a wait timed out before the one at the stream's end
        # (crisp: the playback and the controller are new processes for this run, and on a
        # busy machine the controller's reader has matched the playback's writer after
        # the first setpoint in 2 of about 8 loaded runs although the writer had seen the
        # reader for match_settle: volatile setpoints, a late reader misses that one)
        lost = n_sent - stats['setpoints_pose']
        assert lost == 0 or (crisp and lost == 1), (stats['setpoints_pose'], n_sent)
        if not crisp and stats['setpoint_sync_timeouts'] <= 1:
            assert n_sent == len(rep.t), (n_sent, len(rep.t))
        assert n_sent <= len(rep.t)
        lag_rms[tag] = _lag_rms(rep, crisp)
        # none during the motion, one when the stream ended (the arrival times' watchdog)
        assert stats['watchdog_trips'] == 1, log[-2000:]
        assert 'watchdog: setpoints stale' in log
        if crisp:
            assert 'timing=arrival' in log
    (sp, so), (cp, co) = errors['stamped'], errors['crisp_arrival']
    print(f'arrival / stamped RMS error: position {cp / sp:.2f}, orientation {co / so:.2f}')
    moved = np.linalg.norm(rep.position - rep.position[0], axis=1).max()
    assert moved > 0.05 and sp < 0.2 * moved                   # it really moved, and followed
    # arrival follows the rollout late by at most the sync's bound (what a reference that
    # late moves, RMS); the same controller tracks either, so the difference is that
    (lp, lo) = lag_rms['crisp_arrival']
    print(f'arrival lag bound, RMS motion over it: {lp * 1e3:.2f} mm, {np.degrees(lo):.3f} deg')
    assert cp <= sp + lp and co <= so + lo, (cp - sp, lp, co - so, lo)
