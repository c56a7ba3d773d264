"""Launch files (launch/*.launch.yaml) through lfd_ros.io.launch_file and lfd-launch."""
import contextlib
import importlib
import os
import signal

import pytest

from desktop import launch, launch_logs, launched_alive, missing, xvfb
from lfd_ros.experiment.processes import console_scripts, pick_domain_id, ros_env, wait_until
from lfd_ros.io.launch_file import LaunchError, load_launch, parse_launch
from lfd_ros.ros.parameters import CONFIG_FILES, node_schema

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCH = os.path.join(ROOT, 'launch')
FILES = {'teach.launch.yaml': {}, 'reproduce.launch.yaml': {},
         'robot.launch.yaml': {'model': '/tmp/m.npz', 'calibration': '/tmp/c.yaml'}}
#: executable -> node module (the ones with a schema)
MODULES = {'lfd_' + f.removesuffix('.yaml'): m for f, m in CONFIG_FILES.items()}


@pytest.mark.parametrize('fname', sorted(FILES))
def test_every_shipped_file_names_real_executables_parameters_and_files(fname):
    nodes, args = load_launch(os.path.join(LAUNCH, fname), FILES[fname])
    assert nodes
    scripts = console_scripts()
    for n in nodes:
        assert n.executable in scripts, n.executable
        schema = node_schema(importlib.import_module(MODULES[n.executable]))
        for name, value in n.params.items():       # declared, and of the declared type
            assert name in schema, (fname, n.executable, name)
            schema[name].check(name, value)
        for f in n.params_files:
            assert os.path.isfile(f), f
    assert len({n.name for n in nodes}) == len(nodes)


def test_arguments_and_typed_values():
    nodes, args = load_launch('teach.launch.yaml', {'task': 'pour', 'start_distance': '0.005'})
    assert args['task'] == 'pour' and args['scene'] == 'empty'
    sim, view, teleop, rec, learner = nodes
    assert view.params == {'scene': 'empty'}
    assert sim.params == {'scene': 'empty', 'mode': 'realtime', 'teach_mode': True}
    assert rec.params['start_distance'] == 0.005          # read as YAML: a double
    assert learner.params['model_path'] == '~/lfd_models/{task}.npz'
    nodes, _ = load_launch('reproduce.launch.yaml')
    ctl = nodes[2]
    assert ctl.params_files == [os.path.join(ROOT, 'config', 'controller.yaml')]
    assert ctl.params == {'task': ''}


@pytest.mark.parametrize('text, message', [
    ('launch:\n- group: {}\n', "tag 'group' is not supported"),
    ('launch:\n- node: {pkg: lfd_ros, exec: lfd_sim, output: screen}\n',
     'unsupported key(s) output'),
    ('launch:\n- node: {pkg: turtlesim, exec: turtlesim_node}\n', "pkg 'turtlesim'"),
    ('launch:\n- node: {pkg: lfd_ros, exec: lfd_sim, param: [{name: a, value: $(env HOME)}]}\n',
     'substitution $(env HOME) is not supported'),
    ('launch:\n- node: {pkg: lfd_ros, exec: lfd_sim, param: [{name: a, value: $(var b)}]}\n',
     "no arg 'b' declared"),
    ('launch:\n- arg: {name: model}\n', "argument 'model' has no default"),
    ('nodes: []\n', 'one top-level "launch:" list'),
])
def test_what_is_not_supported_is_refused_by_name(text, message):
    with pytest.raises(LaunchError) as exc:
        parse_launch(text, source='x.launch.yaml')
    assert message in str(exc.value) and 'x.launch.yaml' in str(exc.value)


def test_an_undeclared_argument_is_refused_naming_the_declared_ones():
    with pytest.raises(LaunchError, match=r"unknown argument\(s\) sceen \(declared: task, "
                                          r"scene, demo_dir"):
        load_launch('teach.launch.yaml', {'sceen': 'whiteboard'})


@pytest.mark.parametrize('fname, args, services', [
    ('teach.launch.yaml', ['scene:=empty'],
     ['/recorder/start', '/recorder/discard', '/learner/learn', '/sim/reset']),
    ('reproduce.launch.yaml', [], ['/playback/start', '/sim/reset']),
    ('robot.launch.yaml', ['model:=/nonexistent.npz', 'calibration:='],
     ['/playback/start', '/adapter/tare']),
])
def test_each_file_starts_its_nodes_and_they_connect(tmp_path, fname, args, services):
    import rclpy
    from rclpy.context import Context
    domain = pick_domain_id(os.getpid() + hash(fname) % 1000)
    extra = [f'demo_dir:={tmp_path}'] if fname.startswith('teach') else []
    nodes = load_launch(fname, dict(a.split(':=') for a in args + extra))[0]
    with contextlib.ExitStack() as stack:
        display = {}
        if any(n.executable == 'lfd_view' for n in nodes):     # the view needs a display
            if missing('Xvfb'):
                pytest.skip('lfd_view needs a display: Xvfb (scripts/ci_system_deps.sh)')
            display = {'DISPLAY': stack.enter_context(xvfb(base=60))}
        proc = launch(fname, ros_env(domain, display), tmp_path / 'logs', *args, *extra)
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node('launch_probe', context=ctx)
        try:
            def ready():
                names = {n for n, _ in node.get_service_names_and_types()}
                return all(s in names for s in services)
            assert wait_until(ready, 90.0, 0.5), (
                sorted(n for n, _ in node.get_service_names_and_types()),
                proc.poll(), launch_logs(tmp_path / 'logs'))
            assert len(launched_alive(str(tmp_path / 'logs'))) == len(nodes)
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
            proc.send_signal(signal.SIGINT)
            out, _ = proc.communicate(timeout=60)
    assert 'Traceback' not in out, out
    assert launched_alive(str(tmp_path / 'logs')) == []
