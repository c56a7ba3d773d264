"""lfd-launch: start the nodes of an lfd_ros launch file without ros2 launch.

    lfd-launch teach.launch.yaml task:=my_task scene:=whiteboard
    lfd-launch launch/reproduce.launch.yaml model:=~/lfd_models/my_task.npz

The files are ros2 launch's YAML format (launch/*.launch.yaml, installed to
share/lfd_ros/launch), of which :mod:`lfd_ros.io.launch_file` reads the subset they use
and refuses the rest by name; ``ros2 launch lfd_ros teach.launch.yaml`` reads the same
files on a ROS install. Each node runs as a process on the environment's ROS domain,
its output in ``--log-dir`` (one file per node); a node that exits is reported with the
end of its log. Ctrl-C (SIGINT) or SIGTERM stops every node (SIGINT, then SIGTERM, then
SIGKILL) and exits.
"""
import argparse
import os
import signal
import sys
import tempfile
import time

from lfd_ros.cli.common import CliError, run

PROG = 'lfd-launch'


def build_parser():
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument('file', help='a launch file, or the name of one in lfd_ros/launch')
    p.add_argument('args', nargs='*', metavar='name:=value', help='launch arguments')
    p.add_argument('--log-dir', default=None, help='node logs (default: a new temporary '
                   'directory, printed)')
    p.add_argument('--check', action='store_true', help='read the file and print the nodes '
                   'it would start, start nothing')
    return p


def parse_overrides(items):
    out = {}
    for item in items:
        name, sep, value = item.partition(':=')
        if not sep or not name:
            raise CliError(f'argument {item!r}: expected name:=value')
        out[name] = value
    return out


def describe(node):
    parts = [node.executable]
    if node.name:
        parts.append(f'name {node.name}')
    if node.namespace:
        parts.append(f'namespace /{node.namespace.strip("/")}')
    parts += [f'params file {f}' for f in node.params_files]
    parts += [f'{k}:={v}' for k, v in node.params.items()]
    parts += [f'remap {k}:={v}' for k, v in node.remap.items()]
    return ', '.join(parts)


def _main(argv):
    args = build_parser().parse_intermixed_args(argv)
    from lfd_ros.io.launch_file import load_launch
    nodes, _ = load_launch(args.file, parse_overrides(args.args))
    if args.check:
        for n in nodes:
            print(describe(n))
        return 0
    from lfd_ros.experiment.processes import ProcessGroup
    log_dir = args.log_dir or tempfile.mkdtemp(prefix='lfd_launch_')
    # the user's domain and discovery range, not a private one as for the tests
    extra = {k: os.environ[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE',) if k in os.environ}
    domain = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    with ProcessGroup(domain_id=domain, log_dir=log_dir, extra_env=extra) as group:
        procs = []
        for n in nodes:
            procs.append(group.start(n.executable, params=n.params,
                                     params_file=n.params_files, remap=n.remap, name=n.name,
                                     namespace=n.namespace, log_name=n.name or n.executable))
            print(f'{PROG}: started {describe(n)} (pid {procs[-1].pid})', flush=True)
        print(f'{PROG}: {len(procs)} node(s) on ROS_DOMAIN_ID {domain}, logs in {log_dir}; '
              'Ctrl-C stops them', flush=True)
        reported = set()
        while True:
            for p in procs:
                if p.pid not in reported and not p.alive():
                    reported.add(p.pid)
                    tail = p.log_text().strip().splitlines()[-5:]
                    print(f'{PROG}: {p.name} exited with {p.popen.returncode}:\n  '
                          + '\n  '.join(tail), file=sys.stderr, flush=True)
            if len(reported) == len(procs):
                raise CliError('every node has exited')
            time.sleep(0.2)


def main(argv=None):
    sys.exit(run(PROG, _main, argv))


if __name__ == '__main__':
    main()
