"""The task registry: one entry per task, found by name; a task added from outside lfd_ros.

Pure part: the built-in entries agree with the robot model, the scenes and the thesis'
protocol; look-ups and registrations fail with clear errors; plugins come in through the
environment and entry points; a new scene is one entry with its geometry function.
Topic-level part: ``line`` (test/task_plugin_line.py: a plugin that uses only the
registry API) is demonstrated by the real lfd_sim + lfd_recorder + lfd_demonstrator
processes, which find it through LFD_ROS_TASK_PLUGINS, and learned by lfd_learner
(the experiment's learning path: bags -> lfd_ros.core.learning.learn -> model); the
model's S is the task's and its reference reproduces what the plan demonstrated.
"""
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lfd_ros.core import quaternion as Q
from lfd_ros.core.robot_model import Q_LOWER, Q_UPPER, TOOLS, RobotModel
from lfd_ros.tasks import HOME_Q
from lfd_ros.tasks import (PLUGIN_ENV, Report, Scene, Task, get_scene, get_task,
                           home_q, register_scene, register_task, registry, scene_names,
                           task_names, unregister_scene, unregister_task)

HERE = os.path.dirname(os.path.abspath(__file__))
PLUGIN = 'task_plugin_line'


@pytest.fixture
def line_task():
    """The plugin's task registered in this process (and removed afterwards)."""
    import importlib
    mod = importlib.import_module(PLUGIN)
    task = mod.register()
    try:
        yield mod, task
    finally:
        unregister_task(mod.NAME)


# ------------------------------------------------------------------------- built-ins
def test_builtin_entries_agree_with_the_robot_model_and_the_scenes():
    from sim_bridge.sim import scenes
    assert task_names()[:3] == ('watering', 'drawing', 'orientation')
    assert scene_names()[:3] == ('empty', 'whiteboard', 'watering')
    for name in task_names():
        t = get_task(name)
        s = get_scene(t.scene)
        assert t.tool == s.tool and t.tool in TOOLS
        np.testing.assert_array_equal(t.home_q, s.home_q)
        q = np.asarray(t.home_q)
        assert np.all(q > Q_LOWER) and np.all(q < Q_UPPER)
    d = get_task('drawing')
    assert d.selection == (1, 0, 0, 0, 0, 0) and d.press_axis == 0 and d.press_sign == 1.0
    assert d.variants == ('K_var_ff', 'K_var_fb') and d.main_variant == 'K_var_fb'
    assert d.variant_mode('K_var_fb') == ('K_var', True)
    assert d.variant_mode('K_var_ff') == ('K_var', False)
    assert os.path.isfile(os.path.join(HERE, '..', 'config', d.feedback_params))
    w = get_task('watering')
    assert w.selection == (0,) * 6 and w.press_axis is None and w.main_variant == 'K_var'
    assert w.tool == 'watering_can' and w.scene == 'watering'
    # the watering plan starts where the arm is at home (can centre at (0.40, 0, 0.35))
    p, _ = RobotModel(w.tool).tcp_pose(np.asarray(w.home_q))
    np.testing.assert_allclose(p, w.make_plan().start_position, atol=1e-3)
    # the drawing plan's board is the scene's board, its home 3 cm in front of the maze
    assert d.make_plan().board_x == scenes.BOARD_X
    p, _ = RobotModel(d.tool).tcp_pose(np.asarray(d.home_q))
    np.testing.assert_allclose(p, [scenes.BOARD_X - 0.03, *scenes.MAZE_WAYPOINTS_YZ[0]],
                               atol=1e-3)
    o = get_task('orientation')
    assert not o.robot and o.plan is None and callable(registry.resolve(o.experiment))
    # HOME_Q is a view of the registry
    np.testing.assert_array_equal(HOME_Q['drawing'], home_q('whiteboard'))
    assert set(HOME_Q) >= set(task_names()) | set(scene_names())


def test_watering_generalisation_matches_scipy():
    gen = get_task('watering').generalisation
    rng = np.random.default_rng(0)
    p0, p1 = rng.normal(size=3), rng.normal(size=3)
    r0, r1 = Rotation.random(2, random_state=1)
    (s_pos, s_q), (g_pos, g_q) = gen.apply(p0, Q.wxyz_from_xyzw(r0.as_quat()), p1,
                                           Q.wxyz_from_xyzw(r1.as_quat()))
    np.testing.assert_allclose(s_pos, p0 + [0.05, 0, 0])
    np.testing.assert_allclose(g_pos, p1 + [0, 0, 0.15])
    # a rotation about the base y axis, applied after the learned orientation
    want = Rotation.from_euler('y', math.pi / 66) * r0
    assert Q.rotation_angle(s_q, Q.wxyz_from_xyzw(want.as_quat())) < 1e-12
    want = Rotation.from_euler('y', -math.pi / 16) * r1
    assert Q.rotation_angle(g_q, Q.wxyz_from_xyzw(want.as_quat())) < 1e-12
    assert gen.describe() == ('start +0.05 m in x and +π/66 about y, goal +0.15 m in z and '
                              '−π/16 about y')


def test_report_entries_hold_the_thesis_tables():
    w, d = get_task('watering').report, get_task('drawing').report
    assert w.dims == ('x', 'z', 'theta_y') and d.dims == ('y', 'z', 'f_x')
    assert w.thesis['rms_sd']['x'] == 0.033 and w.thesis['variants']['K_min']['z'] == 0.066
    assert d.thesis['variants']['K_var_ff']['f_x'] == 3.646
    assert w.figure('demonstrations') == 'fig6_demonstrations.png'
    assert d.figure('errors') == 'fig12_errors.png' and d.figure('plane') == 'fig11_yz.png'
    # the drawing notes compute the F_x error in sigma, the thesis' 3.646 / 1.418 = 2.6
    m = {'rms_sd': {'f_x': 2.0}, 'variants': {'K_var_ff': {'rms_err': {'f_x': 5.0}}}}
    text = ' '.join(d.note_lines(m))
    assert 'thesis\' F_x error: 2.6 σ; ours: 2.5 σ' in text
    outline = registry.resolve(d.outline)()
    assert len(outline) == 2 and all(np.asarray(b).shape[1] == 2 for b in outline)


# ------------------------------------------------------------------------- errors
def test_lookups_and_registrations_fail_clearly():
    with pytest.raises(ValueError, match="unknown task 'nope'; known: watering, drawing"):
        get_task('nope')
    with pytest.raises(ValueError, match="unknown scene 'moon'; known: empty, whiteboard"):
        get_scene('moon')
    with pytest.raises(ValueError, match='already registered'):
        register_task(Task('drawing', scene='whiteboard'))
    with pytest.raises(ValueError, match="unknown scene 'moon'"):
        register_task(Task('moonwalk', scene='moon'))
    with pytest.raises(ValueError, match='selection'):
        Task('x', scene='empty', selection=(2, 0, 0, 0, 0, 0))
    with pytest.raises(ValueError, match='selection: expected 6'):
        Task('x', scene='empty', selection=(1, 0, 0))
    with pytest.raises(ValueError, match="variant 'K_soft'"):
        Task('x', scene='empty', variants=('K_soft',))
    with pytest.raises(ValueError, match='need feedback_params'):
        Task('x', scene='empty', variants=('K_var_fb',))
    with pytest.raises(ValueError, match='main_variant'):
        Task('x', scene='empty', variants=('K_var',), main_variant='K_max')
    with pytest.raises(ValueError, match='home_q: expected 7'):
        Scene('s', tool='none', home_q=(0.0,) * 6)
    with pytest.raises(ValueError, match='report dims'):
        Report(dims=('w',))
    with pytest.raises(ValueError, match='no demonstrator plan'):
        get_task('orientation').make_plan()
    with pytest.raises(ValueError, match=r"unknown plan parameters \['lenght'\]"):
        get_task('watering').make_plan(lenght=1.0)
    with pytest.raises(ValueError, match='start_position: expected 3 values'):
        get_task('watering').make_plan(start_position=[0.4, 0.0])
    with pytest.raises(ValueError, match="cannot import no_such_module"):
        registry.resolve('no_such_module:thing')
    assert 'moonwalk' not in task_names()


# ------------------------------------------------------------------------- plugins
def _run_python(code, env=None):
    e = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [HERE, os.path.join(HERE, '..'), os.environ.get('PYTHONPATH', '')]))
    e.update(env or {})
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=e, timeout=120)


def test_a_plugin_named_in_the_environment_is_registered_at_the_first_look_up():
    code = ('from lfd_ros.tasks import get_task, task_names; t = get_task("line"); '
            'print(task_names(), t.tool, t.selection, t.press_axis, list(t.home_q))')
    r = _run_python(code, {PLUGIN_ENV: PLUGIN})
    assert r.returncode == 0, r.stderr
    names, rest = r.stdout.split(')', 1)
    assert names == ("('watering', 'drawing', 'orientation', 'drawing_tilted', 'wiping', "
                     "'constraint', 'line'")
    assert rest.split()[:1] == ['pen']             # the scene's tool
    assert list(get_scene('whiteboard').home_q) == eval(rest[rest.index('['):])
    r = _run_python('import lfd_ros.tasks as t; t.task_names()', {PLUGIN_ENV: 'no_such_plugin'})
    assert r.returncode != 0
    assert 'task plugin no_such_plugin (from $LFD_ROS_TASK_PLUGINS)' in r.stderr
    r = _run_python('import lfd_ros.tasks as t; print(t.task_names())')
    assert 'line' not in r.stdout


def test_entry_points_of_the_plugin_group_are_loaded(monkeypatch):
    import importlib.metadata as md
    calls = []

    class EntryPoint:
        name, value = 'mine', 'my_lab.tasks:register'

        def load(self):
            return lambda: calls.append(register_task(Task('ep_task', scene='empty'),
                                                      replace=True))

    def entry_points(group):
        return [EntryPoint()] if group == 'lfd_ros.tasks' else []

    monkeypatch.setattr(md, 'entry_points', entry_points)
    monkeypatch.delenv(PLUGIN_ENV, raising=False)
    try:
        registry.load_plugins(force=True)
        assert 'ep_task' in task_names() and len(calls) == 1
        assert get_task('ep_task').tool == 'none'
    finally:
        unregister_task('ep_task')


def test_the_demonstrator_parameters_of_a_registered_task_come_from_its_plan(line_task):
    from sim_bridge.nodes.demonstrator import task_params
    mod, task = line_task
    specs = task_params()
    defaults = {k: s.default for k, s in specs.items() if k != 'task'}
    assert 'line' in specs['task'].choices
    assert defaults['line.duration'] == 2.0 and defaults['line.start_yz'] == [-0.15, 0.55]
    assert (specs['line.force'].low, specs['line.force'].high) == (0.0, 20.0)
    assert specs['line.spread'].description == 'std of the sideways bulge half way [m]'
    assert task.make_plan(start_yz=[-0.1, 0.5]).start_yz == (-0.1, 0.5)


# --------------------------------------------------------------------------- scenes
def test_a_new_scene_is_one_entry_with_its_geometry():
    from sim_bridge.sim.mujoco_model import build_model
    from sim_bridge.sim.simulation import Simulation

    def shelf(world):
        world.solid('box', pos=[0.5, 0.3, 0.2], size=[0.1, 0.05, 0.2], name='shelf',
                    friction=(0.5, 0.005, 0.0001))
        world.visual('sphere', pos=[0.5, 0.3, 0.45], size=[0.03], name='knob')

    q = get_scene('empty').home_q
    register_scene(Scene('shelf', tool='pen', home_q=q, geometry=shelf))
    try:
        assert 'shelf' in scene_names()
        m = build_model('shelf')
        g, k = m.geom('shelf'), m.geom('knob')
        np.testing.assert_allclose(m.geom_pos[g.id], [0.5, 0.3, 0.2])
        np.testing.assert_allclose(m.geom_size[g.id], [0.1, 0.05, 0.2])
        np.testing.assert_allclose(m.geom_friction[g.id], [0.5, 0.005, 0.0001])
        assert m.geom_contype[g.id] == 1 and m.geom_conaffinity[g.id] == 2   # hits the robot
        assert m.geom_contype[k.id] == 0 and m.geom_conaffinity[k.id] == 0   # drawn only
        assert m.ngeom == build_model('empty', 'pen').ngeom + 2
        sim = Simulation('shelf')
        assert sim.tool == 'pen'
        np.testing.assert_array_equal(sim.q, q)
    finally:
        unregister_scene('shelf')
    with pytest.raises(ValueError, match="unknown scene 'shelf'"):
        build_model('shelf')


def test_the_plugin_plan_is_a_session_of_pressed_lines(line_task):
    from sim_bridge.teacher.plans import plan_session
    mod, task = line_task
    plan = task.make_plan()
    p0, q0 = RobotModel(task.tool).tcp_pose(np.asarray(task.home_q))
    session = plan_session(plan, 3, 5, p0, q0)
    assert [(e.kind, e.demo) for e in session.events][-3:] == [
        ('record_start', 2), ('record_stop', 2), ('end', -1)]
    step = np.linalg.norm(np.diff(session.position, axis=0), axis=1)
    assert step.max() < 0.5e-3                         # < 0.5 m/s: no jumps
    for k, sl in session.recorded_slices():
        assert np.all(np.abs(session.position[sl, 0] - mod.BOARD_X) < 1e-12)
        assert np.all(session.press[sl] >= plan.touch_force - 1e-12)
        b, _ = plan.bulge(5, k)
        z = session.position[sl, 2]
        assert np.max(np.abs(z - 0.55)) == pytest.approx(abs(b), rel=1e-3)


# ------------------------------------------------------------------ topic-level run
def test_a_plugin_task_is_demonstrated_and_learned_by_the_nodes(tmp_path, line_task):
    """lfd_sim + lfd_recorder + lfd_demonstrator + lfd_learner with the plugin named in
    LFD_ROS_TASK_PLUGINS: 3 demonstrations of ``line`` -> 3 bags -> model."""
    from std_msgs.msg import String

    from lfd_ros.experiment.processes import ProcessGroup, pick_domain_id, wait_until
    from lfd_ros.io.bags import read_demonstrations
    from lfd_ros.io.model_file import LfDModel
    from lfd_ros.ros import qos
    from rclpy_harness import RosHarness

    mod, task = line_task
    seed, n = 4, 3
    overrides = {'duration': 1.5, 'spread': 0.005}
    env = {PLUGIN_ENV: PLUGIN, 'PYTHONPATH': os.pathsep.join(
        [HERE, os.environ.get('PYTHONPATH', '')])}
    params = {'task': 'line', 'n_demos': n, 'seed': seed,
              **{f'line.{k}': v for k, v in overrides.items()}}
    with ProcessGroup(domain_id=pick_domain_id(os.getpid() * 7 + 3), extra_env=env,
                      log_dir=str(tmp_path / 'logs')) as group:
        h = RosHarness(group.domain_id)
        try:
            group.start('lfd_sim', params={'scene': task.scene, 'mode': 'lockstep'})
            recorder = group.start('lfd_recorder', params={'demo_dir': str(tmp_path / 'bags'),
                                                           'task': 'line', 'record_raw': False})
            states = h.collect(String, '/demonstrator/state', qos.LATCHED)
            demo = group.start('lfd_demonstrator', params=params)

            def finished():
                return states and (states[-1][1].data == 'done'
                                   or states[-1][1].data.startswith('error'))
            t0 = time.monotonic()
            assert wait_until(finished, 600.0, 0.2), demo.log_text()[-3000:]
            assert states[-1][1].data == 'done', demo.log_text()[-3000:]
            print(f'line session: {time.monotonic() - t0:.1f} s wall')
            print('\n'.join(ln for ln in demo.log_text().splitlines() if ' done (' in ln))
            model_path = str(tmp_path / 'line.npz')
            group.start('lfd_learner', params={'demo_dir': str(tmp_path / 'bags'),
                                               'task': 'line', 'model_path': model_path})
            res = h.call('/learner/learn', timeout=300)
            assert res.success, res.message + recorder.log_text()[-3000:]
        finally:
            h.close()
    model = LfDModel.load(model_path)
    # S from the registry entry, found by the learner process through the plugin
    assert model.task == 'line' and model.meta['n_demos'] == n
    np.testing.assert_array_equal(model.selection, task.selection)
    plan = task.make_plan(**overrides)
    demos = read_demonstrations([str(tmp_path / 'bags' / 'line')])
    assert len(demos) == n
    y0, z0 = plan.start_yz
    y1, _ = plan.end_yz
    planned, drawn = [], []
    for k, d in enumerate(demos):
        b, _ = plan.bulge(seed, k)
        # the pen drew on the board, pressing, from the start to the end of the line
        assert np.abs(d.position[:, 0] - mod.BOARD_X).max() < 1e-3
        assert abs(d.position[0, 1] - y0) < 2e-3 and abs(d.position[-1, 1] - y1) < 2e-3
        mid = np.abs(d.position[:, 1] - 0.5 * (y0 + y1)) < 0.2 * abs(y1 - y0)
        f_mid = float(np.mean(d.wrench[mid, 0]))
        # and bulged as the plan said, within the compliant hand's lag (a few mm)
        s = np.clip((d.position[:, 1] - y0) / (y1 - y0), 0.0, 1.0)
        bulge = d.position[:, 2] - z0
        e = float(np.max(np.abs(bulge - b * np.sin(np.pi * s))))
        planned.append(b)
        drawn.append(float(bulge[np.argmin(np.abs(s - 0.5))]))
        print(f'demo {k}: bulge {1e3 * b:+.2f} mm, drawn half way {1e3 * drawn[-1]:+.2f} mm, '
              f'max deviation {1e3 * e:.2f} mm, F_x {f_mid:.2f} N')
        assert f_mid == pytest.approx(plan.force, abs=0.5)
        assert e < 3e-3
    # the lag is much the same in all: the demonstrations differ from each other as planned
    dp = np.diff(planned)
    assert np.all(np.abs(np.diff(drawn) - dp) < 0.5e-3 + 0.15 * np.abs(dp))
    # the learned reference reproduces the demonstrated (mean) path and force
    rep = model.rollout(dt=0.01)
    mean = model.mean
    pos = np.column_stack([np.interp(rep.t, mean.t, mean.position[:, i]) for i in range(3)])
    err = np.linalg.norm(rep.position - pos, axis=1)
    assert err.max() < 1e-3, err.max()
    assert np.linalg.norm(rep.position[-1] - mean.position[-1]) < 1e-3
    assert abs(rep.position[0, 1] - y0) < 2e-3 and abs(rep.position[-1, 1] - y1) < 2e-3
    mid = np.abs(rep.position[:, 1] - 0.5 * (y0 + y1)) < 0.2 * abs(y1 - y0)
    assert np.mean(rep.wrench[mid, 0]) == pytest.approx(plan.force, abs=0.5)
    # the demonstrations agree at the ends and spread half way: so does sigma_z
    sz = model.sigma[:, 2]
    mid_m = np.abs(mean.position[:, 1] - 0.5 * (y0 + y1)) < 0.1 * abs(y1 - y0)
    b_std = np.std([plan.bulge(seed, k)[0] for k in range(n)], ddof=1)
    print(f'sigma_z: start {1e3 * sz[0]:.2f} mm, half way {1e3 * sz[mid_m].mean():.2f} mm, '
          f'std of the bulges {1e3 * b_std:.2f} mm; reference error max {1e3 * err.max():.2f} '
          'mm')
    assert sz[mid_m].mean() > 3 * max(sz[0], sz[-1])
    assert sz[mid_m].mean() == pytest.approx(b_std, rel=0.5)
