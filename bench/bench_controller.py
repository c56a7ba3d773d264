"""Timing of lfd_controller against lfd_sim in ``realtime`` mode (wall-clock 1 kHz physics).

First the machine's own floor, with neither Python nor ROS: ``bench/rt_floor.c`` (a
1 kHz loop on absolute ``clock_nanosleep`` deadlines, compiled with gcc at run time) and
the same loop in plain Python (:mod:`lfd_ros.timing_floor`). A virtual machine
whose vCPUs the host preempts misses cycles here already; no process on it can do
better than this floor.

Then two runs, one after the other, each with the real ``lfd_sim`` process (scene empty,
realtime) and a setpoint publisher at 100 Hz (desired pose = the start pose, constant
stiffness), as lfd_playback would send:

1. ``baseline``: a minimal responder process (EventsExecutor) that answers every
   /joint_states with the gravity torque of the shared Pinocchio model (no control law):
   the floor that ROS transport + Python + the model cost on this machine right now.
2. ``lfd_controller``: the real node with config/controller.yaml; its own statistics
   (written at exit through the ``stats_file`` parameter).

Printed for each: command period mean, p99 jitter |period - 1 ms|, missed cycles
(periods > 1.5 ms), and for the controller the per-tick compute time (p50, p99: message
in -> torque published), plus the ratio controller / baseline. Also the simulation's own
counters (stale-command holds). Targets (issue 4): mean 1.000 ms, p99 jitter < 0.3 ms,
< 0.5 % missed. Prints, does not assert.

    python bench/bench_controller.py [--seconds 60] [--baseline-seconds 20]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from lfd_ros.launch import ProcessGroup, wait_until

RESPONDER = r'''
import json, sys, time
import numpy as np
import rclpy
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from lfd_ros import qos
from lfd_ros.robot_model import JOINT_NAMES, RobotModel
seconds, out = float(sys.argv[1]), sys.argv[2]
rclpy.init()
node = rclpy.create_node('gravity_responder')
model = RobotModel('none')
pub = node.create_publisher(Float64MultiArray, 'franka/effort_command', qos.COMMAND)
cmd = Float64MultiArray(data=[0.0] * 7)
stamps, compute = [], []
idx = None
def on_state(msg):
    global idx
    t0 = time.perf_counter()
    if idx is None:
        idx = np.array([list(msg.name).index(j) for j in JOINT_NAMES])
    q = np.asarray(msg.position)[idx]
    dq = np.asarray(msg.velocity)[idx]
    model.update(q, dq)
    cmd.data = model.gravity
    pub.publish(cmd)
    t1 = time.perf_counter()
    stamps.append(t1)
    compute.append(t1 - t0)
node.create_subscription(JointState, 'joint_states', on_state, qos.STATE)
ex = EventsExecutor()
ex.add_node(node)
t_end = None
while rclpy.ok():
    ex.spin_once(timeout_sec=0.05)
    if stamps and t_end is None:
        t_end = stamps[0] + seconds
    if t_end is not None and time.perf_counter() > t_end:
        break
p = np.diff(stamps)
c = np.asarray(compute)
json.dump({'ticks': len(stamps), 'period_mean_ms': 1e3 * p.mean(),
           'period_p99_jitter_ms': 1e3 * np.percentile(np.abs(p - 1e-3), 99),
           'period_max_ms': 1e3 * p.max(), 'missed': int(np.sum(p > 1.5e-3)),
           'missed_fraction': float(np.mean(p > 1.5e-3)),
           'compute_p50_ms': 1e3 * np.percentile(c, 50),
           'compute_p99_ms': 1e3 * np.percentile(c, 99)}, open(out, 'w'))
node.destroy_node()
rclpy.try_shutdown()
'''

SETPOINTS = r'''
import sys, time
import rclpy
from rclpy.experimental import EventsExecutor
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import Float64MultiArray, String
from lfd_ros import qos
rclpy.init()
node = rclpy.create_node('bench_setpoints')
def on_sim_stats(m):           # the sim's own step rate, kept for the report
    with open(sys.argv[1], 'w') as f:
        f.write(m.data)
node.create_subscription(String, 'sim/stats', on_sim_stats, qos.LATCHED)
pub_pose = node.create_publisher(PoseStamped, 'lfd/desired_pose', qos.SETPOINT)
pub_k = node.create_publisher(Float64MultiArray, 'lfd/stiffness', qos.SETPOINT)
start = []
node.create_subscription(PoseStamped, 'franka/ee_pose',
                         lambda m: start.append(m) if not start else None, qos.STATE)
ex = EventsExecutor()
ex.add_node(node)
while rclpy.ok() and not start:
    ex.spin_once(timeout_sec=0.05)
msg = start[0]
k = Float64MultiArray(data=[400.0, 400.0, 400.0, 12.0, 12.0, 12.0])
t_next = time.monotonic()
while rclpy.ok():
    t_next += 0.01
    msg.header.stamp = node.get_clock().now().to_msg()
    pub_pose.publish(msg)
    pub_k.publish(k)
    ex.spin_once(timeout_sec=max(t_next - time.monotonic(), 0.0))
'''


def run_floor(seconds, tmp):
    """{'C': stats or None, 'Python': stats}: the 1 kHz floor of this machine."""
    out = {}
    exe = os.path.join(tmp, 'rt_floor')
    src = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'rt_floor.c')
    try:
        subprocess.run(['gcc', '-O2', '-o', exe, src, '-lm'], check=True,
                       capture_output=True, timeout=60)
        r = subprocess.run([exe, str(seconds)], check=True, capture_output=True, text=True,
                           timeout=seconds + 30)
        out['C'] = json.loads(r.stdout)
    except (OSError, subprocess.SubprocessError, ValueError) as exc:
        print(f'  (C floor not measured: {exc})')
        out['C'] = None
    r = subprocess.run([sys.executable, '-m', 'lfd_ros.timing_floor', str(seconds)], check=True,
                       capture_output=True, text=True, timeout=seconds + 30)
    out['Python'] = json.loads(r.stdout)
    return out


def _fmt_floor(name, s):
    return (f'{name:16s} period mean {s["period_mean_ms"]:.4f} ms, p99 jitter '
            f'{s["period_p99_jitter_ms"]:.3f} ms, max {s["period_max_ms"]:.2f} ms, missed '
            f'{s["missed"]} ({100 * s["missed_fraction"]:.2f} %) ({s["ticks"]} ticks)')


def _fmt(name, s):
    return (f'{name:16s} period mean {s["period_mean_ms"]:.4f} ms, p99 jitter '
            f'{s["period_p99_jitter_ms"]:.3f} ms, max {s["period_max_ms"]:.2f} ms, missed '
            f'{s["missed"]} ({100 * s["missed_fraction"]:.2f} %), compute p50 '
            f'{s["compute_p50_ms"]:.3f} ms, p99 {s["compute_p99_ms"]:.3f} ms '
            f'({s["ticks"]} ticks)')


def _read_json(path):
    try:
        with open(path, encoding='utf-8') as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


def run_baseline(seconds, tmp):
    out = os.path.join(tmp, 'baseline.json')
    sim_out = os.path.join(tmp, 'sim_baseline.json')
    with ProcessGroup() as g:
        g.start('lfd_sim', params={'mode': 'realtime', 'scene': 'empty'})
        sp = subprocess.Popen([sys.executable, '-c', SETPOINTS, sim_out], env=g.env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            subprocess.run([sys.executable, '-c', RESPONDER, str(seconds), out], env=g.env,
                           timeout=seconds + 120, check=True)
        finally:
            sp.terminate()
            sp.wait(5)
    with open(out, encoding='utf-8') as f:
        return json.load(f), _read_json(sim_out)


def run_controller(seconds, tmp):
    out = os.path.join(tmp, 'controller.json')
    sim_out = os.path.join(tmp, 'sim_controller.json')
    with ProcessGroup() as g:
        sim = g.start('lfd_sim', params={'mode': 'realtime', 'scene': 'empty'})
        sp = subprocess.Popen([sys.executable, '-c', SETPOINTS, sim_out], env=g.env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            ctl = g.start('lfd_controller', params={'stats_file': out, 'stats_period': 10.0,
                                                    'stats_capacity': 2_000_000})
            # wait for the loop to run, then measure `seconds` of it
            if not wait_until(lambda: 'first joint state' in ctl.log_text(), 60.0):
                raise RuntimeError('lfd_controller did not start:\n' + ctl.log_text())
            time.sleep(seconds)
            ctl.stop()
        finally:
            sp.terminate()
            sp.wait(5)
        log = sim.log_text()
    with open(out, encoding='utf-8') as f:
        return json.load(f), log, _read_json(sim_out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=60.0, help='controller run [s]')
    ap.add_argument('--baseline-seconds', type=float, default=20.0, help='baseline run [s]')
    args = ap.parse_args(argv)
    tmp = tempfile.mkdtemp(prefix='bench_controller_')
    try:
        load = os.getloadavg()
    except OSError:
        load = (float('nan'),) * 3
    print(f'machine: {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} '
          f'{load[2]:.2f}')
    floor = run_floor(args.baseline_seconds, tmp)
    for name, st in floor.items():
        if st:
            print(_fmt_floor(f'floor ({name})', st))
    base, sim_base = run_baseline(args.baseline_seconds, tmp)
    print(_fmt('baseline', base))
    ctl, sim_log, sim_ctl = run_controller(args.seconds, tmp)
    print(_fmt('lfd_controller', ctl))
    for name, st in (('baseline', sim_base), ('lfd_controller', sim_ctl)):
        if st:
            print(f'  lfd_sim during {name}: step rate {st.get("step_rate_hz")} Hz (last '
                  f'stats period), realtime factor {st.get("realtime_factor")}, '
                  f'{st.get("steps")} steps')
    for key in ('period_mean_ms', 'period_p99_jitter_ms', 'missed_fraction', 'compute_p50_ms',
                'compute_p99_ms'):
        b = base[key]
        ratio = ctl[key] / b if b else float('inf')
        print(f'  ratio controller / baseline, {key}: {ratio:.2f}')
    stale = [ln for ln in sim_log.splitlines() if 'stale' in ln.lower() or 'hold' in ln.lower()]
    print(f'lfd_sim lines about stale commands / hold during the controller run: {len(stale)}')
    for ln in stale[-3:]:
        print('   ', ln[:200])
    ok = (abs(ctl['period_mean_ms'] - 1.0) < 0.01, ctl['period_p99_jitter_ms'] < 0.3,
          ctl['missed_fraction'] < 0.005)
    print('targets (mean 1.000 ms, p99 jitter < 0.3 ms, < 0.5 % missed): '
          + ', '.join('met' if o else 'NOT met' for o in ok))
    print('controller counters:', {k: ctl[k] for k in ('saturated_ticks', 'nonfinite_ticks',
                                                       'watchdog_trips', 'rejected_pose')})
    ref = floor.get('C') or floor['Python']
    print(f'  ratio controller / floor ({"C" if floor.get("C") else "Python"}), missed_fraction: '
          f'{ctl["missed_fraction"] / max(ref["missed_fraction"], 1e-9):.2f}, '
          f'period_p99_jitter_ms: {ctl["period_p99_jitter_ms"] / ref["period_p99_jitter_ms"]:.2f}')
    if ref['missed_fraction'] >= 0.005 or ref['period_p99_jitter_ms'] >= 0.3:
        print('the machine itself misses the targets (its floor above): they cannot be met '
              'here by any process (they need a real-time kernel and a core of its own)')


if __name__ == '__main__':
    main()
