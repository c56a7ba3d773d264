"""Topic level: lfd-check-robot against the real lfd_sim (raw F/T stream, the arm held at
rest) and lfd_robot_adapter: all green when set up right; each fault named. The rate and
lost-message thresholds are relaxed: sim, adapter, the check (four 1 kHz streams in
Python) and the test share two cores here."""
import math
import os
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
        # --min-rate low: the streams' rates a loaded machine delivers are not the matter
        # here (the checks' verdicts are); the 1 kHz of the sim itself is bench_sim.py's
        cli = NodeProcess(f'check_{name}', [sys.executable, '-m', 'lfd_ros.cli.check_robot',
                                            '--duration', '2', '--min-rate', '10',
                                            '--max-unpaired', '0.5'],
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
