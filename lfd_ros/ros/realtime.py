"""Real-time settings of a 1 kHz loop thread: SCHED_FIFO priority, CPU affinity, memory lock.

The parameters are named as in ros2_control's ``ros2_control_node`` (``thread_priority``,
``cpu_affinity``, ``lock_memory``) and behave like realtime_tools' helpers: a setting the
OS refuses (no CAP_SYS_NICE / rtprio limit, a container without it) gives one warning
that names the setting and what to do, and the loop runs on without it. What was
*granted* is read back from the kernel, not assumed (:class:`Grant`), so a node can log
and publish it.

Which threads get the settings (:func:`apply_realtime`): the calling thread -- the one
that runs the tick -- and, one priority level above it, the middleware threads that
deliver its messages (Fast DDS's ``dds.shm.*`` / ``dds.udp.*`` receive threads, Cyclone
DDS's ``recv*``): a state message crosses them before the tick sees it, so at normal
priority they are where a loaded machine delays the loop. The other threads of the
process (discovery events, BLAS workers) keep normal scheduling.

Also here, for the Python tick itself (:func:`quiet_python`): the cyclic garbage collector
is frozen and switched off (a gen-2 collection in a process that holds MuJoCo, Pinocchio
and rclpy takes milliseconds), and the GIL switch interval is shortened so that a second
Python thread gives the GIL back to the loop within that interval.

Linux only (``os.sched_setscheduler``); elsewhere every setting is reported as refused.
Pure standard library: no rclpy, no numpy.
"""
import ctypes
import ctypes.util
import gc
import os
import sys
import threading
from dataclasses import dataclass, field

__all__ = ['RealtimeSettings', 'Grant', 'apply_realtime', 'quiet_python', 'thread_ids',
           'middleware_threads', 'parse_cpu_list', 'HOW_TO_GRANT', 'pin_process', 'cpu_layout',
           'collect_young', 'enter_realtime', 'memory_use']

#: What a user can do when the OS refuses a setting (also in the README).
HOW_TO_GRANT = ('grant real-time scheduling: run as root, or put "@realtime - rtprio 99" and '
                '"@realtime - memlock unlimited" into /etc/security/limits.conf and add the '
                'user to group realtime (log in again); in docker: --cap-add=sys_nice '
                '--ulimit rtprio=99 --ulimit memlock=-1; a PREEMPT_RT or lowlatency kernel '
                'bounds the latency further')

#: Thread-name prefixes of middleware receive threads (Fast DDS, Cyclone DDS).
MIDDLEWARE_RX_PREFIXES = ('dds.shm.', 'dds.udp.', 'recv')
_NOT_RX = ('dds.shm.wdog',)      # Fast DDS's shared-memory watchdog: housekeeping only

_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4


def parse_cpu_list(values, n_cpus=None):
    """CPU indices from a parameter value: ints, or strings such as ``'1'`` / ``'0-2'``.

    Raises ValueError naming the bad entry; an empty list means "any CPU".
    """
    n_cpus = os.cpu_count() if n_cpus is None else n_cpus
    cpus = set()
    for v in values:
        parts = str(v).split('-') if isinstance(v, str) else [v]
        try:
            lo, hi = (int(parts[0]), int(parts[-1]))
        except ValueError:
            raise ValueError(f'cpu_affinity: {v!r} is not a CPU index or range') from None
        if lo < 0 or hi < lo:
            raise ValueError(f'cpu_affinity: {v!r} is not a CPU index or range')
        cpus.update(range(lo, hi + 1))
    bad = sorted(c for c in cpus if n_cpus is not None and c >= n_cpus)
    if bad:
        raise ValueError(f'cpu_affinity: CPU {bad[0]} does not exist (this machine has '
                         f'{n_cpus}: 0-{n_cpus - 1})')
    return tuple(sorted(cpus))


@dataclass(frozen=True)
class RealtimeSettings:
    """What a loop asks for.

    Attributes
    ----------
    thread_priority : int
        SCHED_FIFO priority 1..99 (ros2_control's default 50); 0 = normal scheduling.
    cpu_affinity : tuple of int
        CPUs the loop's threads may run on; empty = any.
    lock_memory : bool
        ``mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT)``: a page the process has
        touched stays in RAM (the loop's working set, touched in its first ticks, never
        faults again); see :func:`_lock_memory`.
    """

    thread_priority: int = 50
    cpu_affinity: tuple = ()
    lock_memory: bool = True

    def __post_init__(self):
        if not 0 <= int(self.thread_priority) <= 99:
            raise ValueError(f'thread_priority: {self.thread_priority}, expected 0 (normal '
                             'scheduling) or a SCHED_FIFO priority 1..99')
        object.__setattr__(self, 'thread_priority', int(self.thread_priority))
        object.__setattr__(self, 'cpu_affinity', parse_cpu_list(self.cpu_affinity))
        object.__setattr__(self, 'lock_memory', bool(self.lock_memory))

    @classmethod
    def from_params(cls, params, prefix=''):
        """From a node's parameter dict (``thread_priority``, ``cpu_affinity``, ``lock_memory``)."""
        return cls(params[prefix + 'thread_priority'], tuple(params[prefix + 'cpu_affinity']),
                   params[prefix + 'lock_memory'])


@dataclass
class Grant:
    """What the kernel granted, read back after :func:`apply_realtime`.

    ``policy`` ('SCHED_FIFO' or 'SCHED_OTHER'), ``priority`` and ``cpus`` are those of the
    loop thread; ``rx_threads`` counts the middleware threads set alike; ``warnings``
    holds one line per refused setting.
    """

    policy: str = 'SCHED_OTHER'
    priority: int = 0
    cpus: tuple = ()
    memory_locked: bool = False
    rx_threads: int = 0
    gc_frozen: bool = False
    warnings: list = field(default_factory=list)

    def as_dict(self):
        return {'policy': self.policy, 'priority': self.priority, 'cpus': list(self.cpus),
                'memory_locked': self.memory_locked, 'rx_threads': self.rx_threads,
                'gc_frozen': self.gc_frozen, 'refused': len(self.warnings)}

    def summary(self):
        cpus = ','.join(map(str, self.cpus)) if self.cpus else 'any'
        return (f'{self.policy} priority {self.priority}, CPUs {cpus}, memory '
                f'{"locked" if self.memory_locked else "not locked"}, '
                f'{self.rx_threads} middleware receive thread(s) alike, '
                f'gc {"frozen" if self.gc_frozen else "on"}')


def thread_ids():
    """{tid: name} of every thread of this process (from /proc/self/task)."""
    out = {}
    try:
        for tid in os.listdir('/proc/self/task'):
            try:
                with open(f'/proc/self/task/{tid}/comm', encoding='utf-8') as f:
                    out[int(tid)] = f.read().strip()
            except OSError:
                continue                        # the thread ended meanwhile
    except OSError:
        pass
    return out


def middleware_threads():
    """Thread ids of this process's middleware receive threads (see the module docstring)."""
    return sorted(tid for tid, name in thread_ids().items()
                  if name.startswith(MIDDLEWARE_RX_PREFIXES) and name not in _NOT_RX)


def _libc():
    return ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)


def _lock_memory():
    """Lock the pages this process touches; returns None or the OS error text.

    ``MCL_ONFAULT`` (Linux >= 4.4): pages are locked as they are faulted in, not all at
    once. Without it ``mlockall`` populates and pins every mapping -- each thread's whole
    stack, every library, the BLAS buffers: about 870 MB for a node holding MuJoCo,
    Pinocchio and rclpy, several times what it ever touches. The loop's own pages are
    touched in its first ticks and then stay resident. A kernel without ``MCL_ONFAULT``
    (EINVAL) gets the plain ``MCL_CURRENT | MCL_FUTURE``."""
    try:
        libc = _libc()
    except OSError as exc:
        return str(exc)
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) == 0:
        return None
    if ctypes.get_errno() == 22 and libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
        return None
    return os.strerror(ctypes.get_errno())


def memory_use(pid='self'):
    """{'rss', 'locked', 'vm_locked'} [bytes] of a process: its resident set (VmRSS),
    the resident pages of its locked mappings (smaps_rollup's Locked: what is pinned in
    RAM) and VmLck (the size of its locked mappings, resident or not: with MCL_ONFAULT
    larger than what is pinned). Missing fields (another OS, a process gone) are absent."""
    out = {}
    for path, fields in ((f'/proc/{pid}/status', {'VmRSS': 'rss', 'VmLck': 'vm_locked'}),
                         (f'/proc/{pid}/smaps_rollup', {'Locked': 'locked'})):
        try:
            with open(path, encoding='utf-8') as f:
                for line in f:
                    key, _, value = line.partition(':')
                    if key in fields:
                        out[fields[key]] = int(value.split()[0]) * 1024
        except (OSError, ValueError, IndexError):
            continue
    return out


def _set_thread(tid, settings):
    """Apply priority and affinity to thread ``tid`` (0 = the calling thread); raises OSError."""
    if settings.cpu_affinity:
        os.sched_setaffinity(tid, settings.cpu_affinity)
    if settings.thread_priority > 0:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(settings.thread_priority))


def _read_back(tid, grant):
    policy = os.sched_getscheduler(tid)
    grant.policy = {os.SCHED_FIFO: 'SCHED_FIFO', os.SCHED_RR: 'SCHED_RR'}.get(policy,
                                                                            'SCHED_OTHER')
    grant.priority = os.sched_getparam(tid).sched_priority
    grant.cpus = tuple(sorted(os.sched_getaffinity(tid)))


def apply_realtime(settings, what='loop', middleware=True, tid=0):
    """Apply ``settings`` to the calling thread, or thread ``tid`` (a C loop thread), and
    the middleware receive threads.

    Parameters
    ----------
    settings : RealtimeSettings
    what : str
        Name of the loop for the warnings (e.g. ``'lfd_controller tick'``).
    middleware : bool
        Also set the middleware receive threads (:func:`middleware_threads`) alike.
    tid : int
        Linux thread id of the loop (0: the calling thread).

    Returns
    -------
    Grant
        Read back from the kernel; one warning per refused setting, each naming the
        parameter and :data:`HOW_TO_GRANT`. Never raises for a refusal.
    """
    grant = Grant()
    if not hasattr(os, 'sched_setscheduler'):
        if settings.thread_priority or settings.cpu_affinity or settings.lock_memory:
            grant.warnings.append(f'{what}: real-time settings are not supported on '
                                  f'{sys.platform}; running with normal scheduling')
        return grant
    if settings.lock_memory:
        err = _lock_memory()
        if err is None:
            grant.memory_locked = True
        else:
            grant.warnings.append(f'{what}: lock_memory refused (mlockall: {err}); pages may '
                                  f'fault in the loop. To {HOW_TO_GRANT}')
    if settings.cpu_affinity:
        try:
            os.sched_setaffinity(tid, settings.cpu_affinity)
        except OSError as exc:
            grant.warnings.append(f'{what}: cpu_affinity {list(settings.cpu_affinity)} '
                                  f'refused ({exc.strerror}); the loop may run on any CPU')
    if settings.thread_priority > 0:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(settings.thread_priority))
        except OSError as exc:
            grant.warnings.append(
                f'{what}: thread_priority {settings.thread_priority} refused (SCHED_FIFO: '
                f'{exc.strerror}); the loop runs with normal scheduling and will miss '
                f'cycles on a loaded machine. To {HOW_TO_GRANT}')
    _read_back(tid, grant)
    if middleware and (grant.policy == 'SCHED_FIFO' or settings.cpu_affinity):
        # one level above the loop: a message for the loop is delivered even while the
        # loop itself runs (it may spin to its deadline)
        rx = RealtimeSettings(min(grant.priority + 1, 99) if grant.policy == 'SCHED_FIFO'
                              else 0, grant.cpus if settings.cpu_affinity else (), False)
        me = tid or threading.get_native_id()
        for rx_tid in middleware_threads():
            if rx_tid == me:
                continue
            try:
                _set_thread(rx_tid, rx)
                grant.rx_threads += 1
            except OSError:
                continue                  # a thread that ended, or one the OS protects
    return grant


def quiet_python(switch_interval=5e-4):
    """Keep the interpreter from stalling the loop: freeze and disable the cyclic GC, and
    shorten the GIL switch interval [s] (default 5 ms in CPython).

    Call once after start-up, when the long-lived objects exist: they move to the
    permanent generation (``gc.freeze``). Reference counting still frees everything
    without cycles; :func:`collect_young` collects cycles at a moment of the caller's
    choosing. Returns True.
    """
    gc.collect()
    gc.freeze()
    gc.disable()
    sys.setswitchinterval(float(switch_interval))
    return True


def collect_young():
    """Collect the young generations only (cheap; call outside the tick's critical part)."""
    return gc.collect(1)


def pin_process(pid, cpus):
    """Set the CPU affinity of every thread of process ``pid`` (0 = this process) to
    ``cpus``; returns the number of threads set. (``os.sched_setaffinity(pid)`` alone
    sets one thread on Linux.)"""
    tids = os.listdir(f'/proc/{pid or "self"}/task')
    n = 0
    for tid in tids:
        try:
            os.sched_setaffinity(int(tid), cpus)
            n += 1
        except OSError:
            continue
    return n


def cpu_layout(mode='auto', n_cpus=None):
    """CPUs for the 1 kHz pair and everything else: ``{'sim': (..), 'controller': (..),
    'others': (..) or None}`` (None: anywhere; an empty tuple: any CPU).

    ``'shared'`` (and ``'auto'``): both loops on the last CPU, every other process on the
    others. ``'split'``: the simulator's loop on the first CPU, the controller's on the
    last, the other processes anywhere (the loops preempt them; on 2 cores that starves
    the playback and the recorder: README "Real-time"). One CPU: no pinning.
    """
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = list(range(os.cpu_count() or 1))
    if n_cpus is not None:
        cpus = cpus[:n_cpus]
    if mode not in ('auto', 'shared', 'split'):
        raise ValueError(f"cpu layout {mode!r}, expected 'auto', 'shared' or 'split'")
    if len(cpus) < 2:
        return {'sim': (), 'controller': (), 'others': None}
    if mode in ('auto', 'shared'):
        return {'sim': (cpus[-1],), 'controller': (cpus[-1],), 'others': tuple(cpus[:-1])}
    return {'sim': (cpus[0],), 'controller': (cpus[-1],), 'others': None}


def enter_realtime(node, executor, settings, what, tid=0):
    """Make the calling thread -- the one that spins ``executor`` -- or the C thread ``tid``
    the node's real-time loop: let the executor start its helper threads first (so that they
    keep normal scheduling), apply ``settings`` (:func:`apply_realtime`), quiet the
    interpreter (:func:`quiet_python`) and log what was granted, one warning per refused
    setting. Returns the :class:`Grant`."""
    executor.spin_once(timeout_sec=0.0)
    grant = apply_realtime(settings, what, tid=tid)
    grant.gc_frozen = quiet_python()
    log = node.get_logger()
    for w in grant.warnings:
        log.warn(w)
    log.info(f'{what}: {grant.summary()}')
    return grant
