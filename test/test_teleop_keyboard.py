"""lfd_teleop_keyboard in a terminal (tmux), driven by send-keys as a person types: a
recorded demonstration along +y, discarded again, with the status line following."""
import json
import os
import sys
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from lfd_ros.experiment.processes import wait_until
from lfd_ros.io.bags import read_demonstration
from lfd_ros.ros import qos
from lfd_ros.ros.conversions import pose_from_msg
from desktop import Tmux, missing
from rclpy_harness import ros_session

pytestmark = pytest.mark.skipif(bool(missing('tmux')), reason='needs tmux '
                                '(scripts/ci_system_deps.sh installs it)')


def test_keys_record_a_demonstration_and_discard_it(tmp_path):
    exe = os.path.join(os.path.dirname(sys.executable), 'lfd_teleop_keyboard')
    with ros_session() as (group, h, _):
        poses, states, teleop = [], [], []
        h.node.create_subscription(PoseStamped, '/franka/ee_pose',
                                   lambda m: poses.append(pose_from_msg(m)[0]),
                                   QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        h.node.create_subscription(String, '/recorder/state',
                                   lambda m: states.append(json.loads(m.data)), qos.LATCHED)
        h.node.create_subscription(String, '/teleop/state',
                                   lambda m: teleop.append(json.loads(m.data)), qos.LATCHED)
        group.start('lfd_sim', params={'scene': 'empty', 'mode': 'lockstep',
                                       'teach_mode': True, 'lockstep_timeout': 0.05})
        group.start('lfd_teleop')
        group.start('lfd_recorder', params={'demo_dir': str(tmp_path), 'task': 'teach'})
        assert wait_until(lambda: poses and states, 60.0)
        tmux = Tmux(group.env, f'{exe} --linear 0.05')
        try:
            assert wait_until(lambda: 'kept 0' in tmux.screen(), 60.0), tmux.screen()
            # the keyboard's twist publisher is new: tap until lfd_teleop has heard one (a
            # loaded machine took seconds to match them once, and the held key moved
            # nothing), then let the hand go and the arm come to rest
            assert wait_until(lambda: tmux.keys('a') or (teleop and teleop[-1]['twists']),
                              30.0, 0.2), teleop[-1:]
            assert wait_until(lambda: not teleop[-1]['engaged'], 20.0), teleop[-1:]
            time.sleep(0.5)
            p0 = poses[-1].copy()
            tmux.keys('r')
            assert wait_until(lambda: states[-1]['state'] == 'recording', 20.0), states[-1:]
            t_keys = time.monotonic()
            for _ in range(30):            # hold 'a' (+y): a terminal's key repeat
                tmux.keys('a')
                time.sleep(0.05)
            t_keys = time.monotonic() - t_keys
            time.sleep(1.5)                # let go (the deadman), then stop
            tmux.keys('r')
            assert wait_until(lambda: states[-1]['state'] == 'idle', 20.0), states[-1:]
            assert states[-1]['kept'] == 1
            bag = states[-1]['last_bag']
            assert os.path.isfile(os.path.join(bag, 'metadata.yaml'))
            d = poses[-1] - p0
            print(f'\nmoved {d * 1e3} mm in {t_keys:.2f} s of keys; screen:\n{tmux.screen()}')
            # 0.05 m/s along +y while the key was held (its repeats, plus the keyboard's
            # 0.6 s hold and the twist's 0.1 s); a sim slower than the wall clock under
            # load follows it less far (tested exactly in test_teleop_topics.py)
            assert 0.02 < d[1] <= 1.05 * 0.05 * (t_keys + 0.6 + 0.1)
            assert np.hypot(d[0], d[2]) < 0.005
            demo = read_demonstration(bag)
            assert np.ptp(demo.position[:, 1]) == pytest.approx(d[1], abs=0.005)
            # >= 95 % of the 100 Hz samples of its duration
            assert len(demo) >= 0.95 * demo.t[-1] * 100.0
            assert wait_until(lambda: 'kept 1' in tmux.screen(), 10.0), tmux.screen()
            tmux.keys('x')
            assert wait_until(lambda: states[-1]['kept'] == 0, 20.0), states[-1:]
            assert not os.path.exists(bag)
            assert wait_until(lambda: 'discarded' in tmux.screen(), 10.0), tmux.screen()
            tmux.keys('Q')
        finally:
            tmux.close()
