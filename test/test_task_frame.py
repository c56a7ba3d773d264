"""lfd_ros.core.task_frame: the rigid map of a reproduction onto a moved surface, against
scipy's rotations."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lfd_ros.core import quaternion as Q
from lfd_ros.core.task_frame import TaskFrameMap, demonstrated_surface_pose


def _wxyz(r):
    return Q.wxyz_from_xyzw(r.as_quat())


def test_map_against_scipy():
    rng = np.random.default_rng(3)
    rd, rn = Rotation.random(random_state=rng), Rotation.random(random_state=rng)
    pd, pn = rng.normal(size=3), rng.normal(size=3)
    m = TaskFrameMap((pd, _wxyz(rd)), (pn, _wxyz(rn)))
    r = rn * rd.inv()
    # the demonstrated surface itself lands on the new one
    p, q = m.pose(pd, _wxyz(rd))
    np.testing.assert_allclose(p, pn, atol=1e-12)
    assert Q.rotation_angle(q, _wxyz(rn)) < 1e-9
    x, qx = rng.normal(size=3), _wxyz(Rotation.random(random_state=rng))
    p, q = m.pose(x, qx)
    np.testing.assert_allclose(p, r.apply(x - pd) + pn, atol=1e-12)
    assert Q.rotation_angle(q, _wxyz(r * Rotation.from_quat(Q.xyzw_from_wxyz(qx)))) < 1e-9
    back = m.inverse_pose(p, q)
    np.testing.assert_allclose(back[0], x, atol=1e-12)
    assert Q.rotation_angle(back[1], qx) < 1e-9
    w = rng.normal(size=6)
    np.testing.assert_allclose(m.wrench(w), np.r_[r.apply(w[:3]), r.apply(w[3:])], atol=1e-12)
    k = np.diag([600.0, 40.0, 300.0, 15.0, 3.0, 9.0])
    r6 = np.kron(np.eye(2), r.as_matrix())
    np.testing.assert_allclose(m.stiffness(np.diag(k)), r6 @ k @ r6.T, atol=1e-9)
    np.testing.assert_allclose(m.stiffness(k), r6 @ k @ r6.T, atol=1e-9)
    assert Q.rotation_angle(m.frame(), _wxyz(r)) < 1e-9
    assert m.angle == pytest.approx(r.magnitude())
    assert not m.is_identity and TaskFrameMap.identity().is_identity


def test_demonstrated_surface_needs_a_constraint_frame():
    from lfd_ros.pipeline import learn
    from test_constraint_frame import contact_demo
    demos = [contact_demo(np.eye(3), seed=k)[0] for k in range(2)]
    for d in demos:
        d.wrench[:] = 0.0
    with pytest.raises(ValueError, match='no identified constraint frame'):
        demonstrated_surface_pose(learn(demos, task=''))
    rb = Rotation.from_euler('zy', [20.0, 30.0], degrees=True).as_matrix()
    model = learn([contact_demo(rb, seed=k)[0] for k in range(2)], task='')
    p, q = demonstrated_surface_pose(model)
    n = Q.matrix_from_quat(q)[:, 0]
    assert np.degrees(np.arccos(n @ rb[:, 0])) < 1.0
    np.testing.assert_allclose(p, [0.55, 0.0, 0.5], atol=0.02)   # the contact's centroid
