"""Model-free identification of the constraint frame (lfd_ros.core.constraint_frame): from
the force and the motion of a demonstration, the surface normal and tangent plane where
in contact, "no constraint" off it; through the learner, the model file and the DMP."""
import math

import numpy as np
import pytest

from lfd_ros.core import quaternion as Q
from lfd_ros.core.constraint_frame import ConstraintParams, frames_from_profile, identify
from lfd_ros.core.demonstration import Demonstration
from lfd_ros.pipeline import learn
from lfd_ros.core.synthetic import smoothstep
from lfd_ros.io.model_file import LfDModel


def _board(tilt_y_deg=30.0, tilt_z_deg=20.0):
    """Rotation base-from-board of a board tilted about y, then z: board x (the inward
    normal) is base x for the upright board (scipy, independent of the code under test)."""
    from scipy.spatial.transform import Rotation
    return Rotation.from_euler('zy', [tilt_z_deg, tilt_y_deg], degrees=True).as_matrix()


def contact_demo(r, origin=(0.55, 0.0, 0.5), press=5.0, mu=0.3, noise=0.05, seed=0,
                 rate=100.0, t_shift=0.0):
    """Approach along the normal (1 s, no force), press and draw a curve in the surface
    with sliding friction along the motion (3 s), lift off (1 s). Returns the
    Demonstration and the contact mask (pressing, ramps excluded)."""
    rng = np.random.default_rng(seed)
    n, a, b = r[:, 0], r[:, 1], r[:, 2]
    t = np.arange(0.0, 5.0 + 1e-9, 1.0 / rate)
    origin = np.asarray(origin, float)
    pos = np.zeros((len(t), 3))
    force = np.zeros((len(t), 3))
    approach = t < 1.0
    lift = t > 4.0
    s = np.clip((t - 1.0) / 3.0, 0.0, 1.0)
    u = smoothstep(s)
    inplane = 0.12 * (u - 0.5)[:, None] * a + 0.04 * np.sin(2 * np.pi * u)[:, None] * b
    depth = np.where(approach, -0.03 * (1 - smoothstep(t)), 0.0) + \
        np.where(lift, -0.03 * smoothstep(t - 4.0), 0.0)
    pos[:] = origin + inplane + depth[:, None] * n
    fn = press * smoothstep((t - 1.0) / 0.3) * (1 - smoothstep((t - 3.7) / 0.3))
    v = np.gradient(pos, t, axis=0)
    tang = v - (v @ n)[:, None] * n
    sp = np.linalg.norm(tang, axis=1)
    vhat = np.where(sp[:, None] > 1e-9, tang / np.maximum(sp, 1e-12)[:, None], 0.0)
    force = fn[:, None] * n + mu * fn[:, None] * vhat + rng.normal(scale=noise, size=(len(t), 3))
    wrench = np.hstack([force, rng.normal(scale=0.002, size=(len(t), 3))])
    q = Q.quat_from_matrix(np.tile(r, (len(t), 1, 1)))
    demo = Demonstration(t=t + t_shift, position=pos, quaternion=q, wrench=wrench,
                         source=f'contact_{seed}')
    return demo, fn > 3.0, fn == 0.0


def _angle_deg(u, v):
    return np.degrees(np.arccos(np.clip(np.sum(u * v, axis=-1), -1.0, 1.0)))


def test_shortest_arc_maps_and_is_smallest():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    q = Q.shortest_arc(a, b)
    an, bn = (x / np.linalg.norm(x, axis=1, keepdims=True) for x in (a, b))
    np.testing.assert_allclose(Q.rotate(q, an), bn, atol=1e-12)
    angle = 2 * np.arccos(np.clip(np.abs(q[:, 0]), 0, 1))
    np.testing.assert_allclose(angle, np.arccos(np.sum(an * bn, axis=1)), atol=1e-9)
    # antiparallel and parallel
    np.testing.assert_allclose(Q.rotate(Q.shortest_arc([1, 0, 0], [-1, 0, 0]), [1, 0, 0]),
                               [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(Q.shortest_arc([0, 0, 2], [0, 0, 1]), [1, 0, 0, 0])


@pytest.mark.parametrize('tilt', [(30.0, 20.0), (0.0, 0.0), (-45.0, 60.0)])
def test_identified_normal_within_3_degrees_in_contact_none_off_it(tilt):
    r = _board(*tilt)
    demo, pressing, free = contact_demo(r)
    frames = identify(demo.t, demo.position, demo.wrench)
    err = _angle_deg(frames.normal[pressing], r[:, 0])
    print(f'tilt {tilt}: normal error max {err.max():.2f} deg over {pressing.sum()} samples')
    assert err.max() < 3.0
    # with friction mu 0.3 the raw force direction is 16.7 deg off: it is not what is used
    raw = demo.wrench[pressing, :3] / np.linalg.norm(demo.wrench[pressing, :3], axis=1,
                                                     keepdims=True)
    assert np.median(_angle_deg(raw, r[:, 0])) > 10.0
    assert np.all(frames.confidence[pressing] > 0.99)
    assert np.all(frames.confidence[free] == 0.0) and not frames.in_contact[free].any()
    # the frame: x along the normal, the smallest rotation from the base axes
    rm = Q.matrix_from_quat(frames.quaternion[pressing])
    assert _angle_deg(rm[:, :, 0], r[:, 0]).max() < 3.0
    if tilt == (0.0, 0.0):      # the upright board: the base axes (the thesis' S)
        assert Q.rotation_angle(frames.quaternion[pressing], Q.IDENTITY).max() < math.radians(3)


def test_through_the_learner_the_model_file_and_the_dmp(tmp_path):
    r = _board(30.0, 20.0)
    demos = [contact_demo(r, seed=k, press=5.0 + 0.5 * k)[0] for k in range(3)]
    _, pressing, free = contact_demo(r)
    model = learn(demos, task='')
    assert model.constraint is not None
    path = str(tmp_path / 'm.npz')
    model.save(path)
    back = LfDModel.load(path)
    np.testing.assert_array_equal(back.constraint, model.constraint)
    frames = back.constraint_frames()
    assert _angle_deg(frames.normal[pressing], r[:, 0]).max() < 3.0
    # smoothed on the basis functions (the rollout and the 1 kHz stepper)
    rep = back.rollout(dt=0.01)
    rf = rep.constraint_frames()
    k = np.flatnonzero(pressing)[10:-10]          # away from the smoothed contact edges
    k = k[k < len(rep.t)]
    assert _angle_deg(rf.normal[k], r[:, 0]).max() < 3.0
    assert np.all(rf.confidence[k] > 0.9)
    assert rf.confidence[:40].max() < 0.1            # the approach: no constraint
    st = back.dmp.stepper()
    for i in range(len(rep.t)):
        if i:
            st.step(0.01)
        np.testing.assert_allclose(st.profile('constraint'), rep.constraint[i], atol=1e-12)
    # a demonstration without a wrench, or never in contact: no constraint frame
    for d in demos:
        d.wrench[:] = 0.0
    assert learn(demos, task='').constraint is None
    assert learn(demos, task='', params={'constraint.identify': False}).constraint is None


def test_frames_from_profile_and_bad_input():
    f = frames_from_profile([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.8]])
    np.testing.assert_allclose(f.normal, [[0, 0, 1], [0, 0, 1]])      # held where none
    np.testing.assert_allclose(f.confidence, [0.0, 0.8])
    with pytest.raises(ValueError, match='identify'):
        identify(np.arange(3.0), np.zeros((3, 3)), np.zeros((2, 6)))
    with pytest.raises(ValueError, match='non-finite'):
        identify(np.arange(3.0), np.full((3, 3), np.nan), np.zeros((3, 6)))
    with pytest.raises(ValueError, match='force_min'):
        ConstraintParams(force_min=3.0, force_full=2.0)
