"""lfd-learn: learn a task model from demonstration bags.

    lfd-learn BAG [BAG ...] -o MODEL [--params config/learner.yaml] [--base N] [--task NAME]
"""
import argparse
import sys

from lfd_ros.cli.common import run, warn_printer
from lfd_ros.core.learning import LEARNER_PARAMS, LEARNING_PARAMS
from lfd_ros.io.params import load_params
from lfd_ros.pipeline import learn_from_paths

PROG = 'lfd-learn'


def build_parser():
    p = argparse.ArgumentParser(prog=PROG, description='Learn a DMP task model from rosbag2 '
                                'demonstrations (DTW alignment, rolling-window inference, DMP).')
    p.add_argument('bags', nargs='+', metavar='BAG',
                   help='bag directories, or parents of several bag directories')
    p.add_argument('-o', '--output', required=True, metavar='MODEL',
                   help='model file to write (exactly this path)')
    p.add_argument('--params', metavar='YAML', help='learner params file (node "learner", '
                   'as the lfd_learner node reads it) with the values to change; default: '
                   'the defaults of config/learner.yaml')
    p.add_argument('--base', type=int, default=None, help='index of the base demonstration '
                   'for alignment (default: params "base", 0 = first bag in sorted order)')
    p.add_argument('--task', default=None, help='task name (selects S from the task registry); '
                   'default: the "task" custom data of the bags')
    p.add_argument('-q', '--quiet', action='store_true', help='only warnings and errors')
    return p


def _main(argv):
    args = build_parser().parse_args(argv)
    warn = warn_printer(PROG)
    params = None
    if args.params:   # checked against the learner's schema; the node's own keys ignored
        params = {k: v for k, v in load_params(args.params, 'learner', LEARNER_PARAMS).items()
                  if k in LEARNING_PARAMS}

    def progress(msg):
        if not args.quiet:
            print(f'{PROG}: {msg}')

    model = learn_from_paths(args.bags, args.output, params=params, base=args.base,
                             task=args.task, warn=warn, progress=progress)
    progress(f'wrote {args.output} (task {model.task or "?"}, {model.meta["n_demos"]} demos, '
             f'duration {model.meta["duration_s"]:.2f} s)')


def main(argv=None):
    sys.exit(run(PROG, _main, argv))


if __name__ == '__main__':
    main()
