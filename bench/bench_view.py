"""The 1 kHz pair with lfd_view's window on and off, side by side in one run (issue 19).

lfd_sim + lfd_controller in ``realtime`` mode with the real-time settings of
lfd-experiment's realtime check (``bench_controller.py``'s "settings on": FIFO 50/49, the
pair on one core, everything else on the others), measured for ``--seconds`` each:
without the view, with ``lfd_view`` drawing the arm under Xvfb (Mesa's software OpenGL,
on the other cores, the X server there too), with a busy loop on the other cores instead
(the control: what any full load there costs the pair on this machine), and without
either again. Printed: missed cycles (command periods > 1.5 ms) and p99 jitter of each
run, the view's frames per second beside its run, and the target: missed cycles with the
view within +1 percentage point of the runs without.

    python bench/bench_view.py [--seconds 30]
"""
import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_controller import _fmt, run_controller  # noqa: E402

from lfd_ros.ros.realtime import cpu_layout  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=30.0, help='each run [s]')
    args = ap.parse_args(argv)
    if shutil.which('Xvfb') is None:
        sys.exit('bench_view: needs Xvfb (scripts/ci_system_deps.sh)')
    display = f':{20 + os.getpid() % 50}'
    shared = cpu_layout('shared')
    pin = ['taskset', '-c', ','.join(map(str, shared['others']))] if shared['others'] else []
    xvfb = subprocess.Popen(pin + ['Xvfb', display, '-nolisten', 'tcp'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    tmp = tempfile.mkdtemp(prefix='bench_view_')
    on = {'thread_priority': 50, 'lock_memory': True, 'cpu_affinity': list(shared['controller']),
          'others': shared['others'], 'controller': {'command_reliability': 'best_effort'},
          'sim': {'thread_priority': 49}}
    views = []

    def start_view(g, others):
        g.env['DISPLAY'] = display
        views.append(g.start('lfd_view', params={'scene': 'empty', 'stats_period': 2.0},
                             cpus=others))
        time.sleep(3.0)                  # its window up before the measurement

    busy = []

    def start_busy(g, others):
        busy.append(subprocess.Popen(pin + [sys.executable, '-c', 'while True: pass']))
    print(f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; the '
          f'pair on CPU {list(shared["controller"])}, the view on {shared["others"]}')
    runs = []
    try:
        for name, also in (('view off', None), ('view on', start_view),
                           ('busy loop', start_busy), ('view off again', None)):
            ctl, stale, _, _ = run_controller(args.seconds, tmp, name.replace(' ', '_'), on,
                                              also)
            for b in busy:
                b.kill()
            busy.clear()
            fps = ''
            if also is start_view and views:
                rates = [float(x) for x in re.findall(r'view: ([0-9.]+) frames/s',
                                                      views[-1].log_text())]
                fps = f'; the view drew {sum(rates) / max(len(rates), 1):.1f} frames/s'
            runs.append((name, ctl))
            print(_fmt(f'lfd_controller, {name}', ctl) + f'; stale holds {stale}{fps}'
                  if ctl else f'{name}: no statistics')
    finally:
        xvfb.terminate()
    miss = {n: c['missed_fraction'] for n, c in runs if c}
    if len(miss) == 4:
        without = max(miss['view off'], miss['view off again'])
        ok = miss['view on'] <= without + 0.01
        print(f'target: missed with the view {100 * miss["view on"]:.2f} % <= without '
              f'{100 * without:.2f} % + 1 point: {"met" if ok else "NOT met"} (a busy loop '
              f'in its place: {100 * miss["busy loop"]:.2f} %)')


if __name__ == '__main__':
    main()
