"""The machine's 1 kHz loop floor (:func:`lfd_ros.core.timing.measure_floor`) from the
command line, optionally with real-time settings (as the 1 kHz pair runs,
:mod:`lfd_ros.ros.realtime`); prints JSON statistics, with what the OS granted.

    python -m lfd_ros.ros.timing_floor [SECONDS] [--priority P] [--cpus 1,2]
"""
import json
import sys

from lfd_ros.core.timing import measure_floor

__all__ = ['main']


def main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(prog='python -m lfd_ros.ros.timing_floor')
    ap.add_argument('seconds', nargs='?', type=float, default=3.0)
    ap.add_argument('--priority', type=int, default=0, help='SCHED_FIFO priority (0: none)')
    ap.add_argument('--cpus', default='', help='CPU list, e.g. 1 or 0,1')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    grant = None
    if args.priority or args.cpus:
        from lfd_ros.ros.realtime import RealtimeSettings, apply_realtime
        cpus = tuple(int(c) for c in args.cpus.split(',') if c)
        grant = apply_realtime(RealtimeSettings(args.priority, cpus, False), 'timing floor',
                               middleware=False)
    out = measure_floor(args.seconds)
    if grant is not None:
        out['realtime'] = grant.as_dict()
    print(json.dumps(out))


if __name__ == '__main__':
    main()
