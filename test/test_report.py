"""lfd-experiment report text on constructed metrics: the sentences say what the numbers are."""
from types import SimpleNamespace

import numpy as np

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
