"""lfd-experiment report text on constructed metrics: the sentences say what the numbers are."""
from types import SimpleNamespace

import numpy as np
import pytest

from lfd_ros.experiment.report import _orientation_markdown, _robot_markdown


def _orientation_metrics(dev_all, outside=0.001, theta=0.02):
    return {'task': 'orientation', 'theta_thres_rad': theta,
            'variants': {'all': {'max_dev_rad': dev_all, 'rms_dev_rad': dev_all / 5,
                                 'max_dev_outside_hold_rad': outside},
                         'no_continuity': {'max_dev_rad': 1.5, 'rms_dev_rad': 0.4},
                         'no_singularity_hold': {'max_dev_rad': 3.1, 'rms_dev_rad': 1.2},
                         'no_goal_flip': {'max_dev_rad': 2.0, 'rms_dev_rad': 0.9}}}


def test_orientation_report_states_the_measured_deviation_against_theta_thres():
    text = _orientation_markdown(_orientation_metrics(0.021))
    assert 'stays within' not in text and 'within θ_thres' not in text
    assert 'largest deviation from the demonstration is 0.0210 rad' in text
    assert '0.0010 rad more than θ_thres = 0.02 rad' in text
    assert 'outside the region' in text and 'it is 0.0010 rad' in text
    assert 'no_singularity_hold 3.100 rad' in text
    # the same report with a deviation below the threshold says so, with the numbers
    text = _orientation_markdown(_orientation_metrics(0.0150, theta=0.03))
    assert 'is 0.0150 rad, within θ_thres = 0.03 rad' in text
    assert 'more than θ_thres' not in text
    assert '| all | 0.0150 | 0.0030 |' in text


def _table(text):
    """The RMS table of report.md as (header cells, {dimension label: cells})."""
    rows = [ln for ln in text.splitlines() if ln.startswith('| ')]
    cells = [[c.strip() for c in ln.strip('|').split('|')] for ln in rows]
    sep = [ln for ln in text.splitlines() if ln.startswith('|---')][0]
    assert sep.count('|') - 1 == len(cells[0])          # a well-formed markdown table
    return cells[0], {c[0]: c for c in cells[1:]}


def _robot_exp(task, variants, rms_sd):
    exp = SimpleNamespace(task=task, scene='s', tool='t')
    m = {'n_demos': 3, 'duration_s': 10.0, 'rms_sd': rms_sd, 'generalisation': {},
         'controller': {}, 'timings_s': {},
         'variants': {k: {'rms_err': e} for k, e in variants.items()}}
    return exp, m


def test_drawing_table_has_a_thesis_column_only_beside_the_thesis_variant():
    """The thesis ran feed-forward force only (K_var_ff): K_var_fb (ours) gets no thesis
    column, K_var_ff gets the thesis' Table 2 numbers beside ours."""
    exp, m = _robot_exp('drawing', {'K_var_ff': {'y': 0.0032, 'z': 0.0043, 'f_x': 4.37},
                                    'K_var_fb': {'y': 0.0014, 'z': 0.0012, 'f_x': 0.31}},
                        {'y': 0.0030, 'z': 0.0077, 'f_x': 0.51})
    header, rows = _table(_robot_markdown(exp, m, {}))
    assert header == ['dimension', 'SD (ours)', 'SD (thesis)', 'K_var_ff (ours)',
                      'K_var_ff (thesis)', 'K_var_fb (ours)']
    assert rows['y [m]'] == ['y [m]', '0.0030', '0.0190', '0.0032', '0.0090', '0.0014']
    assert rows['f_x [N]'][3:] == ['4.370', '3.646', '0.310']


def test_watering_table_has_every_thesis_column():
    err = {'x': 0.0025, 'z': 0.0010, 'theta_y': 0.0218}
    exp, m = _robot_exp('watering', {'K_var': err, 'K_min': err, 'K_max': err},
                        {'x': 0.0128, 'z': 0.0055, 'theta_y': 0.0408})
    header, rows = _table(_robot_markdown(exp, m, {}))
    assert header[3:] == ['K_var (ours)', 'K_var (thesis)', 'K_min (ours)', 'K_min (thesis)',
                          'K_max (ours)', 'K_max (thesis)']
    assert rows['theta_y [rad]'][1:5] == ['0.0408', '0.0510', '0.0218', '0.1260']


def test_constraint_frame_section_states_the_identified_normal():
    """A model learned from contact on a board tilted 30/20 deg: the summary's mean normal
    is the board's (scipy's rotation, independent of the identification), the report
    says it, and a model without contact has no section."""
    from scipy.spatial.transform import Rotation

    from lfd_ros.pipeline import learn
    from lfd_ros.experiment.report import _constraint_markdown, constraint_summary
    from test_constraint_frame import contact_demo
    r = Rotation.from_euler('zy', [20.0, 30.0], degrees=True).as_matrix()
    model = learn([contact_demo(r, seed=k)[0] for k in range(3)], task='')
    cf = constraint_summary(model)
    angle = np.degrees(np.arccos(np.dot(cf['mean_normal'], r[:, 0])))
    assert angle < 1.0, cf
    want = np.degrees(np.arccos(r[0, 0]))           # the tilted normal from base x
    assert abs(cf['normal_from_base_x_deg'] - want) < 1.0
    assert 0.4 < cf['contact_fraction'] < 0.7        # 2.4 s of pressing in 5 s
    text = '\n'.join(_constraint_markdown(cf))
    assert f'{cf["normal_from_base_x_deg"]:.1f}° from base x' in text
    free = [contact_demo(r, seed=k)[0] for k in range(2)]
    for d in free:
        d.wrench[:] = 0.0
    assert constraint_summary(learn(free, task='')) is None


# ---------------------------------------------------------------------- the results page
def _constraint_metrics():
    row = {'n': 100, 'f_n': 0.275, 'tangent': 0.00231, 'contact_lost': 0.017,
           'f_n_mean_set': 5.0, 'f_n_mean_measured': 4.9}
    bad = dict(row, f_n=1.155, tangent=0.01019, contact_lost=0.02)
    return {'task': 'constraint',
            'tilted': {'board_tilt_deg': [30.0, 20.0],
                       'sigma': {'f_n': 0.508, 'tangent': 0.00831},
                       'tilted_S_surface': row, 'tilted_S_base': bad,
                       'identification': {'max_error_deg': 2.03, 'p95_error_deg': 1.96,
                                          'contact_samples': 502, 'contact_fraction': 0.7}},
            'wiping': {'sigma': {'f_n': 0.376, 'tangent': 0.01057}, 'wiping_S_identified': row,
                       'wiping_S_base': bad}}


def test_results_page_is_stamped_and_holds_the_reports_numbers():
    """The page of a synthetic run: the commit and machine stamps, and every table row the
    tasks' own reports print (watering, drawing, Fig. 5, constraint), number for number."""
    import os
    import platform
    import socket

    from lfd_ros.experiment.constraint import constraint_markdown
    from lfd_ros.experiment.results_page import machine_stamp, results_markdown
    err = {'x': 0.0025, 'z': 0.0010, 'theta_y': 0.0218}
    wat, m_wat = _robot_exp('watering', {'K_var': err, 'K_min': dict(err, x=0.0189),
                                         'K_max': err},
                            {'x': 0.0128, 'z': 0.0055, 'theta_y': 0.0408})
    drw, m_drw = _robot_exp('drawing', {'K_var_ff': {'y': 0.0032, 'z': 0.0043, 'f_x': 4.37},
                                        'K_var_fb': {'y': 0.0014, 'z': 0.0012, 'f_x': 0.31}},
                            {'y': 0.0030, 'z': 0.0077, 'f_x': 0.51})
    m_wat['generalisation'] = {'goal_error_m': 0.00058, 'goal_error_rad': 0.0023,
                               'settle_time_after_tau_s': 8.0}
    orient = _orientation_metrics(0.021)
    summary = {'watering': m_wat, 'drawing': m_drw, 'orientation': orient,
               'constraint': _constraint_metrics()}
    machine = machine_stamp()
    assert machine['cores'] == os.cpu_count()
    assert machine['python'] == platform.python_version()
    assert platform.release() in machine['kernel']
    page = results_markdown(summary, 'f' * 40 + '-dirty', machine, 'lfd-experiment all')
    assert f'- commit: `{"f" * 40}-dirty`' in page
    assert (f'- machine: {machine["cpu"]}, {os.cpu_count()} cores, {machine["kernel"]}, '
            f'Python {platform.python_version()}') in page
    host = socket.gethostname()
    assert len(host) < 4 or host not in page
    rows = {ln for ln in page.splitlines() if ln.startswith('| ')}
    reports = [_robot_markdown(wat, m_wat, {}), _robot_markdown(drw, m_drw, {}),
               _orientation_markdown(orient), constraint_markdown(summary['constraint'])]
    for text in reports:
        table = [ln for ln in text.splitlines()
                 if ln.startswith('| ') and not ln.startswith('| phase')]   # not timings
        assert table and set(table) <= rows, set(table) - rows
    # numbers the page must carry, against the inputs above (not the code's formatting)
    assert '| x [m] | 0.0128 | 0.0330 | 0.0025 | 0.0120 | 0.0189 | 0.0400 | 0.0025 |' \
        in page
    assert '| f_x [N] | 0.510 | 1.418 | 4.370 | 3.646 | 0.310 |' in page
    assert '| all | 0.0210 | 0.0042 |' in page
    assert '| S in the board frame (ours) | 0.275 (0.54 σ) | 2.31 (0.28 σ) | 1.7 % |' in page
    assert 'within 2.03° of the board' in page
    assert '**0.58 mm** and **0.0023 rad**' in page        # the generalisation, as reported
    assert '**0.58 mm** and **0.0023 rad**' in _robot_markdown(wat, m_wat, {})


def test_commit_stamp_in_and_out_of_git(tmp_path):
    import subprocess

    from lfd_ros.experiment.results_page import commit_stamp
    out_of_git = tmp_path / 'plain'
    out_of_git.mkdir()
    assert commit_stamp(str(out_of_git)) == 'unknown'
    repo = tmp_path / 'repo'
    repo.mkdir()
    git = ['git', '-C', str(repo), '-c', 'user.name=t', '-c', 'user.email=t@t']
    subprocess.run(git + ['init', '-q'], check=True)
    (repo / 'a.py').write_text('x = 1\n')
    (repo / 'results.md').write_text('old\n')
    subprocess.run(git + ['add', '.'], check=True)
    subprocess.run(git + ['commit', '-qm', 'c'], check=True)
    sha = subprocess.run(git + ['rev-parse', 'HEAD'], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert len(sha) == 40 and commit_stamp(str(repo)) == sha
    (repo / 'new.txt').write_text('untracked\n')          # untracked: still clean
    assert commit_stamp(str(repo)) == sha
    (repo / 'results.md').write_text('new\n')             # the page itself: ignored
    assert commit_stamp(str(repo), ignore=(str(repo / 'results.md'),)) == sha
    assert commit_stamp(str(repo)) == sha + '-dirty'
    (repo / 'a.py').write_text('x = 2\n')
    assert commit_stamp(str(repo), ignore=(str(repo / 'results.md'),)) == sha + '-dirty'


def test_lfd_experiment_writes_the_results_page(tmp_path):
    """lfd-experiment orientation --results-md: the page's Fig. 5 rows are the numbers of
    the run's metrics.json."""
    import json

    from lfd_ros.cli.experiment import main
    page = tmp_path / 'docs' / 'results.md'
    with pytest.raises(SystemExit) as exc:
        main(['orientation', '--out', str(tmp_path / 'res'), '--results-md', str(page)])
    assert exc.value.code == 0
    text = page.read_text(encoding='utf-8')
    metrics = json.loads((tmp_path / 'res' / 'orientation' / 'metrics.json').read_text())
    for name, v in metrics['variants'].items():
        assert f'| {name} | {v["max_dev_rad"]:.4f} | {v["rms_dev_rad"]:.4f} |' in text
    assert '- commit: `' in text and 'cores' in text
