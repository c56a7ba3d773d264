"""Shared command-line plumbing: one clear line per problem, never a traceback."""
import sys

import numpy as np


class CliError(Exception):
    """A user-facing error; its message is printed as one line."""


def warn_printer(prog):
    def warn(msg):
        print(f'{prog}: warning: {msg}', file=sys.stderr)
    return warn


def run(prog, fn, argv=None):
    """Call ``fn(argv)``; turn expected errors into ``prog: error: ...`` and exit code 2."""
    try:
        return fn(argv) or 0
    except KeyboardInterrupt:
        print(f'{prog}: interrupted', file=sys.stderr)
        return 130
    except (CliError, ValueError, OSError) as exc:
        msg = str(exc) or exc.__class__.__name__
        print(f'{prog}: error: {msg}', file=sys.stderr)
        return 2


def parse_pose(text, what, warn):
    """'x,y,z,qx,qy,qz,qw' (ROS order, as in a PoseStamped) -> (position (3,), quat wxyz (4,))."""
    try:
        vals = np.array([float(v) for v in text.split(',')])
    except ValueError:
        raise CliError(f'--{what}: {text!r} is not 7 comma-separated numbers '
                       '(x,y,z,qx,qy,qz,qw)') from None
    if vals.size != 7 or not np.all(np.isfinite(vals)):
        raise CliError(f'--{what}: expected 7 finite numbers x,y,z,qx,qy,qz,qw, got {text!r}')
    q = np.array([vals[6], vals[3], vals[4], vals[5]])
    n = np.linalg.norm(q)
    if n < 1e-9:
        raise CliError(f'--{what}: zero quaternion (qx,qy,qz,qw all 0) names no orientation')
    if abs(n - 1.0) > 1e-6:
        warn(f'--{what}: quaternion norm {n:.6f}, normalised')
    return vals[:3], q / n
