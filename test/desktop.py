"""Test-side desktop plumbing: a virtual display (Xvfb), screenshots of it, a terminal
(tmux) driven by send-keys, and lfd-launch run as a person runs it. The tests that use
them skip when a tool is missing (scripts/ci_system_deps.sh installs them)."""
import contextlib
import os
import shlex
import shutil
import signal
import subprocess
import sys


def missing(*tools):
    """The tools of ``tools`` not on PATH (for pytest.mark.skipif)."""
    return [t for t in tools if shutil.which(t) is None]


@contextlib.contextmanager
def xvfb(base=10):
    """A virtual X display for the test's processes; yields its name (':N')."""
    display = f':{base + os.getpid() % 40}'
    proc = subprocess.Popen(['Xvfb', display, '-screen', '0', '1024x768x24', '-nolisten',
                             'tcp'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        yield display
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def screenshot(display, path):
    """The screen as an (h, w, 3) float array in 0..255 (xwd | ImageMagick's convert)."""
    import matplotlib.image as mpimg
    xwd = subprocess.run(['xwd', '-root', '-silent', '-display', display], check=True,
                         capture_output=True).stdout
    subprocess.run(['convert', 'xwd:-', str(path)], input=xwd, check=True)
    return (mpimg.imread(str(path))[..., :3] * 255.0).astype(float)


class Tmux:
    """A detached tmux session (private server socket) running ``cmd`` in ``env``'s ROS
    and Python environment; :meth:`keys` types, :meth:`screen` reads the pane."""

    def __init__(self, env, cmd, width=150, height=20):
        self.base = ['tmux', '-L', f'lfd_test_{os.getpid()}']
        exports = ' '.join(f'{k}={shlex.quote(v)}' for k, v in env.items()
                           if k.startswith(('ROS_', 'RMW_', 'PATH', 'PYTHON', 'LD_')))
        subprocess.run(self.base + ['new-session', '-d', '-s', 'kb', '-x', str(width),
                                    '-y', str(height), f'env {exports} {cmd}'], check=True)

    def keys(self, *keys):
        subprocess.run(self.base + ['send-keys', '-t', 'kb', *keys], check=True)

    def screen(self):
        return subprocess.run(self.base + ['capture-pane', '-p', '-t', 'kb'], check=True,
                              capture_output=True, text=True).stdout

    def close(self):
        subprocess.run(self.base + ['kill-server'], capture_output=True)


def launch(fname, env, log_dir, *args):
    """``lfd-launch fname args...`` in ``env`` (its ROS domain), output piped; SIGINT
    stops it as Ctrl-C does."""
    return subprocess.Popen([sys.executable, '-c', 'from lfd_ros.cli.launch import main; main()',
                             fname, '--log-dir', str(log_dir), *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def launched_alive(log_dir):
    """pids of the nodes an lfd-launch started (its ``pids`` file) that still run."""
    pids = []
    path = os.path.join(log_dir, 'pids')
    for line in open(path, encoding='utf-8') if os.path.exists(path) else ():
        pid = int(line.split()[0])
        try:
            os.kill(pid, 0)
            with open(f'/proc/{pid}/stat', encoding='utf-8') as f:
                if f.read().split()[2] != 'Z':
                    pids.append(pid)
        except (ProcessLookupError, FileNotFoundError):
            pass
    return pids


def launch_logs(log_dir, tail=800):
    """The end of each node's log in ``log_dir`` (for assertion messages)."""
    out = {}
    for f in sorted(os.listdir(log_dir)) if os.path.isdir(log_dir) else ():
        if f.endswith('.log'):
            out[f] = open(os.path.join(log_dir, f), encoding='utf-8').read()[-tail:]
    return out
