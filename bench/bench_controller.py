"""Timing of lfd_controller against lfd_sim in ``realtime`` mode (wall-clock 1 kHz physics).

Everything is measured in one run, side by side, because this machine's own timing
drifts from minute to minute:

1. the machine's floor, with neither Python nor ROS: ``bench/rt_floor.c`` (a 1 kHz loop
   on absolute ``clock_nanosleep`` deadlines, compiled with gcc at run time), with
   normal scheduling and with the real-time settings (SCHED_FIFO, the pair's CPU) --
   before and after the node runs;
2. ``baseline``: a minimal responder process (EventsExecutor) that answers every
   /joint_states with the gravity torque of the shared Pinocchio model (no control law),
   normal scheduling: what ROS transport + Python + the model cost;
3. ``settings off``: lfd_sim + lfd_controller with ``thread_priority: 0``,
   ``lock_memory: false``;
4. ``settings on``: ``thread_priority`` 50 (controller) / 49 (lfd_sim), ``lock_memory:
   true``, best-effort commands (``command_reliability``) and both loops on one core
   (``cpu_affinity``: the last CPU), every other
   process on the others (:func:`lfd_ros.ros.realtime.cpu_layout`) -- what lfd-experiment's
   realtime check does; ``on, sim spins``: the same with lfd_sim's loop spinning to its
   deadlines at normal priority (``busy_wait``); ``on, own cores``: a core each; all of
   these with the Python tick (``tick_backend: python``);
5. the C tick thread (``tick_backend: c``, lfd_ros/ros/_rtcontroller.c): settings off,
   settings on (the pair on one core), a core each.

Each node run has a setpoint publisher at 100 Hz (desired pose = the start pose,
constant stiffness), as lfd_playback would send. Printed for each: command period mean,
p99 jitter |period - 1 ms|, longest period, missed cycles (periods > 1.5 ms), the
per-tick compute in the node (message in -> torque published: p50, p99), the
stale-command holds of lfd_sim, what the OS granted and each node's memory (RSS, what is
pinned in RAM -- smaps' Locked -- and VmLck, the size of its locked mappings). Then the
issue's targets, each against the floor of the same run (the pinned memory against the
RSS of the run with the lock off). Prints, does not assert.

    python bench/bench_controller.py [--seconds 60] [--baseline-seconds 20]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from lfd_ros.experiment.processes import ProcessGroup, wait_until
from lfd_ros.ros.realtime import memory_use, cpu_layout

RESPONDER = r'''
import json, sys, time
import numpy as np
import rclpy
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from lfd_ros.ros import qos
from lfd_ros.core.robot_model import JOINT_NAMES, RobotModel
from lfd_ros.core.timing import TickStats
seconds, out = float(sys.argv[1]), sys.argv[2]
rclpy.init()
node = rclpy.create_node('gravity_responder')
model = RobotModel('none')
pub = node.create_publisher(Float64MultiArray, 'franka/effort_command', qos.COMMAND)
cmd = Float64MultiArray(data=[0.0] * 7)
stats = TickStats(int(seconds * 2000) + 1000, 1e-3)
t_first = []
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
    stats.add(t1 - t0, t1)
    if not t_first:
        t_first.append(t1)
node.create_subscription(JointState, 'joint_states', on_state, qos.STATE)
ex = EventsExecutor()
ex.add_node(node)
t_end = None
while rclpy.ok():
    ex.spin_once(timeout_sec=0.05)
    if t_first and t_end is None:
        t_end = t_first[0] + seconds
    if t_end is not None and time.perf_counter() > t_end:
        break
json.dump(stats.summary(), open(out, 'w'))
node.destroy_node()
rclpy.try_shutdown()
'''

SETPOINTS = r'''
import sys, time
import rclpy
from rclpy.experimental import EventsExecutor
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import Float64MultiArray, String
from lfd_ros.ros import qos
rclpy.init()
node = rclpy.create_node('bench_setpoints')
def on_sim_stats(m):           # the sim's own step rate, kept for the report
    with open(sys.argv[1], 'w') as f:
        f.write(m.data)
node.create_subscription(String, 'sim/stats', on_sim_stats, qos.LATCHED)
pub_pose = node.create_publisher(PoseStamped, 'lfd/desired_pose', qos.SETPOINT)
pub_k = node.create_publisher(Float64MultiArray, 'lfd/stiffness', qos.SETPOINT)
start = []
sub = node.create_subscription(PoseStamped, 'franka/ee_pose',
                               lambda m: start.append(m) if not start else None, qos.STATE)
ex = EventsExecutor()
ex.add_node(node)
while rclpy.ok() and not start:
    ex.spin_once(timeout_sec=0.05)
node.destroy_subscription(sub)   # the start pose is all it needs: the sim stops sending it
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


def _c_floor(seconds, tmp, cpus=None, priority=0):
    """Statistics of bench/rt_floor.c (None if it cannot be built)."""
    exe = os.path.join(tmp, 'rt_floor')
    src = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'rt_floor.c')
    try:
        if not os.path.exists(exe):
            subprocess.run(['gcc', '-O2', '-o', exe, src, '-lm'], check=True,
                           capture_output=True, timeout=60)
        cmd = [exe, str(seconds)]
        if priority:
            cmd = ['chrt', '-f', str(priority)] + cmd
        if cpus:
            cmd = ['taskset', '-c', ','.join(map(str, cpus))] + cmd
        r = subprocess.run(cmd, check=True, capture_output=True, text=True,
                           timeout=seconds + 30)
        return json.loads(r.stdout)
    except (OSError, subprocess.SubprocessError, ValueError) as exc:
        print(f'  (C floor not measured: {exc})')
        return None


def _merge(a, b):
    """Pool two floor measurements of equal length (the worse of the extremes)."""
    if not a or not b:
        return a or b
    out = dict(a)
    for k in ('period_mean_ms', 'period_p99_jitter_ms', 'missed_fraction'):
        out[k] = 0.5 * (a[k] + b[k])
    out['period_max_ms'] = max(a['period_max_ms'], b['period_max_ms'])
    out['missed'] = a['missed'] + b['missed']
    out['ticks'] = a['ticks'] + b['ticks']
    return out


def _fmt(name, s):
    txt = (f'{name:24s} period mean {s["period_mean_ms"]:.4f} ms, p99 jitter '
           f'{s["period_p99_jitter_ms"]:.3f} ms, max {s["period_max_ms"]:.2f} ms, missed '
           f'{s["missed"]} ({100 * s["missed_fraction"]:.2f} %)')
    if 'compute_p50_ms' in s:
        txt += (f', compute p50 {1e3 * s["compute_p50_ms"]:.0f} us, p99 '
                f'{1e3 * s["compute_p99_ms"]:.0f} us')
    return txt + f' ({s["ticks"]} ticks)'


def _read_json(path):
    try:
        with open(path, encoding='utf-8') as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


def _setpoints(g, sim_out, cpus):
    pre = (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
    return subprocess.Popen([sys.executable, '-c', SETPOINTS, sim_out], env=g.env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            preexec_fn=pre)


def run_baseline(seconds, tmp):
    out = os.path.join(tmp, 'baseline.json')
    sim_out = os.path.join(tmp, 'sim_baseline.json')
    off = {'thread_priority': 0, 'lock_memory': False}
    with ProcessGroup() as g:
        g.start('lfd_sim', params=dict(off, mode='realtime', scene='empty'))
        sp = _setpoints(g, sim_out, None)
        try:
            subprocess.run([sys.executable, '-c', RESPONDER, str(seconds), out], env=g.env,
                           timeout=seconds + 120, check=True)
        finally:
            sp.terminate()
            sp.wait(5)
    with open(out, encoding='utf-8') as f:
        return json.load(f), _read_json(sim_out)


def run_controller(seconds, tmp, name, rt, also=None):
    """One lfd_sim + lfd_controller run; ``rt``: dict of the real-time parameters, the
    CPUs of the other processes (``others``) and optionally the sim's own CPUs;
    ``also(group, others)``: start more processes beside them (bench_view.py)."""
    out = os.path.join(tmp, f'controller_{name}.json')
    sim_out = os.path.join(tmp, f'sim_{name}.json')
    rt = dict(rt)
    others = rt.pop('others', None)
    ctl_only = rt.pop('controller', {})
    sim_rt = dict(rt, **rt.pop('sim', {}))
    with ProcessGroup() as g:
        sim = g.start('lfd_sim', params=dict(sim_rt, mode='realtime', scene='empty'),
                      cpus=others)
        if also is not None:
            also(g, others)
        sp = _setpoints(g, sim_out, others)
        try:
            ctl = g.start('lfd_controller', params=dict(rt, **ctl_only, stats_file=out,
                                                        stats_period=10.0,
                                                        stats_capacity=2_000_000),
                          cpus=others)
            # wait for the loop to run, then measure `seconds` of it
            if not wait_until(lambda: 'first joint state' in ctl.log_text(), 60.0):
                raise RuntimeError('lfd_controller did not start:\n' + ctl.log_text())
            stale0 = _read_json(sim_out).get('stale_events', 0)
            time.sleep(seconds)
            stale = _read_json(sim_out).get('stale_events', 0) - stale0   # before the stop
            memory = {'controller': memory_use(ctl.pid), 'sim': memory_use(sim.pid)}
            ctl.stop()
        finally:
            sp.terminate()
            sp.wait(5)
        log = sim.log_text()
    stats = _read_json(out)
    if stats:
        stats['memory'] = memory      # {node: lfd_ros.ros.realtime.memory_use()}
    return stats, stale, _read_json(sim_out), log


def _grant(d):
    rt = (d or {}).get('realtime') or {}
    if not rt:
        return 'not reported'
    cpus = ','.join(map(str, rt.get('cpus', []))) or 'any'
    return (f"{rt.get('policy')} {rt.get('priority')}, CPUs {cpus}, memory "
            f"{'locked' if rt.get('memory_locked') else 'not locked'}, "
            f"{rt.get('rx_threads')} rx threads, {rt.get('refused')} refused")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=60.0, help='each controller run [s]')
    ap.add_argument('--baseline-seconds', type=float, default=20.0,
                    help='baseline responder and each floor measurement [s]')
    args = ap.parse_args(argv)
    tmp = tempfile.mkdtemp(prefix='bench_controller_')
    shared, split = cpu_layout('shared'), cpu_layout('split')
    loop_cpus, other_cpus = shared['controller'], shared['others']
    print(f'machine: {os.cpu_count()} cores, load average '
          + ' '.join(f'{v:.2f}' for v in os.getloadavg())
          + f'; shared layout: pair on CPU {list(loop_cpus) or "any"}, others on '
          f'{list(other_cpus or ()) or "any"}; split: lfd_sim on {list(split["sim"])}, '
          f'lfd_controller on {list(split["controller"])}')
    fs = args.baseline_seconds / 2
    floor_off = [_c_floor(fs, tmp)]
    floor_on = [_c_floor(fs, tmp, loop_cpus, 50)]
    base, _ = run_baseline(args.baseline_seconds, tmp)
    runs = {}
    # best-effort commands: the realtime sim takes the newest one anyway (a cheaper write)
    py = {'tick_backend': 'python'}
    on = {'thread_priority': 50, 'lock_memory': True, 'cpu_affinity': list(loop_cpus),
          'others': other_cpus,
          'controller': {'command_reliability': 'best_effort', 'tick_backend': 'python'}}
    c_on = dict(on, controller={'command_reliability': 'best_effort', 'tick_backend': 'c'})
    for name, rt in (('settings off', {'thread_priority': 0, 'lock_memory': False,
                                       'controller': py}),
                     # the pair on one core, the sim one priority level below the controller
                     # (lfd-experiment's realtime check)
                     ('settings on', dict(on, sim={'thread_priority': 49})),
                     # the same, the sim's loop spinning to its deadlines at normal
                     # scheduling (the controller preempts it)
                     ('on, sim spins', dict(on, sim={'thread_priority': 0,
                                                     'busy_wait': True})),
                     ('on, own cores', dict(on, others=None,
                                            cpu_affinity=list(split['controller']),
                                            sim={'cpu_affinity': list(split['sim'])})),
                     # the C tick thread (tick_backend c), the same layouts
                     ('C, settings off', {'thread_priority': 0, 'lock_memory': False,
                                          'controller': {'tick_backend': 'c'}}),
                     ('C, settings on', dict(c_on, sim={'thread_priority': 49})),
                     ('C, own cores', dict(c_on, others=None,
                                           cpu_affinity=list(split['controller']),
                                           sim={'cpu_affinity': list(split['sim'])}))):
        runs[name] = run_controller(args.seconds, tmp, name.replace(' ', '_'), rt)
    floor_off.append(_c_floor(fs, tmp))
    floor_on.append(_c_floor(fs, tmp, loop_cpus, 50))
    f_off, f_on = _merge(*floor_off), _merge(*floor_on)
    for name, st in (('floor C, normal', f_off), ('floor C, FIFO 50 pinned', f_on)):
        if st:
            print(_fmt(name, st))
    print(_fmt('baseline responder', base))
    for name, (ctl, stale, sim_st, _) in runs.items():
        if not ctl:
            print(f'{name}: no controller statistics')
            continue
        print(_fmt(f'lfd_controller, {name}', ctl))
        print(f'{"":24s} stale-command holds in lfd_sim: {stale}; granted: controller '
              f'{_grant(ctl)}; lfd_sim {_grant(sim_st)}; law backend {ctl.get("law_backend")}'
              f', tick {ctl.get("tick_backend")}')
        print(f'{"":24s} memory [MB] ' + '; '.join(
            f'{node}: RSS {m.get("rss", 0) / 2**20:.0f}, pinned (Locked) '
            f'{m.get("locked", 0) / 2**20:.0f}, VmLck {m.get("vm_locked", 0) / 2**20:.0f}'
            for node, m in ctl.get('memory', {}).items()))
    floor = f_on or f_off
    for which in ('settings on', 'C, settings on', 'C, own cores'):
        _targets(which, runs, floor)


def _targets(which, runs, floor):
    """The issue's targets for run ``which``, against the floor of the same bench."""
    ctl = runs[which][0]
    if not (ctl and floor):
        return
    checks = [
        ('missed <= max(0.5 %, 2x floor)', ctl['missed_fraction'],
         max(0.005, 2 * floor['missed_fraction'])),
        ('p99 jitter <= max(0.3 ms, 1.5x floor)', ctl['period_p99_jitter_ms'],
         max(0.3, 1.5 * floor['period_p99_jitter_ms'])),
        ('|mean period - 1 ms| <= 0.005 ms', abs(ctl['period_mean_ms'] - 1.0), 0.005),
        ('longest period < 5 ms', ctl['period_max_ms'], 5.0),
        ('stale-command holds == 0', runs[which][1], 0),
        ('compute p50 <= 50 us', 1e3 * ctl['compute_p50_ms'], 50.0),
        ('compute p99 <= 150 us', 1e3 * ctl['compute_p99_ms'], 150.0),
    ]
    off = (runs['C, settings off' if which.startswith('C') else 'settings off'][0]
           or {}).get('memory', {})
    for node, m in ctl.get('memory', {}).items():
        if node in off and off[node].get('rss'):
            checks.append((f'{node} pinned <= 1.3x its RSS with the lock off',
                           m.get('locked', 0) / 2**20, 1.3 * off[node]['rss'] / 2**20))
    print(f'targets ({which}, against the floor of this run, FIFO pinned):')
    for what, value, limit in checks:
        ok = value <= limit
        print(f'  {"met    " if ok else "NOT met"} {what}: {value:.4g} (limit {limit:.4g})')


if __name__ == '__main__':
    main()
