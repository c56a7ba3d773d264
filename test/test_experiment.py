"""lfd-experiment end to end (shortened protocol): real node processes, metrics, no orphans."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from lfd_ros.io.bags import find_bags, read_demonstration


def _run(*args, timeout=900):
    return subprocess.run([sys.executable, '-c', 'from lfd_ros.cli.experiment import main; main()',
                           *args], capture_output=True, text=True, timeout=timeout)


def _alive_pids(log_dir):
    path = os.path.join(log_dir, 'pids')
    alive = []
    if os.path.exists(path):
        for line in open(path, encoding='utf-8'):
            pid = int(line.split()[0])
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                continue
            with open(f'/proc/{pid}/stat', encoding='utf-8') as f:
                if f.read().split()[2] != 'Z':
                    alive.append(line.strip())
    return alive


@pytest.fixture(scope='module')
def watering(tmp_path_factory):
    out = str(tmp_path_factory.mktemp('exp'))
    proc = _run('watering', '--quick', '--out', out)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return out, proc.stdout


def test_watering_metrics_schema_and_physics(watering):
    out, stdout = watering
    with open(os.path.join(out, 'watering', 'metrics.json'), encoding='utf-8') as f:
        m = json.load(f)
    assert m['task'] == 'watering'
    assert set(m['rms_sd']) == {'x', 'z', 'theta_y'}
    assert set(m['variants']) >= {'K_var', 'K_min', 'K_max'}
    for v in m['variants'].values():
        assert set(v['rms_err']) >= {'x', 'z', 'theta_y'}
        assert all(np.isfinite(x) and x >= 0 for x in v['rms_err'].values())
    for k in ('period_mean_ms', 'jitter_p99_ms', 'missed_cycles'):
        assert k in m['controller']
    assert {'demonstrate', 'learn', 'reproduce', 'generalise'} <= set(m['timings_s'])
    # physics, not bookkeeping: the soft arm (K_min = 40 N/m) lags the stiff one (600 N/m)
    err = {k: v['rms_err'] for k, v in m['variants'].items()}
    for d in ('x', 'z'):
        assert err['K_min'][d] > 1.5 * err['K_max'][d], err
    # generalised goal reached (the full run's target is 2 mm / 0.01 rad after a longer hold)
    assert m['generalisation']['goal_error_m'] < 0.01
    assert m['generalisation']['goal_error_rad'] < 0.05
    # the progress lines name every phase
    for phase in ('demonstrate', 'learn', 'reproduce', 'generalise', 'report'):
        assert f'[watering] {phase}:' in stdout


def test_watering_artefacts_and_no_orphans(watering):
    out, _ = watering
    tdir = os.path.join(out, 'watering')
    demos = find_bags([os.path.join(tdir, 'bags', 'watering')])
    assert len(demos) == 2
    for b in demos:
        d = read_demonstration(b)
        assert d.duration > 2.0 and np.ptp(d.position[:, 2]) > 0.05  # the can was raised
    report = open(os.path.join(tdir, 'report.md'), encoding='utf-8').read()
    # the RMS table: our σ recomputed from the model file with numpy alone (columns x, z,
    # theta_y of sigma (n, 12), SIGMA_DIMS order), our errors as metrics.json has them
    with np.load(os.path.join(tdir, 'model.npz')) as z:
        sigma = z['sigma']
    with open(os.path.join(tdir, 'metrics.json'), encoding='utf-8') as f:
        err = json.load(f)['variants']
    rows = {}
    for line in report.splitlines():
        if line.startswith('| '):
            cells = [c.strip() for c in line.strip('|').split('|')]
            rows[cells[0]] = cells
    header = rows['dimension']
    for label, col, dim in (('x [m]', 0, 'x'), ('z [m]', 2, 'z'), ('theta_y [rad]', 4, 'theta_y')):
        row = dict(zip(header, rows[label]))
        assert row['SD (ours)'] == f'{np.sqrt(np.mean(sigma[:, col] ** 2)):.4f}', (label, row)
        for v in ('K_var', 'K_min', 'K_max'):
            assert row[f'{v} (ours)'] == f"{err[v]['rms_err'][dim]:.4f}", (label, v, row)
            assert row[f'{v} (thesis)'] not in ('', '–')          # beside the thesis' Table 1
    for fig in ('fig6_demonstrations.png', 'fig7_stiffness.png', 'fig8_errors.png',
                'fig9_generalisation.png'):
        assert os.path.getsize(os.path.join(tdir, fig)) > 10_000
    assert os.path.isfile(os.path.join(tdir, 'model.npz'))
    assert _alive_pids(os.path.join(tdir, 'logs')) == []


def test_orientation_fig5(tmp_path):
    proc = _run('orientation', '--out', str(tmp_path), timeout=300)
    assert proc.returncode == 0, proc.stderr
    with open(tmp_path / 'orientation' / 'metrics.json', encoding='utf-8') as f:
        v = json.load(f)['variants']
    assert v['all']['max_dev_rad'] < 0.03
    for name in ('no_continuity', 'no_singularity_hold', 'no_goal_flip'):
        assert v[name]['max_dev_rad'] > 0.5, name


def test_interrupt_leaves_no_orphans(tmp_path):
    proc = subprocess.Popen([sys.executable, '-c',
                             'from lfd_ros.cli.experiment import main; main()',
                             'drawing', '--quick', '--out', str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            # SIGINT as a terminal delivers it: a shell's background job
                            # inherits it ignored, and Python then keeps it ignored
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    log_dir = tmp_path / 'drawing' / 'logs'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(_alive_pids(str(log_dir))) < 2:
        time.sleep(0.2)
    started = open(log_dir / 'pids', encoding='utf-8').read().splitlines()
    assert len(started) >= 2
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert 'Traceback' not in out
    assert _alive_pids(str(log_dir)) == [], out
