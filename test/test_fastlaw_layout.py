"""The compiled tick's slot tables: law.py's are checked against _fastlaw.layout() at import."""
import warnings

import numpy as np
import pytest

from lfd_ros.core.control import law as CL

pytestmark = pytest.mark.skipif(not CL.FAST_BACKEND, reason='compiled backend not built')


class _FakeModule:
    def __init__(self, layout):
        self._layout = layout

    def layout(self):
        return self._layout


def _real_layout():
    from lfd_ros.core.control import _fastlaw
    return _fastlaw.layout()


def test_the_built_extension_has_law_py_slots():
    """The C argument table, in order, is law.py's (and the import accepted it)."""
    lay = _real_layout()
    assert tuple(lay['args']) == CL.ARG_SLOTS
    assert tuple(lay['cfg']) == CL.CFG_SLOTS + ('end',)
    assert tuple(lay['sc']) == CL.SC_SLOTS
    assert CL.layout_mismatch(lay) is None
    assert CL.FAST_REFUSED == ''
    assert CL._checked_backend(_FakeModule(lay)) is not None


@pytest.mark.parametrize('key,i', [('args', 15), ('args', 38), ('sc', 4), ('cfg', 0),
                                   ('friction_modes', 3)])
def test_a_swapped_slot_is_refused_naming_it(key, i, monkeypatch):
    """Two neighbouring slots swapped (or the last one renamed): the backend is refused
    with a warning that names the slot, and law.FAST_REFUSED says so."""
    lay = {k: list(v) for k, v in _real_layout().items()}
    names = lay[key]
    want = names[i]
    if i + 1 < len(names):
        names[i], names[i + 1] = names[i + 1], names[i]
    else:
        names[i] = 'renamed'
    monkeypatch.setattr(CL, 'FAST_REFUSED', '')
    with pytest.warns(RuntimeWarning) as rec:
        assert CL._checked_backend(_FakeModule(lay)) is None
    msg = str(rec[0].message)
    assert f'{key} slot {i}: law.py fills {want!r}, _fastlaw.c has {names[i]!r}' in msg
    assert 'numpy' in msg
    assert CL.FAST_REFUSED.startswith('lfd_ros.core.control._fastlaw refused: ')


def test_an_old_extension_without_args_is_refused(monkeypatch):
    lay = dict(_real_layout())
    del lay['args']
    monkeypatch.setattr(CL, 'FAST_REFUSED', '')
    with pytest.warns(RuntimeWarning, match=r"args slot 0: law.py fills 'cfg', _fastlaw.c "
                                            r"has '\(none\)'"):
        assert CL._checked_backend(_FakeModule(lay)) is None


def test_refused_backend_c_raises_with_the_reason(monkeypatch):
    """After a refusal the law runs numpy; backend='c' says why it cannot."""
    monkeypatch.setattr(CL, '_fastlaw', None)
    monkeypatch.setattr(CL, 'FAST_REFUSED', 'lfd_ros.core.control._fastlaw refused: x')
    assert CL.HybridForceImpedanceLaw(backend='auto').backend == 'numpy'
    with pytest.raises(ValueError, match='backend c: lfd_ros.core.control._fastlaw refused: x'):
        CL.HybridForceImpedanceLaw(backend='c')


def test_accepted_backend_equals_numpy():
    """With the right layout the C tick is used and equals the numpy law (1e-10, as
    test_control_law's sequence test), on a selection, a tracking reference and a frame."""
    from lfd_ros.core.robot_model import RobotModel
    from lfd_ros.tasks import HOME_Q
    robot = RobotModel('none')
    with warnings.catch_warnings():
        warnings.simplefilter('error')             # no refusal warning on the real layout
        laws = [CL.HybridForceImpedanceLaw(selection=[0, 0, 1, 0, 0, 0], backend=b,
                                           q_nullspace=HOME_Q['empty'],
                                           constraint_frame=[0.9, 0.1, 0.3, 0.0])
                for b in ('numpy', 'c')]
    assert [law.backend for law in laws] == ['numpy', 'c']
    rng = np.random.default_rng(7)
    q0 = np.array(HOME_Q['whiteboard'])
    robot.update(q0, np.zeros(7))
    for law in laws:
        law.reset(tau_init=robot.gravity)
    for k in range(60):
        q, dq = q0 + 0.05 * np.sin(0.02 * k + np.arange(7)), 0.2 * np.cos(0.03 * k + np.arange(7))
        robot.update(q, dq)
        args = (q, dq, robot.jacobian,
                robot.mass_matrix, robot.nonlinear, robot.gravity, robot.tcp_position,
                robot.tcp_quaternion, robot.tcp_position + 0.01 * rng.standard_normal(3),
                robot.tcp_quaternion, np.array([0, 0, 5.0, 0, 0, 0]),
                np.diag([500.0, 500, 500, 10, 10, 10]), 4.0 * rng.standard_normal(6), 0.001,
                0.05 * rng.standard_normal(6), rng.standard_normal(6))
        out = [law.compute(*args).copy() for law in laws]
        np.testing.assert_allclose(out[1], out[0], rtol=1e-10, atol=1e-10)
    assert np.abs(out[0]).max() > 0.1                  # torques that were not trivial
