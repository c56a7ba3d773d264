"""The model's markers (lfd_ros.core.visual, lfd_ros.ros.markers) decoded from the bytes
a topic carries, against K from the saved model."""
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from lfd_ros.core import quaternion as Q
from lfd_ros.core.visual import model_shapes, setpoint_shapes, stiffness_ellipsoid
from lfd_ros.io.model_file import LfDModel
from lfd_ros.pipeline import learn
from lfd_ros.ros.markers import marker_array
from marker_check import ellipsoid_checked_axes
from test_constraint_frame import contact_demo


def test_an_ellipsoid_has_the_eigenvectors_of_k_and_radii_scale_over_lambda():
    rng = np.random.default_rng(1)
    r = Q.matrix_from_quat(Q.quat_from_rotvec(rng.normal(size=3)))
    k = r @ np.diag([200.0, 800.0, 2500.0]) @ r.T
    q, radii = stiffness_ellipsoid(k, scale=5.0)
    axes = Q.matrix_from_quat(q)
    np.testing.assert_allclose(radii, [5.0 / 200, 5.0 / 800, 5.0 / 2500])
    for i, lam in enumerate((200.0, 800.0, 2500.0)):
        np.testing.assert_allclose(k @ axes[:, i], lam * axes[:, i], atol=1e-9)
    # clipped to [2 mm, 10 cm] (in the order of the eigenvalues, ascending)
    assert np.allclose(stiffness_ellipsoid(np.diag([1.0, 1e6, 500.0]))[1], [0.1, 0.01, 0.002])


@pytest.fixture(scope='module')
def model(tmp_path_factory):
    demos = [contact_demo(np.eye(3), seed=k, press=5.0 + 0.5 * k)[0] for k in range(3)]
    path = str(tmp_path_factory.mktemp('visual') / 'm.npz')
    learn(demos, task='drawing').save(path)
    return LfDModel.load(path)


def test_markers_from_the_topic_bytes_match_the_models_stiffness(model):
    from builtin_interfaces.msg import Time
    msg = deserialize_message(serialize_message(
        marker_array(model_shapes(model), 'base', Time(sec=3))), MarkerArray)
    assert msg.markers[0].action == Marker.DELETEALL
    by_ns = {}
    for m in msg.markers[1:]:
        assert m.header.frame_id == 'base'
        by_ns.setdefault(m.ns, []).append(m)
    assert set(by_ns) == {'mean', 'sigma', 'stiffness', 'force', 'frame'}
    k6 = model.stiffness_matrices(model.sigma, 'K_var', model.covariance)
    pos = model.mean.position
    checked = 0
    for m in by_ns['stiffness']:
        c = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
        k = int(np.argmin(np.linalg.norm(pos - c, axis=1)))     # the sample it sits on
        assert np.linalg.norm(pos[k] - c) < 1e-12
        checked += ellipsoid_checked_axes(m, k6[k, :3, :3])
    assert checked >= len(by_ns['stiffness'])
    # the mean path and sigma
    line = by_ns['mean'][0]
    assert line.type == Marker.LINE_STRIP and len(line.points) == len(pos)
    assert line.points[-1].x == pos[-1, 0]
    s = by_ns['sigma'][0]
    assert s.scale.x == pytest.approx(2.0 * max(model.sigma[0, 0], 1e-4), abs=1e-15)
    # the force arrows: tail on the path, tip force_scale (0.01 m/N) times the force on
    for m in by_ns['force']:
        tail = np.array([m.points[0].x, m.points[0].y, m.points[0].z])
        k = int(np.argmin(np.linalg.norm(pos - tail, axis=1)))
        tip = np.array([m.points[1].x, m.points[1].y, m.points[1].z])
        np.testing.assert_allclose(tip - tail, 0.01 * model.mean.wrench[k, :3], atol=1e-12)


def test_a_live_setpoint_draws_its_axes_its_stiffness_and_its_force():
    from builtin_interfaces.msg import Time
    p = np.array([0.4, -0.1, 0.3])
    q = Q.normalize(np.array([0.9, 0.1, -0.3, 0.2]))
    rot = Q.matrix_from_quat(q)
    k3 = rot @ np.diag([300.0, 800.0, 150.0]) @ rot.T       # a full K, tilted axes
    msg = deserialize_message(serialize_message(marker_array(
        setpoint_shapes(p, q, k3, [0.0, 0.0, -4.0]), 'base', Time(sec=1), clear=False)),
        MarkerArray)
    by = {(m.ns, m.id): m for m in msg.markers}
    assert sorted(by) == [('desired', 0), ('desired', 1), ('desired', 2),
                          ('desired_force', 0), ('desired_stiffness', 0)]
    for a in range(3):                  # the desired pose's axes, 0.06 m long
        tail, tip = ([pt.x, pt.y, pt.z] for pt in by['desired', a].points)
        np.testing.assert_allclose(tail, p, atol=1e-15)
        np.testing.assert_allclose(np.subtract(tip, tail), 0.06 * rot[:, a], atol=1e-12)
    tail, tip = ([pt.x, pt.y, pt.z] for pt in by['desired_force', 0].points)
    np.testing.assert_allclose(np.subtract(tip, tail), [0.0, 0.0, -0.04], atol=1e-15)
    ell = by['desired_stiffness', 0]
    np.testing.assert_allclose([ell.pose.position.x, ell.pose.position.y,
                                ell.pose.position.z], p, atol=1e-15)
    assert ellipsoid_checked_axes(ell, k3) == 3             # 5 N / lambda: none clipped
