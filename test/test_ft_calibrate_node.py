"""Topic level: lfd-ft-calibrate against the real lfd_sim publishing the raw, Bota-like F/T
stream (the watering can, 0.98 kg, with noise and an offset), the arm moved through 8
orientations by IK and held still by the sim's own hold."""
import os
import re
import sys

import numpy as np
import pytest

from lfd_ros.core.ft.calibration import read_calibration
from lfd_ros.tasks import HOME_Q
from lfd_ros.experiment.ft_calibration import run_calibration
from lfd_ros.experiment.processes import NodeProcess, ProcessGroup, pick_domain_id, wait_until
from rclpy_harness import RosHarness

OFFSET = [0.8, -0.5, 1.5, 0.02, -0.015, 0.01]


def calibrate_cmd(tmp_path, *extra):
    return [sys.executable, '-m', 'lfd_ros.cli.ft_calibrate', '--tool', 'watering_can',
            '--joint-states-topic', 'joint_states', '--still-time', '0.5',
            '--output', str(tmp_path / 'can.yaml'), *extra]


def start_cli(group, cmd, name):
    proc = NodeProcess(name, cmd, group.env, group.log_dir)
    group.procs.append(proc)
    return proc


@pytest.fixture(scope='module')
def raw_sim():
    with ProcessGroup(domain_id=pick_domain_id(os.getpid() + 71)) as group:
        sim = group.start('lfd_sim', params={
            'scene': 'watering', 'ft_output': 'raw', 'ft_raw_offset': OFFSET,
            'thread_priority': 0, 'lock_memory': False, 'stats_period': 5.0})
        harness = RosHarness(group.domain_id)
        harness.wait_for_service('/sim/reset', timeout=60.0)
        yield group, sim, harness
        harness.close()


def move_to(harness, q):
    res = harness.set_params('lfd_sim', initial_q=[float(v) for v in q])
    assert all(r.successful for r in res), res
    assert harness.call('/sim/reset').success


def test_calibration_from_eight_held_poses(raw_sim, tmp_path):
    group, sim, harness = raw_sim
    cli = run_calibration(group, lambda q: move_to(harness, q), 'watering_can',
                          HOME_Q['empty'], tmp_path / 'can.yaml')
    assert wait_until(lambda: not cli.alive(), 60.0), cli.log_text()
    out = cli.log_text()
    print(out)
    assert cli.popen.returncode == 0, out
    res = read_calibration(tmp_path / 'can.yaml')
    from lfd_ros.core.ft.compensation import ToolPayload
    truth = ToolPayload.from_tool('watering_can')
    assert truth.mass == pytest.approx(0.98)
    assert res.mass == pytest.approx(truth.mass, rel=0.01)
    assert np.linalg.norm(res.com - truth.com) < 2e-3
    assert np.abs(res.bias[:3] - OFFSET[:3]).max() < 0.05
    assert np.abs(res.bias[3:] - OFFSET[3:]).max() < 0.005
    assert res.n_poses == 8 and res.force_condition < 5 and res.torque_condition < 5
    m = re.search(r'residual RMS ([0-9.]+) N', out)
    assert m and float(m.group(1)) < 0.1


def test_a_degenerate_pose_set_is_refused_by_name(raw_sim, tmp_path):
    """Three poses all alike (--min-angle 0 lets them in): refused, nothing written."""
    group, sim, harness = raw_sim
    move_to(harness, HOME_Q['empty'])
    cli = start_cli(group, calibrate_cmd(tmp_path, '--poses', '3', '--min-angle', '0'),
                    'ft_calibrate_degenerate')
    assert wait_until(lambda: not cli.alive(), 90.0), cli.log_text()
    out = cli.log_text()
    assert cli.popen.returncode == 1, out
    assert 'pose set is degenerate' in out and 'spans only 0 dimension' in out
    assert not (tmp_path / 'can.yaml').exists()
