"""Start and stop lfd_ros node processes without ros2 launch (used by tests and lfd-experiment).

There is no ``ros2 launch`` in a pip-only install, so this module does its small job:
each node is a real OS process (its console script), in its own session so that it and
its children can be signalled as a group, on a private ``ROS_DOMAIN_ID`` with
localhost-only discovery. :class:`ProcessGroup` ends every process it started, by pid,
on exit, on an exception and on SIGINT/SIGTERM of the parent.
"""
import ast
import functools
import importlib.metadata
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

__all__ = ['ros_env', 'pick_domain_id', 'free_domain_id', 'console_scripts', 'node_command', 'NodeProcess',
           'ProcessGroup']


def pick_domain_id(seed=None):
    """A ROS_DOMAIN_ID in [1, 100] that differs between concurrent runs (pid based)."""
    base = os.getpid() if seed is None else int(seed)
    return 1 + (base * 7919) % 100


def free_domain_id(seed, tries=20, listen_s=1.5):
    """A ROS_DOMAIN_ID (from :func:`pick_domain_id` of ``seed``, then others) on which
    no node is seen within ``listen_s`` [s]: on a machine shared with other runs a
    pid-based pick alone can land on a domain one of theirs uses, and the two runs'
    nodes then answer each other's service calls. Falls back to the first pick."""
    import rclpy
    from rclpy.context import Context
    first = pick_domain_id(seed)
    for k in range(tries):
        domain = pick_domain_id(int(seed) + 131 * k)
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            node = rclpy.create_node('lfd_domain_probe', context=ctx)
            time.sleep(listen_s)
            busy = [n for n in node.get_node_names() if n != 'lfd_domain_probe']
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
        if not busy:
            return domain
    return first


def ros_env(domain_id, extra=None):
    """Environment for a node process: own domain, localhost discovery, unbuffered."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(int(domain_id))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    env.pop('ROS_LOCALHOST_ONLY', None)
    if extra:
        env.update({k: str(v) for k, v in extra.items()})
    return env


@functools.lru_cache(maxsize=None)
def console_scripts():
    """``{executable: 'module:function'}`` of lfd_ros' console scripts: setup.py's
    ``entry_points``, read from the installed package's metadata, else (a source
    checkout that was never installed) from setup.py beside the package."""
    try:
        dist = importlib.metadata.distribution('lfd_ros')
        scripts = {e.name: e.value for e in dist.entry_points if e.group == 'console_scripts'}
        if scripts:
            return scripts
    except importlib.metadata.PackageNotFoundError:
        pass
    setup_py = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__)))), 'setup.py')
    try:
        with open(setup_py, encoding='utf-8') as f:
            tree = ast.parse(f.read(), setup_py)
    except OSError:
        raise RuntimeError('lfd_ros is not installed and there is no setup.py beside it '
                           f'({setup_py}): cannot tell the node executables') from None
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'entry_points':
            specs = ast.literal_eval(node.value).get('console_scripts', ())
            return dict(tuple(part.strip() for part in spec.split('=', 1)) for spec in specs)
    raise RuntimeError(f'{setup_py}: no entry_points')


def _ros_value(v):
    if hasattr(v, 'item') and not isinstance(v, (list, tuple)):   # numpy scalar / 0-d array
        v = v.item() if getattr(v, 'ndim', 0) == 0 else v.tolist()
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, (list, tuple)):
        return '[' + ','.join(_ros_value(x) for x in v) + ']'
    if isinstance(v, str):
        return v if v else "''"
    return repr(v)


def node_command(executable, params=None, params_file=None, remap=None, name=None,
                 namespace=None):
    """Command line for a node: its console script if on the PATH, else ``python -c`` of
    the script's function (:func:`console_scripts`).

    Parameters
    ----------
    executable : str
        One of the lfd_ros executables (``lfd_sim``, ``lfd_controller``, ...).
    params : dict, optional
        ``-p name:=value`` overrides (lists become YAML lists).
    params_file : str or list of str, optional
        ROS 2 params YAML file(s) (``--params-file``, later files override earlier ones).
    remap : dict, optional
        Topic remappings ``from:=to``.
    name, namespace : str, optional
        The node's name and namespace (``__node``, ``__ns``).
    """
    exe = shutil.which(executable, path=os.path.dirname(sys.executable) + os.pathsep
                       + os.environ.get('PATH', ''))
    if exe:
        cmd = [exe]
    else:
        scripts = console_scripts()
        if executable not in scripts:
            raise ValueError(f'{executable!r} is not an lfd_ros executable '
                             f'({", ".join(sorted(scripts))})')
        module, func = scripts[executable].split(':')
        cmd = [sys.executable, '-c', f'import {module} as m; m.{func}()']
    ros_args = []
    if name:
        ros_args += ['-r', f'__node:={name}']
    if namespace:
        ros_args += ['-r', f"__ns:=/{namespace.strip('/')}"]
    files = [params_file] if isinstance(params_file, (str, os.PathLike)) else params_file
    for f in files or ():
        ros_args += ['--params-file', str(f)]
    for k, v in (params or {}).items():
        ros_args += ['-p', f'{k}:={_ros_value(v)}']
    for k, v in (remap or {}).items():
        ros_args += ['-r', f'{k}:={v}']
    if ros_args:
        cmd += ['--ros-args'] + ros_args
    return cmd


class NodeProcess:
    """One running node; its stdout+stderr go to a log file. ``cpus``: CPU affinity of
    the process (all its threads inherit it), None = any."""

    def __init__(self, name, cmd, env, log_dir, cpus=None):
        self.name = name
        self.cmd = cmd
        self.log_path = os.path.join(log_dir, f'{name}.log')
        self._log = open(self.log_path, 'w', buffering=1)
        pre = (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
        self.popen = subprocess.Popen(cmd, env=env, stdout=self._log,
                                      stderr=subprocess.STDOUT, start_new_session=True,
                                      preexec_fn=pre)
        self.pid = self.popen.pid

    def alive(self):
        return self.popen.poll() is None

    def log_text(self):
        with open(self.log_path, encoding='utf-8', errors='replace') as f:
            return f.read()

    def signal(self, sig):
        """Signal the node's process group (the node and anything it spawned)."""
        try:
            os.killpg(self.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def stop(self, timeout=5.0):
        """SIGINT (clean shutdown), then SIGTERM, then SIGKILL. Returns the exit code."""
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0),
                          (signal.SIGKILL, 2.0)):
            if not self.alive():
                break
            self.signal(sig)
            try:
                self.popen.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        self._log.close()
        return self.popen.returncode


class ProcessGroup:
    """Context manager owning a set of node processes on one private ROS domain.

    >>> with ProcessGroup(domain_id=42) as g:              # doctest: +SKIP
    ...     sim = g.start('lfd_sim', params={'mode': 'lockstep'})
    """

    def __init__(self, domain_id=None, log_dir=None, extra_env=None):
        self.domain_id = pick_domain_id() if domain_id is None else int(domain_id)
        self.log_dir = log_dir or tempfile.mkdtemp(prefix='lfd_logs_')
        os.makedirs(self.log_dir, exist_ok=True)
        self.env = ros_env(self.domain_id, extra_env)
        self.procs = []
        self._old_handlers = {}

    def start(self, executable, params=None, params_file=None, remap=None, name=None,
              log_name=None, cpus=None, namespace=None):
        cmd = node_command(executable, params, params_file, remap, name, namespace)
        proc = NodeProcess(log_name or name or executable, cmd, self.env, self.log_dir, cpus)
        self.procs.append(proc)
        with open(os.path.join(self.log_dir, 'pids'), 'a', encoding='utf-8') as f:
            f.write(f'{proc.pid} {proc.name}\n')   # for anyone checking for orphans
        return proc

    def stop_all(self):
        for proc in reversed(self.procs):
            proc.stop()
        self.procs = []

    def _on_signal(self, signum, frame):
        self.stop_all()
        raise KeyboardInterrupt

    def __enter__(self):
        # Apply our domain to this (parent) process too, so in-process clients see the nodes.
        os.environ['ROS_DOMAIN_ID'] = str(self.domain_id)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        try:
            for sig in (signal.SIGTERM,):
                self._old_handlers[sig] = signal.signal(sig, self._on_signal)
        except ValueError:  # not in the main thread
            pass
        return self

    def __exit__(self, *exc):
        self.stop_all()
        for sig, h in self._old_handlers.items():
            signal.signal(sig, h)
        return False


def wait_until(predicate, timeout, period=0.05):
    """Poll ``predicate()`` until true or ``timeout`` [s]; returns its last value."""
    deadline = time.monotonic() + timeout
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(period)
        value = predicate()
    return value
