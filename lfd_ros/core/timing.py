"""The machine's own periodic-loop floor: what a 1 kHz loop gets with neither ROS nor a
control law, only the scheduler (``time.sleep`` to absolute deadlines).

On a virtual machine whose vCPUs the host preempts, such a loop misses cycles already;
no node on that machine can beat this floor, so ``lfd-experiment`` and
``bench/bench_controller.py`` report the controller's timing beside it.

    python -m lfd_ros.ros.timing_floor [SECONDS] [--priority P] [--cpus 1,2]   # JSON

(the command line is :mod:`lfd_ros.ros.timing_floor`, which applies the real-time
settings; this module measures only).
"""
import time

import numpy as np

__all__ = ['period_summary', 'period_statistics', 'TickStats', 'measure_floor']


def period_summary(periods, nominal=1e-3):
    """Statistics of loop periods [s] against the ``nominal`` one [s]: mean [ms], p99 of
    ``|period - nominal|`` [ms], max [ms], missed (period > 1.5 nominal) count and fraction.

    These are the keys of ``/lfd/controller/stats``, the bench and the timing floor; the
    experiment report reads them. Empty ``periods`` give an empty dict.
    """
    p = np.asarray(periods, dtype=float)
    if p.size == 0:
        return {}
    late = p > 1.5 * nominal
    return {'period_mean_ms': 1e3 * float(p.mean()),
            'period_p99_jitter_ms': 1e3 * float(np.percentile(np.abs(p - nominal), 99)),
            'period_max_ms': 1e3 * float(p.max()),
            'missed': int(np.count_nonzero(late)),
            'missed_fraction': float(np.mean(late))}


def period_statistics(t, nominal=1e-3):
    """:func:`period_summary` of the periods between the times ``t`` [s], with their
    number as ``ticks``."""
    p = np.diff(np.asarray(t, dtype=float))
    return {'ticks': int(p.size), **period_summary(p, nominal)}


class TickStats:
    """Preallocated ring buffers of per-tick timings of a periodic loop, summarised on
    demand (no allocation per tick).

    Parameters
    ----------
    capacity : int
        Samples kept (older ones are overwritten).
    nominal_period : float
        Expected period [s]; jitter is ``|period - nominal|`` and a missed cycle is a
        period above ``1.5 * nominal``.
    """

    def __init__(self, capacity, nominal_period):
        self.compute = np.zeros(capacity)
        self.period = np.zeros(capacity)
        self.capacity = int(capacity)
        self.nominal = float(nominal_period)
        self.n_compute = 0
        self.n_period = 0
        self.missed = 0                  # periods above 1.5 nominal, since the start
        self._late = 1.5 * self.nominal
        self.t_last_pub = None
        self.mark_compute = 0
        self.mark_period = 0

    def add(self, compute_s, t_pub):
        """One tick: its compute time [s] and the time [s] its output went out."""
        self.compute[self.n_compute % self.capacity] = compute_s
        self.n_compute += 1
        if self.t_last_pub is not None:
            p = t_pub - self.t_last_pub
            self.period[self.n_period % self.capacity] = p
            self.n_period += 1
            if p > self._late:
                self.missed += 1
        self.t_last_pub = t_pub

    def _window(self, buf, n, start):
        lo = max(start, n - self.capacity)
        if n <= lo:
            return buf[:0]
        i0, i1 = lo % self.capacity, n % self.capacity
        if i0 < i1:
            return buf[i0:i1]
        return np.concatenate([buf[i0:], buf[:i1]])

    def summary(self, since_mark=False):
        """``ticks``, compute p50 / p99 / max [ms] and :func:`period_summary` over the
        buffer (or since the last :meth:`mark`)."""
        c = self._window(self.compute, self.n_compute,
                         self.mark_compute if since_mark else 0)
        p = self._window(self.period, self.n_period, self.mark_period if since_mark else 0)
        out = {'ticks': int(c.size)}
        if c.size:
            out['compute_p50_ms'] = 1e3 * float(np.percentile(c, 50))
            out['compute_p99_ms'] = 1e3 * float(np.percentile(c, 99))
            out['compute_max_ms'] = 1e3 * float(np.max(c))
        out.update(period_summary(p, self.nominal))
        return out

    def mark(self):
        """Start a new window for ``summary(since_mark=True)``."""
        self.mark_compute, self.mark_period = self.n_compute, self.n_period


def measure_floor(seconds=3.0, period=1e-3):
    """Run a ``1 / period`` loop on absolute deadlines for ``seconds``; its statistics."""
    n = max(int(seconds / period), 2)
    t = np.empty(n)
    step = int(round(period * 1e9))
    deadline = time.monotonic_ns()
    for i in range(n):
        deadline += step
        delay = deadline - time.monotonic_ns()
        if delay > 0:
            time.sleep(delay * 1e-9)
        t[i] = time.perf_counter()
    return period_statistics(t, period)
