"""lfd-learn / lfd-rollout: the command-line contract, end to end, and their error lines."""
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from lfd_ros.core import quaternion as Q
from lfd_ros.io.bags import read_demonstrations, write_demonstration
from lfd_ros.cli import learn as learn_cli
from lfd_ros.io.model_file import CSV_COLUMNS, MODEL_VERSION, LfDModel
from lfd_ros.core.synthetic import watering_demonstrations

EXAMPLES = os.path.join(os.path.dirname(__file__), '..', 'lfd_ros', 'data', 'example_demos',
                        'watering')


def _cli(module, *args):
    """Run a CLI as a separate process, like a user would; returns (code, stdout, stderr)."""
    proc = subprocess.run([sys.executable, '-c', f'import {module} as m; m.main()', *args],
                          capture_output=True, text=True, timeout=300)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.fixture(scope='module')
def example_model(tmp_path_factory):
    out = str(tmp_path_factory.mktemp('model') / 'watering.model')
    assert learn_cli.main.__module__ == 'lfd_ros.cli.learn'
    code, stdout, stderr = _cli('lfd_ros.cli.learn', EXAMPLES, '-o', out)
    assert code == 0, stderr
    assert os.path.isfile(out)  # exactly the path given, no suffix added
    return out


def _read_csv(path):
    with open(path, encoding='utf-8') as f:
        header = f.readline().strip().split(',')
    return header, np.loadtxt(path, delimiter=',', skiprows=1)


def test_learn_and_rollout_defaults(example_model, tmp_path):
    model = LfDModel.load(example_model)
    assert model.task == 'watering' and model.meta['n_demos'] == 5
    assert model.sigma.shape == (len(model.mean), 12)
    assert len(model.meta['sources']) == 5
    csv = str(tmp_path / 'r.csv')
    code, stdout, stderr = _cli('lfd_ros.cli.rollout', example_model, '-o', csv)
    assert code == 0, stderr
    header, data = _read_csv(csv)
    assert header[:20] == list(CSV_COLUMNS)
    assert data[0, 0] == 0.0
    np.testing.assert_allclose(np.diff(data[:, 0]), 0.01, atol=1e-9)
    # default rollout reproduces the mean demonstration it learned
    mean = model.mean
    pos = np.column_stack([np.interp(data[:, 0], mean.t, mean.position[:, i]) for i in range(3)])
    assert np.sqrt(np.mean(np.sum((data[:, 1:4] - pos) ** 2, axis=1))) < 2e-3
    q = np.column_stack([data[:, 7], data[:, 4:7]])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    # stiffness within the (27) bounds, and varying (multi-demo K_var)
    k = data[:, 14:20]
    assert np.all(k[:, :3] >= 40 - 1e-9) and np.all(k[:, :3] <= 600 + 1e-9)
    assert np.all(k[:, 3:] >= 3 - 1e-9) and np.all(k[:, 3:] <= 15 + 1e-9)
    assert np.ptp(k[:, 0]) > 50.0
    assert np.all(np.isfinite(data))


def test_rollout_generalises_to_new_goal(example_model, tmp_path):
    model = LfDModel.load(example_model)
    g = model.dmp.goal_position_ + np.array([0.0, 0.0, 0.15])
    qg = Q.multiply(Q.quat_from_rotvec([0.0, -np.pi / 16, 0.0]), model.dmp.goal_quaternion_)
    goal = ','.join(f'{v:.12f}' for v in [*g, *Q.xyzw_from_wxyz(qg)])
    csv = str(tmp_path / 'g.csv')
    tau = 1.2 * model.dmp.tau_
    # The DMP converges to a *new* goal after tau: the goal offset passes a critically damped
    # filter with natural frequency sqrt(K)/tau (~1 rad/s here), so allow 8 s to settle.
    code, _, stderr = _cli('lfd_ros.cli.rollout', example_model, '-o', csv, '--goal', goal,
                           '--duration', f'{tau}', '--t-end', f'{tau + 8.0}', '--dt', '0.02')
    assert code == 0, stderr
    _, data = _read_csv(csv)
    assert tau + 8.0 - 0.02 < data[-1, 0] <= tau + 8.0 + 1e-9
    assert np.linalg.norm(data[-1, 1:4] - g) < 1e-3
    q_end = np.array([data[-1, 7], *data[-1, 4:7]])
    assert Q.rotation_angle(q_end, qg) < 5e-3


def _moved_goal(model):
    """The issue's example: 0.1 m up, 60 degrees about y (ROS order string, wxyz goal)."""
    g = model.dmp.goal_position_ + np.array([0.0, 0.0, 0.1])
    qg = Q.multiply(Q.quat_from_rotvec([0.0, -np.pi / 3, 0.0]), model.dmp.goal_quaternion_)
    return g, qg, ','.join(repr(float(v)) for v in [*g, *Q.xyzw_from_wxyz(qg)])


def _goal_distance(row, g, qg):
    q = np.array([row[7], *row[4:7]])
    return float(np.linalg.norm(row[1:4] - g)), float(Q.rotation_angle(q, qg))


def test_rollout_by_default_ends_settled_at_a_moved_goal(example_model, tmp_path):
    model = LfDModel.load(example_model)
    g, qg, goal = _moved_goal(model)
    csv = str(tmp_path / 'settled.csv')
    code, _, stderr = _cli('lfd_ros.cli.rollout', example_model, '-o', csv, '--goal', goal)
    assert code == 0, stderr
    assert 'warning' not in stderr, stderr
    _, data = _read_csv(csv)
    dp, dr = _goal_distance(data[-1], g, qg)
    assert dp <= 1e-4 and dr <= 1e-3, (dp, dr)
    # it ran on past tau (at tau it is millimetres short), and stopped once settled
    tau = model.dmp.tau_
    assert tau + 1.0 < data[-1, 0] < 3.0 * tau
    dp_tau, dr_tau = _goal_distance(data[int(round(tau / 0.01))], g, qg)
    assert dp_tau > 1e-3 and dr_tau > 1e-2
    dp_prev, dr_prev = _goal_distance(data[-2], g, qg)
    assert dp_prev > 1e-4 or dr_prev > 1e-3


def test_rollout_with_short_t_end_says_how_far_from_the_goal(example_model, tmp_path):
    model = LfDModel.load(example_model)
    g, qg, goal = _moved_goal(model)
    csv = str(tmp_path / 'short.csv')
    t_end = round(model.dmp.tau_, 2)
    code, _, stderr = _cli('lfd_ros.cli.rollout', example_model, '-o', csv, '--goal', goal,
                           '--t-end', str(t_end))
    assert code == 0, stderr
    _, data = _read_csv(csv)
    assert data[-1, 0] == pytest.approx(t_end, abs=1e-9)
    dp, dr = _goal_distance(data[-1], g, qg)
    m = re.search(r'stopped at t = ([0-9.]+) s, ([0-9.]+) mm and ([0-9.]+) rad from the goal '
                  r'\(--t-end', stderr)
    assert m, stderr
    assert float(m.group(1)) == pytest.approx(t_end, abs=1e-3)
    assert float(m.group(2)) == pytest.approx(1e3 * dp, abs=2e-3) and dp > 1e-3
    assert float(m.group(3)) == pytest.approx(dr, abs=2e-4) and dr > 1e-2


def test_rollout_imports_no_scipy_integrate(example_model, tmp_path):
    """lfd-rollout's start-up and run import only what a rollout needs."""
    csv = str(tmp_path / 'imports.csv')
    code = ('import sys\n'
            'import lfd_ros.cli.rollout as m\n'
            'at_import = "scipy.integrate" in sys.modules\n'
            'try:\n'
            f'    m.main([{example_model!r}, "-o", {csv!r}])\n'
            'except SystemExit as e:\n'
            '    assert e.code == 0, e.code\n'
            'print(at_import, "scipy.integrate" in sys.modules)\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[-2:] == ['False', 'False'], proc.stdout
    assert os.path.isfile(csv)


def test_single_demonstration_constant_stiffness(tmp_path):
    demo = watering_demonstrations(n_demos=1, duration=4.0, seed=3)[0]
    bag = write_demonstration(str(tmp_path / 'one'), demo, custom_data={'task': 'watering'})
    out = str(tmp_path / 'one.model')
    assert learn_cli.main.__module__  # imported: same process is fine for the happy path
    assert learn_cli.learn_from_paths([bag], out).single_demo
    model = LfDModel.load(out)
    rep = model.rollout(dt=0.05)
    np.testing.assert_allclose(rep.stiffness, np.tile([400, 400, 400, 12, 12, 12], (len(rep.t), 1)))


def test_learn_errors_are_one_line(tmp_path):
    out = str(tmp_path / 'm')
    cases = [
        ([str(tmp_path / 'missing')], 'no such file or directory'),
        ([str(tmp_path)], 'no rosbag2 bag'),
    ]
    for args, expected in cases:
        code, stdout, stderr = _cli('lfd_ros.cli.learn', *args, '-o', out)
        assert code != 0
        assert 'Traceback' not in stderr
        lines = [ln for ln in stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and expected in lines[0] and lines[0].startswith('lfd-learn: error:')
        assert not os.path.exists(out)


def test_rollout_errors_are_one_line(example_model, tmp_path):
    csv = str(tmp_path / 'x.csv')
    bad_model = tmp_path / 'bad.model'
    bad_model.write_text('not a model')
    cases = [
        ([str(tmp_path / 'none.model'), '-o', csv], 'no such model file'),
        ([str(bad_model), '-o', csv], 'not an lfd_ros model file'),
        ([example_model, '-o', csv, '--goal', '0.5,0,0.4,0,0,0,0'], 'zero quaternion'),
        ([example_model, '-o', csv, '--goal', '0.5,0,0.4'], 'expected 7'),
        ([example_model, '-o', csv, '--duration', '-1'], 'expected > 0'),
    ]
    for args, expected in cases:
        code, _, stderr = _cli('lfd_ros.cli.rollout', *args)
        assert code != 0 and 'Traceback' not in stderr, stderr
        lines = [ln for ln in stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and expected in lines[0], stderr
    # a non-unit goal quaternion is a warning, and the rollout still happens
    code, _, stderr = _cli('lfd_ros.cli.rollout', example_model, '-o', csv, '--goal',
                           '0.6,0.0,0.45,0,0,0,2')
    assert code == 0 and 'normalised' in stderr
    _, data = _read_csv(csv)
    assert np.all(np.isfinite(data))


def test_warnings_for_repaired_bags(tmp_path):
    demos = watering_demonstrations(n_demos=2, duration=3.0, seed=5)
    d = demos[1]
    d.position[40] = np.nan
    for k, demo in enumerate(demos):
        write_demonstration(str(tmp_path / 'set' / f'demo_{k:03d}'), demo)
    out = str(tmp_path / 'm.model')
    code, _, stderr = _cli('lfd_ros.cli.learn', str(tmp_path / 'set'), '-o', out)
    assert code == 0, stderr
    assert 'warning' in stderr and 'demo_001' in stderr
    model = LfDModel.load(out)
    assert np.all(np.isfinite(model.sigma)) and np.all(np.isfinite(model.mean.position))
    assert len(read_demonstrations([str(tmp_path / 'set')])) == 2


DATA = os.path.join(os.path.dirname(__file__), 'data')


def test_model_file_written_by_the_previous_release_loads_and_rolls_out_the_same(tmp_path):
    """test/data/model_v1_watering.npz and its rollout were written by lfd_ros before the
    DMP integrator was unified (scipy RK45 rollout): the file format is unchanged and the
    fixed-step rollout reproduces the old one."""
    path = os.path.join(DATA, 'model_v1_watering.npz')
    ref = np.load(os.path.join(DATA, 'model_v1_watering_rollout.npz'))
    model = LfDModel.load(path)
    rep = model.rollout(goal_position=ref['goal_position'], goal_quaternion=ref['goal_quaternion'],
                        dt=float(ref['dt']), t_end=float(ref['t_end']))
    assert rep.table().shape == ref['table'].shape
    np.testing.assert_allclose(rep.table(), ref['table'], atol=1e-7, rtol=1e-9)
    # saved again: the same keys and arrays, as the current version (a diagonal model)
    assert model.stiffness_model == 'diagonal' and model.covariance is None
    out = str(tmp_path / 'again.npz')
    model.save(out)
    with np.load(path) as a, np.load(out) as b:
        assert sorted(a.files) == sorted(b.files)
        assert int(a['version']) == 1 and int(b['version']) == MODEL_VERSION == 2
        for k in a.files:
            if k not in ('meta', 'version'):
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_the_in_memory_model_and_its_file_are_apart(tmp_path):
    """core.model.LfDModel has no file I/O; io.model_file saves and loads it unchanged.
    core.learning.learn takes S as an argument (default zeros); lfd_ros.pipeline.learn
    takes it from the task registry and gives a model that saves itself."""
    import dataclasses
    from lfd_ros.core import model as core_model
    from lfd_ros.core.learning import learn as core_learn
    from lfd_ros.io.model_file import load_model, save_model
    from lfd_ros.pipeline import learn
    from lfd_ros.tasks import get_task
    demos = watering_demonstrations(n_demos=2, duration=3.0, seed=5)
    pure = core_learn(demos, task='drawing')
    assert type(pure) is core_model.LfDModel and not hasattr(pure, 'save')
    np.testing.assert_array_equal(pure.selection, np.zeros(6))
    s = np.asarray(get_task('drawing').selection, dtype=float)
    assert s.any()
    np.testing.assert_array_equal(core_learn(demos, task='drawing', selection=s).selection, s)
    full = learn(demos, task='drawing')
    assert isinstance(full, LfDModel)
    np.testing.assert_array_equal(full.selection, s)
    for f in dataclasses.fields(core_model.LfDModel):
        if f.name not in ('selection', 'meta'):
            a, b = getattr(pure, f.name), getattr(full, f.name)
            if isinstance(a, np.ndarray):
                np.testing.assert_array_equal(a, b)
    back = load_model(save_model(pure, str(tmp_path / 'm.npz')))
    assert isinstance(back, LfDModel) and back.task == 'drawing'
    want, got = pure.rollout(dt=0.01), back.rollout(dt=0.01)
    np.testing.assert_array_equal(got.position, want.position)
    np.testing.assert_array_equal(got.stiffness, want.stiffness)
