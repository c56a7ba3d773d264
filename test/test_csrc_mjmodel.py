"""The C tick's robot model (csrc/mjmodel.c: MuJoCo's C API on the controller's own copy of
the model) against the Pinocchio RobotModel the Python tick uses, on random states."""
import ctypes
from ctypes import c_double, c_int, c_void_p

import numpy as np
import pytest
from cbuild import build

from lfd_ros.core.limits import Q_LOWER, Q_UPPER
from lfd_ros.core.robot_model import RobotModel
from lfd_ros.nodes.controller_rt import mujoco_handles

NV = 7


class MjModel(ctypes.Structure):        # csrc/mjmodel.h lfd_mjmodel
    _fields_ = [('m', c_void_p), ('d', c_void_p)] + \
        [(f, c_void_p) for f in ('kinematics', 'com_pos', 'crb', 'com_vel', 'rne', 'mul_m',
                                 'jac_body', 'qpos', 'qvel', 'xpos', 'xmat')] + [('body', c_int)]


class Terms(ctypes.Structure):           # lfd_model_terms
    _fields_ = [('jacobian', c_double * (6 * NV)), ('mass_matrix', c_double * (NV * NV)),
                ('nonlinear', c_double * NV), ('gravity', c_double * NV),
                ('tcp_position', c_double * 3), ('tcp_quaternion', c_double * 4)]


FIELDS = {'kinematics': 'mj_kinematics', 'com_pos': 'mj_comPos', 'crb': 'mj_crb',
          'com_vel': 'mj_comVel', 'rne': 'mj_rne', 'mul_m': 'mj_mulM', 'jac_body': 'mj_jacBody'}


def c_model(urdf):
    keep, h = mujoco_handles(urdf)
    mm = MjModel(m=h['m'], d=h['d'], body=h['body'], qpos=h['qpos'], qvel=h['qvel'],
                 xpos=h['xpos'], xmat=h['xmat'], **{f: h[n] for f, n in FIELDS.items()})
    return keep, mm


@pytest.mark.parametrize('tool', ['none', 'pen', 'watering_can'])
def test_the_c_model_equals_the_pinocchio_model(tool):
    lib = build(['mjmodel.c'])
    rm = RobotModel(tool)
    keep, mm = c_model(rm.urdf)
    rng = np.random.default_rng(7)
    out = Terms()
    worst = {}
    for _ in range(100):
        q = np.ascontiguousarray(rng.uniform(Q_LOWER, Q_UPPER))
        dq = np.ascontiguousarray(rng.uniform(-2.0, 2.0, NV))
        rm.update(q, dq)
        lib.lfd_mjmodel_update(ctypes.byref(mm), q.ctypes.data_as(c_void_p),
                               dq.ctypes.data_as(c_void_p), ctypes.byref(out))
        for name in ('jacobian', 'mass_matrix', 'nonlinear', 'gravity', 'tcp_position',
                     'tcp_quaternion'):
            ref = getattr(rm, name).reshape(-1)
            got = np.ctypeslib.as_array(getattr(out, name))
            worst[name] = max(worst.get(name, 0.0), float(np.max(np.abs(got - ref))))
    # the same rigid-body model; MuJoCo's principal-axis inertias and summation order are
    # rounding apart from Pinocchio's
    assert all(v < 1e-12 for v in worst.values()), worst
    assert np.linalg.norm(rm.gravity) > 1.0          # a non-trivial state was compared
    del keep


def test_quaternion_from_matrix_is_the_python_one():
    from lfd_ros.core import quaternion as Q
    lib = build(['mjmodel.c'])
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = Q.normalize(rng.normal(size=4))
        r = np.ascontiguousarray(Q.matrix_from_quat(q))
        out = (c_double * 4)()
        lib.lfd_quat_from_matrix(r.ctypes.data_as(c_void_p), out)
        np.testing.assert_allclose(np.array(out), Q.from_matrix1(r.tolist()), atol=1e-15)
