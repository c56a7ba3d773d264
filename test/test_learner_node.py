"""lfd_learner as a real process: learn via the service from the bundled watering bags.

The model the node writes is compared with lfd-learn's code path run in the test process
on the same bags and parameters, and the published mean path with the model's mean.
"""
import os

import numpy as np
import pytest
from nav_msgs.msg import Path
from std_srvs.srv import Trigger

from lfd_ros.ros import qos
from lfd_ros.pipeline import learn_from_paths
from lfd_ros.experiment.processes import wait_until
from lfd_ros.io.model_file import LfDModel
from lfd_ros.io.params import default_params

from rclpy_harness import ros_session

EXAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        'lfd_ros', 'data', 'example_demos')


@pytest.fixture
def ros():
    with ros_session() as session:
        yield session


def _set_params(h, **values):
    results = h.set_params('learner', **values)
    assert all(r.successful for r in results), results


def _call_async(h, service):
    client = h.node.create_client(Trigger, service)
    assert client.wait_for_service(timeout_sec=15.0)
    return client.call_async(Trigger.Request())


def _wait(fut, timeout=60.0):
    assert wait_until(fut.done, timeout), 'no response'
    return fut.result()


def test_learn_service_model_path_busy_and_missing_dir(tmp_path, ros):
    group, h, _ = ros
    paths = h.collect(Path, '/lfd/mean_path', qos.LATCHED)
    model_path = str(tmp_path / 'models' / '{task}.npz')
    node = group.start('lfd_learner', params={'demo_dir': EXAMPLES, 'task': 'watering',
                                              'model_path': model_path})
    # two requests at once: one learns, the other is told the node is busy
    futs = [_call_async(h, '/learner/learn'), _call_async(h, '/learner/learn')]
    results = [_wait(f) for f in futs]
    ok = [r for r in results if r.success]
    busy = [r for r in results if not r.success]
    assert len(ok) == 1 and len(busy) == 1, [r.message for r in results]
    assert busy[0].message.startswith('busy'), busy[0].message
    written = str(tmp_path / 'models' / 'watering.npz')
    assert ok[0].message.startswith(f'wrote {written}: task watering, 5 demos')
    assert node.alive()

    # the node's model equals lfd-learn's code path on the same bags and parameters
    model = LfDModel.load(written)
    params = {k: v for k, v in default_params('learner').items()
              if k not in ('demo_dir', 'task', 'model_path', 'frame_id')}
    ref = learn_from_paths([os.path.join(EXAMPLES, 'watering')], str(tmp_path / 'ref.npz'),
                           params=params, task='watering')
    assert model.task == 'watering' and model.meta['n_demos'] == 5
    np.testing.assert_array_equal(model.selection, ref.selection)
    for k, v in ref.dmp.to_arrays().items():
        np.testing.assert_allclose(np.asarray(model.dmp.to_arrays()[k], dtype=float),
                                   np.asarray(v, dtype=float), rtol=1e-12, atol=1e-12,
                                   err_msg=k)
    np.testing.assert_allclose(model.sigma, ref.sigma, atol=1e-12)

    # the mean path: latched, frame base, the model's mean poses (x,y,z,w order on the wire)
    assert wait_until(lambda: len(paths) >= 1, 10.0)
    msg = paths[-1][1]
    assert msg.header.frame_id == 'base' and len(msg.poses) == len(model.mean.t)
    pos = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                    for p in msg.poses])
    quat = np.array([[p.pose.orientation.w, p.pose.orientation.x, p.pose.orientation.y,
                      p.pose.orientation.z] for p in msg.poses])
    np.testing.assert_allclose(pos, model.mean.position, atol=1e-12)
    np.testing.assert_allclose(quat, model.mean.quaternion, atol=1e-12)
    t = np.array([p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in msg.poses])
    np.testing.assert_allclose(t - t[0], model.mean.t - model.mean.t[0], atol=2e-9)

    # a late subscriber still gets the path (transient local)
    late = h.collect(Path, '/lfd/mean_path', qos.LATCHED)
    assert wait_until(lambda: len(late) >= 1, 10.0)

    # the markers (latched): each stiffness ellipsoid's axes and radii are K's from the
    # model file, K a_i = (5 N / r_i) a_i, to 1e-9
    from visualization_msgs.msg import MarkerArray
    from marker_check import ellipsoid_checked_axes
    markers = h.collect(MarkerArray, '/lfd/markers', qos.LATCHED)
    assert wait_until(lambda: len(markers) >= 1, 10.0)
    k6 = model.stiffness_matrices(model.sigma, 'K_var', model.covariance)
    ellipsoids = [m for m in markers[-1][1].markers if m.ns == 'stiffness']
    assert len(ellipsoids) > 10
    checked = 0
    for m in ellipsoids:
        c = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
        k = int(np.argmin(np.linalg.norm(model.mean.position - c, axis=1)))
        checked += ellipsoid_checked_axes(m, k6[k, :3, :3])
    assert checked > 2 * len(ellipsoids)

    # missing demo directory: clear message, node stays up and learns again afterwards
    _set_params(h, task='no_such_task')
    resp = h.call('/learner/learn', timeout=30.0)
    assert not resp.success
    missing = os.path.join(EXAMPLES, 'no_such_task')
    assert resp.message.startswith(f'demo directory {missing} does not exist'), resp.message
    _set_params(h, demo_dir=str(tmp_path / 'empty'), task='')
    os.makedirs(tmp_path / 'empty')
    resp = h.call('/learner/learn', timeout=30.0)
    assert not resp.success and 'no rosbag2 bag' in resp.message, resp.message
    assert node.alive()
    log = node.log_text()
    # progress with the phase timings in the log
    for line in ('read 5 demonstration(s) in', 'aligned 5 demonstrations to #0 by DTW in',
                 'inferred mean and sigma', 'fitted DMP (500 kernels) in',
                 'learn request refused: busy'):
        assert line in log, line
