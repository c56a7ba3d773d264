"""The parameter schemas: what the nodes declare, the generated params files, the overlays,
the errors, and the control law a default lfd_controller runs.

Nodes are built in this process on a private rclpy Context (nothing spins; no process),
so what is read back is what the node declared from its schema.
"""
import dataclasses
import importlib
import math
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from lfd_ros.core.config import ParamSpec, param_specs
from lfd_ros.core.control.config import LawConfig
from lfd_ros.core.control.law import HybridForceImpedanceLaw
from lfd_ros.core.learning import LEARNER_PARAMS, learner_defaults
from lfd_ros.io.params import config_dir, load_params
from lfd_ros.ros import node as runner
from lfd_ros.ros.parameters import (CONFIG_FILES, NODES_DOC, docs_dir, module_params_file,
                                     node_schema, nodes_doc, render_nodes_doc,
                                     render_params_file)

MODULES = {
    'lfd_ros.nodes.controller': 'ControllerNode',
    'lfd_ros.nodes.playback': 'Playback',
    'lfd_ros.nodes.recorder': 'Recorder',
    'lfd_ros.nodes.learner': 'Learner',
    'sim_bridge.nodes.sim': 'SimNode',
    'sim_bridge.nodes.demonstrator': 'Demonstrator',
    'lfd_ros.nodes.robot_adapter': 'AdapterNode',
}
DRAWING = os.path.join(config_dir(), 'controller_drawing.yaml')
FRANKA = os.path.join(config_dir(), 'franka_ros2.yaml')


def build_node(module, *ros_args):
    """(node, context) of ``module``'s node built in-process with ``ros_args``."""
    mod = importlib.import_module(module)
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', *ros_args] if ros_args else [],
               domain_id=99)
    try:
        node = getattr(mod, MODULES[module])(context=ctx)
    except BaseException:
        rclpy.try_shutdown(context=ctx)
        raise
    return node, ctx


def close_node(node, ctx):
    on_exit = getattr(node, 'on_exit', None)
    if on_exit is not None:
        on_exit()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(autouse=True)
def isolated_home(tmp_path, monkeypatch):
    """~ = an empty directory: the defaults' ~/lfd_models/... name no existing file."""
    monkeypatch.setenv('HOME', str(tmp_path))


def _same(a, b):
    if isinstance(a, float) or isinstance(b, float):
        return type(a) is type(b) and (a == b or (math.isnan(a) and math.isnan(b)))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


# ------------------------------------------------------------------ the declared values
@pytest.mark.parametrize('module', list(MODULES))
def test_nodes_declare_their_schema_defaults(module):
    """Every parameter of the schema is declared with its default (same type), its
    description and its range; and nothing but the schema (and ROS's own) is declared."""
    schema = node_schema(importlib.import_module(module))
    node, ctx = build_node(module)
    try:
        declared = set(node._parameters) - {'use_sim_time', 'start_type_description_service'}
        assert declared == set(schema)
        for name, spec in schema.items():
            value = node.get_parameter(name).value
            value = list(value) if hasattr(value, 'tolist') or isinstance(value, tuple) \
                else value
            assert _same(value, spec.default), (name, value, spec.default)
            desc = node.describe_parameter(name)
            assert desc.description == spec.description
            if spec.type == 'double' and spec.low is not None:
                assert desc.floating_point_range[0].from_value == spec.low
                assert desc.floating_point_range[0].to_value == (
                    1e300 if spec.high is None else spec.high)
            if spec.choices:
                assert ', '.join(spec.choices) in desc.additional_constraints
    finally:
        close_node(node, ctx)


# ------------------------------------------------------------------ the params files
@pytest.mark.parametrize('fname', list(CONFIG_FILES))
def test_config_files_are_the_schemas(fname):
    """config/<node>.yaml is what the schema renders (else: python -m
    lfd_ros.ros.parameters), and it parses back to the schema's defaults, types included."""
    mod = importlib.import_module(CONFIG_FILES[fname])
    schema = node_schema(mod)
    path = os.path.join(config_dir(), fname)
    with open(path, encoding='utf-8') as f:
        text = f.read()
    assert text == module_params_file(CONFIG_FILES[fname]), \
        f'{path} is stale: run python -m lfd_ros.ros.parameters'
    values = load_params(path, mod.NODE)
    assert set(values) == set(schema)
    for name, spec in schema.items():
        assert _same(values[name], spec.default), (name, values[name], spec.default)


def test_generator_check_mode_reports_a_stale_file(tmp_path):
    import shutil
    for fname in CONFIG_FILES:
        shutil.copy(os.path.join(config_dir(), fname), tmp_path / fname)
    cmd = [sys.executable, '-m', 'lfd_ros.ros.parameters', '--check', '--config-dir',
           str(tmp_path)]
    assert subprocess.run(cmd, capture_output=True, text=True).returncode == 0
    with open(tmp_path / 'playback.yaml', 'a', encoding='utf-8') as f:
        f.write('    extra: 1\n')
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 1 and 'playback.yaml' in res.stderr


def test_nodes_doc_is_the_schemas():
    """docs/nodes.md is what the schemas render (else: python -m lfd_ros.ros.parameters),
    and each node's table row holds the spec's type, default and description."""
    path = os.path.join(docs_dir(), NODES_DOC)
    with open(path, encoding='utf-8') as f:
        text = f.read()
    assert text == nodes_doc(), f'{path} is stale: run python -m lfd_ros.ros.parameters'
    sections = text.split('\n## ')[1:]
    assert [s.split('\n', 1)[0] for s in sections] == \
        ['lfd_' + f.removesuffix('.yaml') for f in CONFIG_FILES]
    for section, module in zip(sections, CONFIG_FILES.values()):
        rows = [r for r in section.splitlines() if r.startswith('| `')]
        schema = node_schema(importlib.import_module(module))
        assert [r.split('`')[1] for r in rows] == list(schema)
        for row, spec in zip(rows, schema.values()):
            cells = [c.strip() for c in row.strip('|').split(' | ')]
            assert cells[1] == spec.type
            assert cells[-1] == spec.description.replace('|', '\\|')


def test_nodes_doc_follows_a_changed_description(tmp_path):
    """A changed description (or default, or range) changes the page, and --check on the
    old page fails naming it."""
    specs = {'rate': ParamSpec(100.0, 'publish rate [Hz]', 1.0, 1000.0),
             'mode': ParamSpec('a', 'the mode', choices=('a', 'b'))}
    node = ('lfd_x', 'x', 'A node.', 'here', specs)
    before = render_nodes_doc([node])
    assert '| `rate` | double | `100.0` | [1.0, 1000.0] | publish rate [Hz] |' in before
    assert '| `mode` | string | `a` | `a`, `b` | the mode |' in before
    changed = dict(specs, rate=ParamSpec(100.0, 'publish rate [1/s]', 1.0, 1000.0))
    assert render_nodes_doc([node[:4] + (changed,)]) != before
    moved = dict(specs, rate=ParamSpec(100.0, 'publish rate [Hz]', 1.0, 500.0))
    assert render_nodes_doc([node[:4] + (moved,)]) != before
    # the repository's page, with one description edited by hand, is reported stale
    stale = nodes_doc().replace('tool on the flange', 'the tool on the flange', 1)
    (tmp_path / NODES_DOC).write_text(stale, encoding='utf-8')
    cmd = [sys.executable, '-m', 'lfd_ros.ros.parameters', '--check', '--docs-dir',
           str(tmp_path), NODES_DOC]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 1 and NODES_DOC in res.stderr
    (tmp_path / NODES_DOC).write_text(nodes_doc(), encoding='utf-8')
    assert subprocess.run(cmd, capture_output=True, text=True).returncode == 0


def test_controller_overlays_change_only_what_they_set():
    """--params-file config/controller_drawing.yaml (and the Franka overlay after it): the
    overlay's values are in effect and reach the law; every other parameter keeps its
    default."""
    from lfd_ros.nodes.controller import PARAMS
    overlay = load_params(DRAWING, 'controller')
    overlay.update(load_params(FRANKA, 'controller'))
    assert {'task', 'friction_sign', 'force_feedback.kp', 'gravity_compensation',
            'friction_compensation'} <= set(overlay)
    node, ctx = build_node('lfd_ros.nodes.controller', '--params-file', DRAWING,
                           '--params-file', FRANKA)
    try:
        for name, spec in PARAMS.items():
            want = overlay.get(name, spec.default)
            assert node.params[name] == pytest.approx(want) if isinstance(want, (float, list)) \
                else node.params[name] == want, name
        law = node.law
        assert law.fric_sign == 'reference'                          # the drawing overlay
        np.testing.assert_array_equal(law.force_pi.kp, [1.5, 0, 0, 0, 0, 0])
        np.testing.assert_array_equal(law.force_pi.ki, [60.0, 0, 0, 0, 0, 0])
        np.testing.assert_array_equal(law.force_damping, [60.0, 0, 0, 0, 0, 0])
        assert law.force_filter.cutoff == 10.0
        assert law.gravity_compensation is False                     # the Franka overlay
        np.testing.assert_array_equal(law.fric_c, np.zeros(7))      # friction_compensation 0
        np.testing.assert_array_equal(law.s, [1, 0, 0, 0, 0, 0])     # task drawing's S
        assert node.tool == 'pen'
        np.testing.assert_array_equal(law.kn, [10.0] * 7)          # a default kept
    finally:
        close_node(node, ctx)


def test_the_franka_profile_configures_the_adapter_too():
    """config/franka_ros2.yaml's robot_adapter section: valid against the adapter's schema,
    and the node built from it reads FR3 joint names from franka_ros2's topic."""
    from lfd_ros.nodes.robot_adapter import PARAMS
    values = load_params(FRANKA, 'robot_adapter')
    assert set(values) <= set(PARAMS)
    node, ctx = build_node('lfd_ros.nodes.robot_adapter', '--params-file', FRANKA)
    try:
        assert node.adapter.joint_names == tuple(f'fr3_joint{i}' for i in range(1, 8))
        assert node.resolve_topic_name(node.p['joint_states_topic']) == '/franka/joint_states'
        assert node.adapter.frame_id == 'bota_driver_node_wrench'
    finally:
        close_node(node, ctx)


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize('module, arg, needle', [
    ('lfd_ros.nodes.controller', 'friction_sign:=sideways', 'friction_sign'),
    ('lfd_ros.nodes.controller', 'period:=1', 'parameter period'),
    ('lfd_ros.nodes.controller', 'damping_ratio:=9.0', 'damping_ratio'),
    ('lfd_ros.nodes.controller', 'force_feedback.kp:=[1.0,2.0]', 'force_feedback.kp'),
    ('lfd_ros.nodes.controller', 'force_feedback.ki:=[1.0,0.0,0.0,0.0,0.0,-1.0]',
     'force_feedback.ki'),
    ('lfd_ros.nodes.recorder', 'storage:=zip', 'storage'),
    ('lfd_ros.nodes.playback', 'goal:=[1.0,2.0,3.0]', 'goal'),
    ('sim_bridge.nodes.sim', 'hold_stiffness:=[1.0]', 'hold_stiffness'),
])
def test_a_bad_value_names_the_parameter(module, arg, needle):
    with pytest.raises(ValueError, match=needle.replace('.', r'\.')):
        node, ctx = build_node(module, '-p', arg)
        close_node(node, ctx)


def test_a_bad_runtime_change_is_refused_naming_the_parameter():
    node, ctx = build_node('lfd_ros.nodes.controller')
    try:
        res = node.set_parameters([Parameter('force_feedback.kp', value=[1.0, 2.0])])[0]
        assert not res.successful and 'force_feedback.kp' in res.reason, res.reason
        res = node.set_parameters([Parameter('force_feedback.kp', value=[2.0] + [0.0] * 5)])[0]
        assert res.successful, res.reason
        assert node.law.force_pi.kp[0] == 2.0
    finally:
        close_node(node, ctx)


def test_a_params_file_for_a_pure_tool_is_checked_against_the_schema(tmp_path):
    bad = tmp_path / 'learner.yaml'
    bad.write_text('learner:\n  ros__parameters:\n    dmp:\n      n_kernels: 1\n')
    with pytest.raises(ValueError, match=r'learner\.yaml: parameter dmp\.n_kernels'):
        load_params(str(bad), 'learner', LEARNER_PARAMS)
    bad.write_text('learner:\n  ros__parameters:\n    dmp:\n      n_kernel: 50\n')
    with pytest.raises(ValueError, match=r"unknown parameter 'dmp\.n_kernel'"):
        load_params(str(bad), 'learner', LEARNER_PARAMS)
    good = tmp_path / 'ok.yaml'
    good.write_text('learner:\n  ros__parameters:\n    use_sim_time: true\n    dmp:\n'
                    '      n_kernels: 50\n    sample_rate: 50\n')
    assert load_params(str(good), 'learner', LEARNER_PARAMS) == {'dmp.n_kernels': 50,
                                                                 'sample_rate': 50.0}
    # lfd-learn: one line naming the file and the parameter, exit status 2
    bad.write_text('learner:\n  ros__parameters:\n    inference:\n      window: -1.0\n')
    res = subprocess.run([sys.executable, '-m', 'lfd_ros.cli.learn', str(tmp_path), '-o',
                          str(tmp_path / 'm.npz'), '--params', str(bad)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and 'inference.window' in lines[0] and str(bad) in lines[0], \
        res.stderr


def test_the_learner_schema_needs_no_rclpy():
    code = ('import sys, lfd_ros.cli.learn, lfd_ros.core.learning, lfd_ros.ros.parameters, '
            'lfd_ros.core.control.config; assert "rclpy" not in sys.modules, "rclpy"')
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    # lfd-learn's defaults are the schema's (the node's)
    assert learner_defaults() == {k: s.default for k, s in LEARNER_PARAMS.items()
                                  if k not in ('demo_dir', 'task', 'model_path', 'frame_id')}


def test_paramspec_checks():
    s = ParamSpec([0.0] * 6, 'x', 0.0, size=6)
    assert s.type == 'double_array' and s.check('k', [1, 2, 3, 4, 5, 6]) == [1.0, 2.0, 3.0,
                                                                            4.0, 5.0, 6.0]
    with pytest.raises(ValueError, match='parameter k: .*outside'):
        s.check('k', [1, 2, 3, 4, 5, -6])
    with pytest.raises(ValueError, match='parameter k: 5 values, expected 6'):
        s.check('k', [1] * 5)
    with pytest.raises(ValueError, match='expected a double'):
        ParamSpec(1.0, 'x').check('k', True)
    with pytest.raises(ValueError, match='cannot infer the type'):
        ParamSpec([], 'empty list, no type')
    with pytest.raises(ValueError, match='parameter default'):
        ParamSpec(2.0, 'default outside its range', 0.0, 1.0)
    assert ParamSpec([], 'x', type='double_array', size=(0, 7)).check('g', []) == []
    with pytest.raises(ValueError, match='3 values, expected 7 or none'):
        ParamSpec([], 'x', type='double_array', size=(0, 7)).check('g', [1.0] * 3)


# ------------------------------------------------------------------ the control law
_SKIP = {'_ws', '_bound_gravity', '_fast'}


def _assert_same_object(a, b, path='law'):
    """Attribute by attribute (arrays exactly, nested objects recursively)."""
    assert type(a) is type(b), path
    if isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=path)
        assert a.shape == b.shape and a.dtype == b.dtype, path
        return
    if isinstance(a, (int, float, str, bool, tuple, type(None))) or dataclasses.is_dataclass(a):
        assert a == b, (path, a, b)
        return
    names = set(getattr(a, '__dict__', {}))
    for cls in type(a).__mro__:
        names |= set(getattr(cls, '__slots__', ()))
    assert names, path
    for name in sorted(names - _SKIP):
        _assert_same_object(getattr(a, name), getattr(b, name), f'{path}.{name}')


def test_default_controller_runs_the_default_law():
    """The law of a default lfd_controller is HybridForceImpedanceLaw() with the robot's
    joint friction -- the bare law's defaults are the node's -- attribute by attribute;
    and a few defaults as the thesis / the simulation need them (so a schema that lost
    them fails here, not in a closed loop)."""
    from lfd_ros.core import robot_model as rm
    node, ctx = build_node('lfd_ros.nodes.controller')
    try:
        bare = HybridForceImpedanceLaw(friction_coulomb=rm.JOINT_FRICTION,
                                       friction_viscous=rm.JOINT_DAMPING)
        assert node.law.config == LawConfig() == bare.config
        _assert_same_object(node.law, bare)
        assert bare.fric_sign == 'blend' and bare.force_filter.cutoff == 30.0
        np.testing.assert_array_equal(bare.kn, [10.0] * 7)
        np.testing.assert_array_equal(bare.dn, [2.0] * 7)
        np.testing.assert_allclose(bare.fric_c, 0.9 * rm.JOINT_FRICTION)
        np.testing.assert_array_equal(bare.force_pi.kp, np.zeros(6))   # the thesis: no PI
        np.testing.assert_array_equal(bare.torque_limits, rm.TORQUE_LIMITS)
    finally:
        close_node(node, ctx)


def _other_value(spec):
    """A valid value of ``spec`` other than its default."""
    d = spec.default
    if spec.type == 'bool':
        return not d
    if spec.type == 'string':
        return next(c for c in spec.choices if c != d)
    if spec.type == 'double_array':
        return [0.5] * 7 if not d else [v * 0.75 + 0.125 for v in d]
    assert spec.type == 'double', spec
    lo = -math.inf if spec.low is None else spec.low
    hi = math.inf if spec.high is None else spec.high
    v = d * 0.75 + 0.01 * (1.0 if hi > d else -1.0)
    assert lo <= v <= hi and v != d, spec
    return v


def test_every_law_parameter_reaches_the_law(tmp_path):
    """A params file setting every law parameter to another value: the node's law equals
    the law built from LawConfig with those values; and, by hand, where some of them must
    land (parameter name -> law attribute, written out independently of the schema)."""
    from lfd_ros.core import robot_model as rm
    specs = param_specs(LawConfig)
    values = {name: _other_value(spec) for name, spec in specs.items()}
    changed = {name: ParamSpec(values[name], spec.description, spec.low, spec.high,
                               spec.choices, spec.type, spec.size)
               for name, spec in specs.items()}
    path = tmp_path / 'all_law.yaml'
    path.write_text(render_params_file('controller', changed))
    node, ctx = build_node('lfd_ros.nodes.controller', '--params-file', str(path))
    try:
        cfg = LawConfig.from_params(values)
        assert node.law.config == cfg
        ref = HybridForceImpedanceLaw(cfg, friction_coulomb=rm.JOINT_FRICTION,
                                      friction_viscous=rm.JOINT_DAMPING)
        _assert_same_object(node.law, ref)
        law = node.law
        np.testing.assert_allclose(np.diag(law.k_initial), values['stiffness_default'])
        np.testing.assert_allclose(law.force_pi.kp, values['force_feedback.kp'])
        np.testing.assert_allclose(law.force_pi.integral_limit,
                                   values['force_feedback.integral_limit'])
        np.testing.assert_allclose(law.force_pi.contact_threshold,
                                   values['force_feedback.contact_threshold'])
        assert law.force_filter.cutoff == values['force_feedback.filter_cutoff']
        assert law.tank.maximum == values['energy_tank.max']
        assert law.tank.minimum == values['energy_tank.min']
        assert law.regularization == values['inertia_regularization']
        assert law.zeta == values['damping_ratio']
        np.testing.assert_allclose(law.torque_limits, values['torque_limits'])
        np.testing.assert_allclose(law.fric_c,
                                   values['friction_compensation'] * rm.JOINT_FRICTION)
        assert law.fric_eps == values['friction_torque_eps']
        assert law.fric_sign == values['friction_sign']
        np.testing.assert_allclose(law.approach_speed, values['approach_speed'])
    finally:
        close_node(node, ctx)


# ------------------------------------------------------------------ the runner
class _FakeFuture:
    def __init__(self):
        self.result = False

    def done(self):
        return self.result


class _FakeNode:
    def __init__(self, graceful):
        self.calls = []
        self.fut = _FakeFuture()
        if graceful:
            self.begin_stop = lambda reason: (self.calls.append(reason), self.fut)[1]


def test_runner_stop_sequence(monkeypatch):
    """First signal: a node with begin_stop is asked once and spins on until it is done;
    a second signal stops at once and puts the default handlers back. A node without
    begin_stop stops at the first, and the default handlers are back at once."""
    installed = []
    monkeypatch.setattr(runner.signal, 'signal', lambda s, h: installed.append((s, h)))
    stop = runner._Stop()
    stop.node = _FakeNode(graceful=True)
    assert not stop()
    stop.on_signal(signal.SIGTERM, None)
    assert not installed
    assert not stop() and not stop()
    assert stop.node.calls == ['SIGTERM received']
    stop.node.fut.result = True
    assert stop()
    stop.node.fut.result = False
    stop.on_signal(signal.SIGINT, None)
    assert stop()
    assert {s for s, h in installed} == {signal.SIGINT, signal.SIGTERM}
    assert all(h == signal.SIG_DFL for _, h in installed)
    installed.clear()
    plain = runner._Stop()
    plain.node = _FakeNode(graceful=False)
    plain.on_signal(signal.SIGINT, None)
    assert plain() and len(installed) == 2
