"""The layer rule, checked: every import in lfd_ros and sim_bridge (module level and inside
functions, found with ast) goes to its own layer or to one that :data:`LAYERS` allows;
lfd_ros.core has no import cycles. A planted inversion in a copy of the tree must fail.

A reference by name that the task registry resolves at run time (``'module:function'``,
e.g. a scene's geometry in sim_bridge) is a plugin, not an import, and is not checked.
"""
import ast
import pathlib
import shutil

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ('lfd_ros', 'sim_bridge')

#: The layers, lowest first, each with the layers it may import besides itself (and
#: third-party code). lfd_ros never imports sim_bridge (the simulator built on it).
LAYERS = {
    'lfd_ros':            (),   # the package's __init__
    'lfd_ros.core':       (),   # pure algorithms: neither rclpy nor mujoco
    'lfd_ros.io':         ('lfd_ros.core',),
    'lfd_ros.tasks':      ('lfd_ros.core',),
    'lfd_ros.ros':        ('lfd_ros.core', 'lfd_ros.io'),
    'lfd_ros.pipeline':   ('lfd_ros.core', 'lfd_ros.io', 'lfd_ros.tasks'),
    'lfd_ros.experiment': ('lfd_ros.core', 'lfd_ros.io', 'lfd_ros.tasks', 'lfd_ros.ros',
                           'lfd_ros.pipeline'),
    'lfd_ros.nodes':      ('lfd_ros.core', 'lfd_ros.io', 'lfd_ros.tasks', 'lfd_ros.ros',
                           'lfd_ros.pipeline'),
    'lfd_ros.cli':        ('lfd_ros.core', 'lfd_ros.io', 'lfd_ros.tasks', 'lfd_ros.ros',
                           'lfd_ros.pipeline', 'lfd_ros.experiment'),
    'sim_bridge':         (),
    'sim_bridge.sim':     ('lfd_ros.core', 'lfd_ros.tasks'),
    'sim_bridge.teacher': ('lfd_ros.core', 'lfd_ros.tasks', 'sim_bridge.sim'),
    'sim_bridge.nodes':   ('lfd_ros.core', 'lfd_ros.io', 'lfd_ros.tasks', 'lfd_ros.ros',
                           'sim_bridge.sim', 'sim_bridge.teacher'),
}
#: Layers whose modules may not import each other in a cycle.
ACYCLIC = ('lfd_ros.core',)


def layer_of(module):
    """The layer (a key of :data:`LAYERS`) of a dotted module name, or None (third party)."""
    parts = module.split('.')
    for n in (2, 1):
        name = '.'.join(parts[:n])
        if len(parts) >= n and name in LAYERS:
            return name
    return None


def _modules(root):
    """(module name, path, is_package) of every .py file of :data:`PACKAGES` under root."""
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob('*.py')):
            parts = path.relative_to(root).with_suffix('').parts
            is_pkg = parts[-1] == '__init__'
            yield '.'.join(parts[:-1] if is_pkg else parts), path, is_pkg


def imports(root):
    """``{module: [(target module, path, line)]}`` of every import statement (any depth)."""
    mods = {name: (path, is_pkg) for name, path, is_pkg in _modules(root)}
    out = {}
    for name, (path, is_pkg) in mods.items():
        package = name if is_pkg else name.rpartition('.')[0]
        found = []
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
            if isinstance(node, ast.Import):
                found += [(a.name, node.lineno) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split('.')[:len(package.split('.')) - node.level + 1]
                    src = '.'.join(base + ([node.module] if node.module else []))
                else:
                    src = node.module
                for a in node.names:       # ``from pkg import module``: the module itself
                    sub = f'{src}.{a.name}'
                    found.append((sub if sub in mods else src, node.lineno))
        rel = path.relative_to(root).as_posix()
        out[name] = [(t, rel, line) for t, line in sorted(set(found), key=lambda x: x[1])]
    return out


def layer_violations(root):
    """'file:line: module imports target: layer A may not import layer B' for each
    import against :data:`LAYERS`."""
    bad = []
    for module, targets in imports(root).items():
        src = layer_of(module)
        assert src is not None, f'{module}: no layer in LAYERS'
        for target, path, line in targets:
            dst = layer_of(target)
            if dst is None or dst == src or dst in LAYERS[src]:
                continue
            bad.append(f'{path}:{line}: {module} imports {target}: layer {src} may not '
                       f'import {dst} (allowed: {", ".join(LAYERS[src]) or "none"})')
    return bad


def import_cycles(root, layers=ACYCLIC):
    """Each import cycle among the modules of ``layers``, as 'a -> b -> a'."""
    graph = {m: sorted({t for t, _, _ in ts if layer_of(t) in layers and t != m})
             for m, ts in imports(root).items() if layer_of(m) in layers}
    cycles, state = [], {}

    def visit(m, stack):
        state[m] = 'open'
        stack.append(m)
        for t in graph.get(m, ()):
            if state.get(t) == 'open':
                cycles.append(' -> '.join(stack[stack.index(t):] + [t]))
            elif t not in state:
                visit(t, stack)
        stack.pop()
        state[m] = 'done'

    for m in sorted(graph):
        if m not in state:
            visit(m, [])
    return cycles


# -------------------------------------------------------------------------------- tests
def test_the_layer_table_is_a_layering():
    """Every allowed layer exists and the allowances have no cycle (so 'higher' means
    something), and every module of the tree has a layer."""
    order = []

    def place(name, seen=()):
        assert name not in seen, f'LAYERS cycle through {name}'
        for dep in LAYERS[name]:
            assert dep in LAYERS, f'{name} allows unknown layer {dep}'
            place(dep, seen + (name,))
        if name not in order:
            order.append(name)
    for name in LAYERS:
        place(name)
    for name, allowed in LAYERS.items():      # lfd_ros never imports sim_bridge
        assert not name.startswith('lfd_ros') or \
            not any(d.startswith('sim_bridge') for d in allowed), name
    for module, _, _ in _modules(ROOT):
        assert layer_of(module) is not None, module


def test_the_tree_keeps_its_layers():
    assert layer_violations(ROOT) == []


def test_core_has_no_import_cycles():
    assert import_cycles(ROOT) == []


def test_the_walker_sees_real_imports_of_every_kind():
    """Independent of the rule: known imports of the tree (module level, inside a
    function, relative-free ``from pkg import module``) are found where they are."""
    found = imports(ROOT)
    assert 'lfd_ros.core.quaternion' in [t for t, _, _ in found['lfd_ros.core.dmp.pose']]
    # a function-level import: task_selection looks the task up when called
    assert any(t.startswith('lfd_ros.tasks') for t, _, _ in found['lfd_ros.pipeline'])
    assert any(t == 'lfd_ros.io.model_file' for t, _, _ in found['lfd_ros.nodes.playback'])


@pytest.fixture
def tree(tmp_path):
    """A copy of the packages' .py files, to plant inversions in."""
    for _, path, _ in _modules(ROOT):
        dst = tmp_path / path.relative_to(ROOT)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, dst)
    return tmp_path


def _plant(tree, rel, code):
    path = tree / rel
    lines = path.read_text(encoding='utf-8').splitlines()
    path.write_text('\n'.join(lines + code.splitlines()) + '\n', encoding='utf-8')
    return len(lines) + 1        # the first planted line


def test_a_planted_core_to_ros_import_fails_and_is_named(tree):
    line = _plant(tree, 'lfd_ros/core/quaternion.py', 'import lfd_ros.ros')
    bad = layer_violations(tree)
    assert bad == [f'lfd_ros/core/quaternion.py:{line}: lfd_ros.core.quaternion imports '
                   'lfd_ros.ros: layer lfd_ros.core may not import lfd_ros.ros '
                   '(allowed: none)']


def test_planted_function_level_relative_and_sim_bridge_imports_fail(tree):
    line = _plant(tree, 'lfd_ros/io/bags.py',
                  'def _late():\n    from lfd_ros.nodes import recorder\n    return recorder')
    rel = _plant(tree, 'lfd_ros/tasks/builtin.py', 'from ..cli import learn')
    sim = _plant(tree, 'lfd_ros/experiment/constraint.py', 'from sim_bridge.sim import scenes')
    bad = layer_violations(tree)
    assert len(bad) == 3, bad
    assert bad[0].startswith(f'lfd_ros/experiment/constraint.py:{sim}: ') and \
        'layer lfd_ros.experiment may not import sim_bridge.sim' in bad[0]
    assert bad[1].startswith(f'lfd_ros/io/bags.py:{line + 1}: lfd_ros.io.bags imports '
                             'lfd_ros.nodes.recorder: layer lfd_ros.io may not import '
                             'lfd_ros.nodes')
    assert bad[2].startswith(f'lfd_ros/tasks/builtin.py:{rel}: lfd_ros.tasks.builtin '
                             'imports lfd_ros.cli.learn: layer lfd_ros.tasks may not')


def test_a_planted_core_cycle_fails(tree):
    _plant(tree, 'lfd_ros/core/dmp/stepper.py',
           'def _back():\n    from lfd_ros.core.dmp import pose\n    return pose')
    assert layer_violations(tree) == []        # same layer: only the cycle check sees it
    assert import_cycles(tree) == ['lfd_ros.core.dmp.pose -> lfd_ros.core.dmp.stepper -> '
                                   'lfd_ros.core.dmp.pose']
