"""Topic level: lfd-check-robot against the real lfd_sim (raw F/T stream, the arm held at
rest) and lfd_robot_adapter: all green when set up right; each fault named. The rates are
the streams' own (from their stamps), so the default --min-rate holds on a busy machine;
the lost-message threshold is relaxed: sim, adapter, the check (four 1 kHz streams in
Python) and the test share two cores here."""
import math
import os
import re
import sys

import numpy as np
import pytest

from lfd_ros.core.ft.calibration import CalibrationResult, write_calibration
from lfd_ros.core.ft.compensation import ToolPayload
from lfd_ros.experiment.processes import NodeProcess, ProcessGroup, pick_domain_id, wait_until

OFFSET = [0.8, -0.5, 1.5, 0.02, -0.015, 0.01]


@pytest.fixture(scope='module')
def robot(tmp_path_factory):
    cal = tmp_path_factory.mktemp('cal') / 'can.yaml'
    can = ToolPayload.from_tool('watering_can')
    write_calibration(cal, CalibrationResult(can.mass, can.com, np.array(OFFSET), 0.0, 0.0,
                                             1.0, 1.0, 8, 'tool'))
    with ProcessGroup(domain_id=pick_domain_id(os.getpid() + 91)) as group:
        sim = group.start('lfd_sim', params={
            'scene': 'watering', 'ft_output': 'raw', 'ft_raw_offset': OFFSET,
            'ee_pose_rate': 0.0, 'thread_priority': 0, 'lock_memory': False})
        assert wait_until(lambda: 'realtime loop:' in sim.log_text(), 60.0), sim.log_text()
        yield group, str(cal)


def check(robot, name, **adapter_params):
    """Start an adapter with these parameters, run lfd-check-robot, stop the adapter."""
    group, cal = robot
    params = {'tool': 'watering_can', 'joint_states_topic': 'joint_states',
              'calibration_file': cal, 'sensor_frame_id': 'ft_sensor0', 'stats_period': 0.5}
    params.update(adapter_params)
    adapter = group.start('lfd_robot_adapter', params=params, log_name=f'adapter_{name}')
    try:
        assert wait_until(lambda: 'lfd_robot_adapter: tool=' in adapter.log_text(), 60.0), \
            adapter.log_text()
        # the default --min-rate (500 Hz): rates come from the stamps, which a check that
        # cannot keep up on a loaded machine does not change
        cli = NodeProcess(f'check_{name}', [sys.executable, '-m', 'lfd_ros.cli.check_robot',
                                            '--duration', '2', '--max-unpaired', '0.5'],
                          group.env, group.log_dir)
        group.procs.append(cli)
        assert wait_until(lambda: not cli.alive(), 60.0), cli.log_text()
        out = cli.log_text()
        print(out)
        return cli.popen.returncode, out
    finally:
        adapter.stop()
        group.procs.remove(adapter)


def test_all_green_when_set_up_right(robot):
    code, out = check(robot, 'ok')
    assert code == 0 and 'all green' in out, out
    assert 'FAIL' not in out
    # the sim steps 1 ms of simulated time per step: every stream, the adapter's outputs
    # too, is 1000 Hz by its stamps, whatever this check received
    rates = [float(r) for r in re.findall(r'(\d+) Hz by its stamps', out)]
    assert len(rates) == 4 and all(abs(r - 1000.0) <= 1.0 for r in rates), out
    assert '[  OK] TCP pose vs forward kinematics' in out
    assert '[  OK] at rest the compensated wrench' in out


def test_the_ft_stream_stopped_is_named(robot):
    code, out = check(robot, 'no_ft', raw_wrench_topic='bota_driver_node/wrench')
    assert code == 1
    assert '[FAIL] raw F/T readings: nothing on /bota_driver_node/wrench' in out
    assert '[FAIL] compensated wrench (adapter): nothing on /ft_sensor/wrench' in out


def test_a_wrong_sensor_frame_is_named(robot):
    # mounted 90 deg about x in truth: the adapter thinks it is not
    code, out = check(robot, 'mounting', sensor_mounting=[0.0, 0.0, 0.0, math.sin(math.pi / 4),
                                                           0.0, 0.0, math.cos(math.pi / 4)])
    assert code == 1 and '[FAIL] at rest the compensated wrench reads' in out
    assert 'sensor_mounting' in out
    code, out = check(robot, 'frame_id', sensor_frame_id='bota_driver_node_wrench')
    assert code == 1
    assert "[FAIL] sensor frame: the readings are in ['ft_sensor0']" in out


def test_a_missing_tool_calibration_is_named(robot):
    code, out = check(robot, 'no_cal', calibration_file='')
    assert code == 1 and '[FAIL] tool calibration: none loaded' in out


def test_the_stamp_rate_is_the_publishers_whatever_the_reader_dropped():
    from lfd_ros.cli.check_robot import stamp_rate
    rng = np.random.default_rng(0)
    t = np.arange(0, 2_000_000_000, 1_000_000)                 # 1 kHz for 2 s [ns]
    kept = t[rng.random(len(t)) > 0.6]                         # a reader that lost 60 %
    assert stamp_rate(kept) == pytest.approx(1000.0, rel=1e-9)
    jittered = np.arange(0, 2e9, 2e6) + rng.uniform(-3e5, 3e5, 1000)   # 500 Hz +- 0.3 ms
    assert stamp_rate(jittered.astype(np.int64)) == pytest.approx(500.0, rel=0.01)
    assert stamp_rate([5, 5, 5]) == 0.0 and stamp_rate([]) == 0.0
