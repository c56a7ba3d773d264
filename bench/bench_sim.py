"""Speed of the simulation: physics alone, and the lockstep loop across processes.

Prints, each with its ratio to 1 kHz real time:

1. ``sim alone``: ``Simulation.step`` in-process (MuJoCo + F/T sensor), whiteboard scene.
2. ``ping-pong``: a bare cross-process round trip (Float64MultiArray both ways, two
   EventsExecutor processes) — the ceiling any lockstep loop can reach on this machine
   right now (it is measured in the same run, so a loaded machine shows up here too).
3. ``lockstep``: the real ``lfd_sim`` process in ``mode:=lockstep`` (default config)
   driven by a minimal torque-echo node in another process (it answers each
   /joint_states with a zero command; lfd_sim then publishes /clock and joint_states,
   wrench and pose only have no subscriber). Then with an echo that also subscribes to
   the wrench, the pose and /clock, as a controller plus a recorder would. Then the real
   pair, lfd_sim + lfd_controller, with the Python tick and with the C tick thread
   (``tick_backend``), simulated steps per wall second from /clock.
4. ``realtime``: ``lfd_sim`` in ``mode:=realtime`` with joint_states / wrench / pose at
   1000 / 500 / 250 Hz, received by a passive best-effort subscriber in this process:
   messages received per wall second and published per wall second (from the stamps),
   against the rates set (test_sim_node checks only the stamps' grid, not the rates).

Target (issue 3): lockstep >= 2 kHz. Run: ``python bench/bench_sim.py [--seconds 5]``.
"""
import argparse
import os
import subprocess
import sys
import time

import numpy as np

from lfd_ros.experiment.processes import ProcessGroup, wait_until

ECHO = r'''
import sys, time
import rclpy
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from lfd_ros.ros import qos
rclpy.init()
node = rclpy.create_node('torque_echo')
pub = node.create_publisher(Float64MultiArray, 'franka/effort_command', qos.COMMAND)
cmd = Float64MultiArray(data=[0.0] * 7)
stamps = []
def on_state(msg):
    stamps.append(time.monotonic())
    pub.publish(cmd)
node.create_subscription(JointState, 'joint_states', on_state, qos.STATE)
if sys.argv[2] == 'full':   # like a controller + recorder: every state topic and /clock
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from rosgraph_msgs.msg import Clock
    node.create_subscription(WrenchStamped, 'ft_sensor/wrench', lambda m: None, qos.STATE)
    node.create_subscription(PoseStamped, 'franka/ee_pose', lambda m: None, qos.STATE)
    node.create_subscription(Clock, '/clock', lambda m: None, qos.CLOCK)
ex = EventsExecutor()
ex.add_node(node)
seconds, warmup = float(sys.argv[1]), 1.0
t_end = None
while rclpy.ok():
    ex.spin_once(timeout_sec=0.05)
    if stamps and t_end is None:
        t_end = stamps[0] + warmup + seconds
    if t_end is not None and time.monotonic() > t_end:
        break
s = [t for t in stamps if t >= stamps[0] + warmup]
print('RATE', (len(s) - 1) / (s[-1] - s[0]) if len(s) > 1 else 0.0, flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''

PING = r'''
import sys, time
import rclpy
from rclpy.experimental import EventsExecutor
from std_msgs.msg import Float64MultiArray
from lfd_ros.ros import qos
role, seconds = sys.argv[1], float(sys.argv[2])
rclpy.init()
node = rclpy.create_node('ping_' + role)
out_topic, in_topic = ('ping', 'pong') if role == 'ping' else ('pong', 'ping')
pub = node.create_publisher(Float64MultiArray, out_topic, qos.COMMAND)
msg = Float64MultiArray(data=[0.0] * 7)
stamps = []
def on_msg(m):
    stamps.append(time.monotonic())
    pub.publish(msg)
node.create_subscription(Float64MultiArray, in_topic, on_msg, qos.STATE)
ex = EventsExecutor()
ex.add_node(node)
t_start = time.monotonic()
while rclpy.ok() and time.monotonic() - t_start < seconds + 4.0:
    ex.spin_once(timeout_sec=0.05)
    if role == 'ping' and not stamps and pub.get_subscription_count() > 0:
        pub.publish(msg)      # serve until the first pong comes back
        time.sleep(0.01)
    if role == 'ping' and stamps and time.monotonic() - stamps[0] > seconds + 1.0:
        break
if role == 'ping':
    s = [t for t in stamps if t >= stamps[0] + 1.0]
    print('RATE', (len(s) - 1) / (s[-1] - s[0]) if len(s) > 1 else 0.0, flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''


def bench_sim_alone(seconds):
    from sim_bridge.sim.simulation import Simulation
    sim = Simulation('whiteboard')
    tau = np.zeros(7)
    for _ in range(200):
        sim.step(tau)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(500):
            sim.step(tau)
        n += 500
    return n / (time.perf_counter() - t0)


def _python(code, args, env):
    return subprocess.Popen([sys.executable, '-c', code] + [str(a) for a in args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _rate(proc, timeout):
    out, _ = proc.communicate(timeout=timeout)
    for line in out.splitlines():
        if line.startswith('RATE'):
            return float(line.split()[1])
    raise RuntimeError(f'no rate from the benchmark process:\n{out}')


def bench_ping_pong(seconds):
    with ProcessGroup() as group:
        pong = _python(PING, ['pong', seconds], group.env)
        ping = _python(PING, ['ping', seconds], group.env)
        try:
            return _rate(ping, seconds + 60)
        finally:
            for p in (pong, ping):
                p.kill()
                p.wait()


def bench_lockstep(seconds, params, listen='minimal', domain_id=None):
    with ProcessGroup(domain_id=domain_id) as group:
        sim = group.start('lfd_sim', params=dict({'mode': 'lockstep', 'scene': 'whiteboard',
                                                 'stats_period': 10.0}, **params))
        if not wait_until(lambda: 'lfd_sim: scene' in sim.log_text() or not sim.alive(), 60):
            raise RuntimeError('lfd_sim did not start:\n' + sim.log_text())
        echo = _python(ECHO, [seconds, listen], group.env)
        try:
            return _rate(echo, seconds + 60)
        finally:
            echo.kill()
            echo.wait()


CLOCK_RATE = r'''
import sys, time
import rclpy
from rclpy.experimental import EventsExecutor
from rosgraph_msgs.msg import Clock
from lfd_ros.ros import qos
rclpy.init()
node = rclpy.create_node('clock_rate')
seen = []
node.create_subscription(Clock, '/clock', lambda m: seen.append(
    (time.monotonic(), m.clock.sec + 1e-9 * m.clock.nanosec)), qos.CLOCK)
ex = EventsExecutor()
ex.add_node(node)
seconds = float(sys.argv[1])
while not seen or seen[-1][1] < 0.5:          # the pair runs (past its start)
    ex.spin_once(timeout_sec=0.1)
w0, s0 = seen[-1]
while time.monotonic() - w0 < seconds:
    ex.spin_once(timeout_sec=0.1)
w1, s1 = seen[-1]
print('RATE', 1000.0 * (s1 - s0) / (w1 - w0))
'''


def bench_pair(seconds, backend):
    """The real lockstep pair: lfd_sim + lfd_controller (``tick_backend``), simulated
    steps per wall second (from /clock)."""
    with ProcessGroup() as group:
        group.start('lfd_sim', params={'mode': 'lockstep', 'scene': 'empty',
                                       'stats_period': 10.0})
        group.start('lfd_controller', params={'tick_backend': backend, 'thread_priority': 0,
                                              'lock_memory': False, 'stats_period': 10.0})
        probe = _python(CLOCK_RATE, [seconds], group.env)
        try:
            return _rate(probe, seconds + 90)
        finally:
            probe.kill()
            probe.wait()


REALTIME_RATES = {'joint_states': 1000.0, 'ft_sensor/wrench': 500.0, 'franka/ee_pose': 250.0}


def bench_realtime_rates(seconds):
    """{topic: (received per wall s, published per wall s from the stamps)} of a realtime
    lfd_sim, seen by a passive subscriber (the sim holds itself without commands)."""
    import rclpy
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    types = {'joint_states': JointState, 'ft_sensor/wrench': WrenchStamped,
             'franka/ee_pose': PoseStamped}
    with ProcessGroup() as group:
        sim = group.start('lfd_sim', params={
            'mode': 'realtime', 'scene': 'empty', 'stats_period': 10.0,
            'joint_states_rate': 1000.0, 'wrench_rate': 500.0, 'ee_pose_rate': 250.0})
        if not wait_until(lambda: 'lfd_sim: scene' in sim.log_text() or not sim.alive(), 60):
            raise RuntimeError('lfd_sim did not start:\n' + sim.log_text())
        ctx = Context()
        rclpy.init(context=ctx, domain_id=group.domain_id)
        node = rclpy.create_node('bench_realtime_rates', context=ctx)
        ex = EventsExecutor(context=ctx)
        ex.add_node(node)
        seen = {t: [] for t in types}
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, typ in types.items():
            node.create_subscription(typ, topic, lambda m, box=seen[topic]: box.append(
                (time.monotonic(), m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)), deep)
        try:
            end = time.monotonic() + 2.0 + seconds
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
    out = {}
    for topic, msgs in seen.items():
        msgs = [m for m in msgs if m[0] >= msgs[0][0] + 2.0] if msgs else []   # warm-up
        if len(msgs) < 2:
            out[topic] = (0.0, 0.0)
            continue
        wall = msgs[-1][0] - msgs[0][0]
        out[topic] = ((len(msgs) - 1) / wall, (msgs[-1][1] - msgs[0][1]) * REALTIME_RATES[topic]
                      / wall)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=5.0, help='measurement window [s]')
    args = parser.parse_args(argv)
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    load = os.getloadavg()[0]
    print(f'machine: {os.cpu_count()} cores, load average {load:.2f} at start')
    rows = [('sim alone (Simulation.step)', bench_sim_alone(args.seconds)),
            ('ping-pong round trip (baseline)', bench_ping_pong(args.seconds)),
            ('lockstep: lfd_sim + minimal torque echo', bench_lockstep(args.seconds, {})),
            ('lockstep: echo also takes wrench/pose/clock',
             bench_lockstep(args.seconds, {}, listen='full')),
            ('lockstep pair, lfd_controller Python tick', bench_pair(args.seconds, 'python')),
            ('lockstep pair, lfd_controller C tick', bench_pair(args.seconds, 'c'))]
    print(f'{"":44s} {"steps/s":>10s} {"x 1 kHz":>8s} {"/ ping-pong":>11s}')
    ping = rows[1][1]
    for name, rate in rows:
        print(f'{name:44s} {rate:10.0f} {rate / 1000.0:8.2f} {rate / ping:11.2f}')
    print(f'{"realtime lfd_sim, passive subscriber":44s} {"set Hz":>10s} {"received":>8s} '
          f'{"published":>11s}')
    for topic, (received, published) in bench_realtime_rates(args.seconds).items():
        print(f'  {topic:42s} {REALTIME_RATES[topic]:10.0f} {received:8.0f} {published:11.0f}')
    print(f'lockstep pair, C tick / Python tick: {rows[5][1] / rows[4][1]:.2f}')
    lockstep = rows[2][1]
    print(f'target lockstep >= 2 kHz: {"met" if lockstep >= 2000 else "NOT met"} '
          f'({lockstep / 1000:.2f} kHz); load average now {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
