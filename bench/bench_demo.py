"""Speed of a lockstep demonstration against the bare cross-process loops of the same run.

A demonstration (issue 22) no longer closes the loop across processes each step: the
hand's spring-damper runs inside ``lfd_sim`` (sim_bridge.sim.hand) and the scripted
teacher streams its intent ahead, so lockstep physics runs as fast as the sim process
can step and publish. Printed, as simulated-steps per wall-second and as ratios:

1. ``ping-pong``: the bare cross-process round trip (bench_sim.bench_ping_pong): the
   ceiling of any loop that waits for another process each step.
2. ``lockstep pair``: ``lfd_sim`` + a minimal torque echo (bench_sim.bench_lockstep).
3. ``demonstration``: ``lfd_sim`` (lockstep, whiteboard) + ``lfd_recorder`` +
   ``lfd_demonstrator`` drawing ``--demos`` short demonstrations; the rate is the
   simulated time of each recording over its wall time (the demonstrator's log line
   ``demo k/N done (..., r x real time)``), their mean.

Target (issue 22): demonstration >= 2 x ping-pong. Run:
``python bench/bench_demo.py [--seconds 5] [--demos 2]``. Machines differ by 2x from day
to day: only the ratios of one run mean anything.
"""
import argparse
import os
import re
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_sim import bench_lockstep, bench_ping_pong  # noqa: E402

from lfd_ros.experiment.processes import ProcessGroup, wait_until  # noqa: E402

_RATIO = re.compile(r'demo \d+/\d+ done \(.*?, ([0-9.]+) x real time\)')


def bench_demonstration(n_demos, record=True):
    """Mean simulated-per-wall ratio of ``n_demos`` lockstep drawing demonstrations."""
    params = {'task': 'drawing', 'n_demos': n_demos, 'seed': 3, 'drawing.segments': 2,
              'drawing.speed': 0.1, 'drawing.pause_max': 0.4, 'drawing.pause_min': 0.2,
              'record': record}
    with tempfile.TemporaryDirectory() as tmp, ProcessGroup() as group:
        group.start('lfd_sim', params={'scene': 'whiteboard', 'mode': 'lockstep',
                                       'stats_period': 10.0})
        if record:
            group.start('lfd_recorder', params={'demo_dir': tmp, 'task': 'drawing',
                                                'record_raw': False})
        demo = group.start('lfd_demonstrator', params=params)

        def finished():
            text = demo.log_text()
            return 'session done' in text or 'session failed' in text or not demo.alive()
        if not wait_until(finished, 600.0, 0.5):
            raise RuntimeError('the demonstration did not finish:\n' + demo.log_text())
        ratios = [float(x) for x in _RATIO.findall(demo.log_text())]
        if len(ratios) != n_demos:
            raise RuntimeError('demonstration failed:\n' + demo.log_text()[-3000:])
    return 1000.0 * sum(ratios) / len(ratios)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=5.0, help='window of the loops [s]')
    parser.add_argument('--demos', type=int, default=2, help='demonstrations measured')
    args = parser.parse_args(argv)
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    print(f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start')
    ping = bench_ping_pong(args.seconds)
    pair = bench_lockstep(args.seconds, {})
    demo = bench_demonstration(args.demos)
    bare = bench_demonstration(args.demos, record=False)
    rows = [('ping-pong round trip (baseline)', ping),
            ('lockstep pair: lfd_sim + torque echo', pair),
            ('demonstration: sim + demonstrator + recorder', demo),
            ('demonstration, not recorded', bare)]
    print(f'{"":46s} {"steps/s":>9s} {"x 1 kHz":>8s} {"/ ping-pong":>11s} {"/ pair":>7s}')
    for name, rate in rows:
        print(f'{name:46s} {rate:9.0f} {rate / 1000:8.2f} {rate / ping:11.2f} '
              f'{rate / pair:7.2f}')
    print(f'target demonstration >= 2 x ping-pong: '
          f'{"met" if demo >= 2 * ping else "NOT met"} ({demo / ping:.2f} x); '
          f'load average now {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
