"""Real-time settings (lfd_ros.ros.realtime) and their effect on the real node processes.

The settings are read back from the kernel (/proc/<pid>/task/<tid>/stat and status), not
from what the nodes say; a refused setting is produced for real, by starting a node
without CAP_SYS_NICE / CAP_IPC_LOCK (setpriv), and must give one warning naming it while
the node runs on.
"""
import json
import os
import shutil
import subprocess
import sys
import threading

import pytest

from lfd_ros.ros import realtime as rt
from lfd_ros.experiment.processes import ProcessGroup, wait_until

ROOT = os.geteuid() == 0
LAST_CPU = max(os.sched_getaffinity(0))


def thread_sched(pid, tid):
    """(policy name, rt priority, CPUs) of a thread, from /proc."""
    with open(f'/proc/{pid}/task/{tid}/stat', encoding='utf-8') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    # fields[0] is field 3 (state): rt_priority is field 40, policy field 41
    prio, policy = int(fields[37]), int(fields[38])
    with open(f'/proc/{pid}/task/{tid}/status', encoding='utf-8') as f:
        cpus = next(ln.split(':', 1)[1].strip() for ln in f if ln.startswith('Cpus_allowed_list'))
    return {0: 'SCHED_OTHER', 1: 'SCHED_FIFO', 2: 'SCHED_RR'}.get(policy, str(policy)), prio, cpus


def locked_kb(pid):
    with open(f'/proc/{pid}/status', encoding='utf-8') as f:
        return int(next(ln.split()[1] for ln in f if ln.startswith('VmLck')))


# ------------------------------------------------------------------------- pure parts
def test_parse_cpu_list_ranges_and_errors():
    assert rt.parse_cpu_list([0, '2-3', 1], n_cpus=4) == (0, 1, 2, 3)
    assert rt.parse_cpu_list([], n_cpus=4) == ()
    with pytest.raises(ValueError, match='CPU 5 does not exist'):
        rt.parse_cpu_list([5], n_cpus=2)
    with pytest.raises(ValueError, match="'a' is not a CPU"):
        rt.parse_cpu_list(['a'], n_cpus=2)
    with pytest.raises(ValueError, match='thread_priority'):
        rt.RealtimeSettings(thread_priority=120)


def test_cpu_layouts():
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip('one CPU')
    shared = rt.cpu_layout('shared', 2)
    assert shared['sim'] == shared['controller'] and len(shared['sim']) == 1
    assert set(shared['sim']).isdisjoint(shared['others']) and len(shared['others']) == 1
    split = rt.cpu_layout('split', 2)
    assert split['sim'] != split['controller'] and split['others'] is None
    assert rt.cpu_layout('auto', 2) == shared
    assert rt.cpu_layout('auto', 1) == {'sim': (), 'controller': (), 'others': None}
    with pytest.raises(ValueError, match='cpu layout'):
        rt.cpu_layout('diagonal')


@pytest.mark.skipif(not ROOT, reason='SCHED_FIFO needs root or an rtprio limit')
def test_apply_realtime_sets_the_calling_thread_only():
    out = {}

    def worker():
        out['grant'] = rt.apply_realtime(rt.RealtimeSettings(37, (LAST_CPU,), False),
                                         middleware=False)
        out['tid'] = threading.get_native_id()
        out['read'] = thread_sched(os.getpid(), out['tid'])

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert out['read'] == ('SCHED_FIFO', 37, str(LAST_CPU))
    g = out['grant']
    assert (g.policy, g.priority, g.cpus, g.warnings) == ('SCHED_FIFO', 37, (LAST_CPU,), [])
    # this (the main) thread is untouched
    assert thread_sched(os.getpid(), threading.get_native_id())[:2] == ('SCHED_OTHER', 0)


def test_refused_settings_give_one_warning_each_and_run_on(monkeypatch):
    def refuse(*args):
        raise PermissionError(1, 'Operation not permitted')

    monkeypatch.setattr(rt.os, 'sched_setscheduler', refuse)
    monkeypatch.setattr(rt, '_lock_memory', lambda: 'Cannot allocate memory')
    out = {}
    t = threading.Thread(target=lambda: out.update(g=rt.apply_realtime(
        rt.RealtimeSettings(50, (), True), 'test loop')))
    t.start()
    t.join()
    g = out['g']
    assert g.policy == 'SCHED_OTHER' and not g.memory_locked
    assert len(g.warnings) == 2
    prio = next(w for w in g.warnings if 'thread_priority' in w)
    assert 'test loop: thread_priority 50 refused' in prio and 'rtprio' in prio
    assert 'normal scheduling' in prio
    assert any('lock_memory refused' in w and 'memlock' in w for w in g.warnings)


def test_quiet_python_freezes_and_disables_the_collector():
    code = ('import gc, sys; from lfd_ros.ros.realtime import quiet_python; quiet_python(); '
            'print(gc.isenabled(), gc.get_freeze_count() > 1000, sys.getswitchinterval())')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ['False', 'True', '0.0005']


_LOCK_PROBE = r"""
import json, mmap
import numpy, mujoco, pinocchio, rclpy            # what a real-time node maps
from lfd_ros.ros.realtime import memory_use, _lock_memory

out = {'before': memory_use()}
out['error'] = _lock_memory()
out['locked'] = memory_use()
m = mmap.mmap(-1, 200 << 20)                        # 200 MB mapped, not touched
out['mapped'] = memory_use()
for i in range(0, 200 << 20, 4096):
    m[i] = 1
out['touched'] = memory_use()
print(json.dumps(out))
"""


def test_the_memory_lock_pins_what_the_process_touches_not_its_address_space():
    """In a fresh interpreter with MuJoCo, Pinocchio and rclpy loaded: locking pins about
    the resident set (not every mapped page: the plain mlockall pinned 2.5x it here),
    an untouched mapping stays unpinned, and its pages are pinned as they are touched."""
    res = subprocess.run([sys.executable, '-c', _LOCK_PROBE], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    m = json.loads(res.stdout.strip().splitlines()[-1])
    if m['error'] is not None:
        pytest.skip(f'memory locking refused here: {m["error"]}')
    mb = {k: {f: v / 2**20 for f, v in d.items()} for k, d in m.items() if k != 'error'}
    print(f'\nmemory [MB]: {mb}')
    rss0 = m['before']['rss']
    assert m['locked']['locked'] <= 1.1 * rss0 + (16 << 20)
    assert m['mapped']['locked'] - m['locked']['locked'] < (8 << 20)
    assert m['touched']['locked'] - m['mapped']['locked'] >= (190 << 20)


# --------------------------------------------------------------- the node processes
@pytest.mark.skipif(not ROOT, reason='SCHED_FIFO needs root or an rtprio limit')
def test_controller_and_sim_threads_get_the_settings():
    """Realtime sim + controller with the pair's settings: the loop threads (each
    process's main thread: it spins the executor that runs the tick / steps) are
    SCHED_FIFO at the asked priority on the asked CPU, memory is locked, the middleware
    receive threads sit one level above, and the stats topics report the grant."""
    with ProcessGroup() as g:
        sim = g.start('lfd_sim', params={'mode': 'realtime', 'scene': 'empty',
                                         'thread_priority': 41, 'cpu_affinity': [LAST_CPU]})
        ctl = g.start('lfd_controller', params={'thread_priority': 42,
                                                'cpu_affinity': [LAST_CPU],
                                                'stats_period': 0.5})
        assert wait_until(lambda: 'tick thread:' in ctl.log_text()
                          and 'realtime loop:' in sim.log_text(), 60), \
            ctl.log_text() + sim.log_text()
        for proc, prio in ((sim, 41), (ctl, 42)):
            assert thread_sched(proc.pid, proc.pid) == ('SCHED_FIFO', prio, str(LAST_CPU))
            assert locked_kb(proc.pid) > 50_000           # the interpreter and its libraries
            rx = [tid for tid, name in _threads(proc.pid).items()
                  if name.startswith(('dds.shm.', 'dds.udp.')) and name != 'dds.shm.wdog']
            assert rx and all(thread_sched(proc.pid, t)[:2] == ('SCHED_FIFO', prio + 1)
                              for t in rx)
            others = [tid for tid, name in _threads(proc.pid).items()
                      if tid != proc.pid and tid not in rx]
            assert all(thread_sched(proc.pid, t)[0] == 'SCHED_OTHER' for t in others)
        assert 'SCHED_FIFO priority 42, CPUs ' + str(LAST_CPU) in ctl.log_text()
        assert wait_until(lambda: "'policy': 'SCHED_FIFO'" in _stats_line(ctl), 10)


@pytest.mark.skipif(not (ROOT and shutil.which('setpriv')),
                    reason='needs root and setpriv to drop the capabilities')
def test_refused_priority_and_memory_lock_warn_and_the_controller_runs_on():
    """Without CAP_SYS_NICE and CAP_IPC_LOCK (rtprio limit 0, memlock 8 MB): one warning
    per refused setting, naming it and what to do, and the tick still runs."""
    with ProcessGroup() as g:
        sim = g.start('lfd_sim', params={'mode': 'realtime', 'scene': 'empty',
                                         'thread_priority': 0, 'lock_memory': False})
        from lfd_ros.experiment.processes import node_command
        cmd = ['setpriv', '--bounding-set=-sys_nice,-ipc_lock', '--inh-caps=-all'] + \
            node_command('lfd_controller', params={'thread_priority': 50,
                                                   'lock_memory': True,
                                                   'stats_period': 0.5})
        from lfd_ros.experiment.processes import NodeProcess
        ctl = NodeProcess('controller_refused', cmd, g.env, g.log_dir)
        g.procs.append(ctl)
        assert wait_until(lambda: 'ticks=' in _stats_line(ctl)
                          and int(_stats_line(ctl).split('ticks=')[1].split()[0]) > 100, 60), \
            ctl.log_text() + sim.log_text()
        log = ctl.log_text()
        assert log.count('thread_priority 50 refused') == 1, log
        assert log.count('lock_memory refused') == 1, log
        assert 'limits.conf' in log and '--cap-add=sys_nice' in log
        assert thread_sched(ctl.pid, ctl.pid)[:2] == ('SCHED_OTHER', 0)


def test_overruns_are_counted_and_warned_about_once_per_stats_period():
    """A nominal period the 1 kHz sim cannot meet (0.2 ms): every period is an overrun;
    the warning comes once per stats period, not per tick."""
    with ProcessGroup() as g:
        g.start('lfd_sim', params={'mode': 'realtime', 'scene': 'empty',
                                   'thread_priority': 0, 'lock_memory': False})
        ctl = g.start('lfd_controller', params={'period': 0.0002, 'stats_period': 0.5,
                                                'thread_priority': 0, 'lock_memory': False})
        assert wait_until(lambda: ctl.log_text().count('overruns:') >= 3, 60), ctl.log_text()
        stats = _stats_line(ctl)
        warnings = ctl.log_text().count('overruns:')
    ticks = int(stats.split('ticks=')[1].split()[0])           # of the last stats period
    missed = float(stats.split('missed_fraction=')[1].split()[0])
    overruns = int(stats.split('overruns=')[1].split()[0])     # since the start
    # a few ticks suffice: the matter is that most of them overran (a 1 kHz sim cannot
    # feed 0.2 ms periods; on a busy machine some queued states are handled back to back,
    # which makes those periods short: 7 % of them in one loaded run)
    assert ticks >= 20 and missed > 0.5 and overruns > ticks
    wall = float(stats.split('wall_time_s=')[1].split()[0])
    assert 3 <= warnings <= wall / 0.5 + 1


def _threads(pid):
    out = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{tid}/comm', encoding='utf-8') as f:
                out[int(tid)] = f.read().strip()
        except OSError:
            pass
    return out


def _stats_line(proc):
    lines = [ln for ln in proc.log_text().splitlines() if ' stats: ' in ln]
    return lines[-1] if lines else ''
