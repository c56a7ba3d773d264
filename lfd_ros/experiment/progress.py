"""lfd-experiment's progress: a live tqdm bar per phase in a terminal, plain lines
otherwise (CI, logs), and the estimated time left of the phase and of the whole run.

The estimate (pure functions, tested): each phase's simulated duration (the plan's:
demonstrations x a demonstration's simulated seconds, one reproduction per variant)
divided by the measured simulated-per-wall ratio of the lockstep phases so far (a prior
until one has run); the realtime check runs at 1.0 by construction. A demonstration's
simulated length is the task's nominal one until the first has been measured, then the
mean of those measured.
"""
import sys
import time

__all__ = ['NOMINAL_DEMO_S', 'PRIOR_SIM_PER_WALL', 'Progress', 'SimRate', 'format_duration',
           'parse_demo_state', 'plain_line', 'remaining_wall_s', 'run_plan', 'task_plan']

#: simulated length of one demonstration [s] per task, before one is measured (the
#: full plans; lfd-experiment --quick's are shorter and measured after the first)
NOMINAL_DEMO_S = {'watering': 9.0, 'drawing': 22.0, 'drawing_tilted': 12.0, 'wiping': 15.0,
                  'constraint': 16.0}
DEFAULT_DEMO_S = 15.0
#: a plain progress line at least this often [s wall] (besides one per step)
PLAIN_PERIOD_S = 30.0
#: simulated seconds per wall second of a lockstep phase before one is measured
PRIOR_SIM_PER_WALL = 0.4


def format_duration(seconds):
    """'1 h 02 min', '3 min 05 s', '42 s', or '?' (None or negative)."""
    if seconds is None or seconds != seconds or seconds < 0:
        return '?'
    s = int(round(seconds))
    if s >= 3600:
        return f'{s // 3600} h {s % 3600 // 60:02d} min'
    if s >= 60:
        return f'{s // 60} min {s % 60:02d} s'
    return f'{s} s'


class SimRate:
    """Simulated seconds per wall second, accumulated over the lockstep phases that ran
    (sum of simulated over sum of wall), ``prior`` until any has."""

    def __init__(self, prior=PRIOR_SIM_PER_WALL):
        self.prior = float(prior)
        self.sim_s = 0.0
        self.wall_s = 0.0

    def add(self, sim_s, wall_s):
        if sim_s > 0 and wall_s > 0:
            self.sim_s += float(sim_s)
            self.wall_s += float(wall_s)

    @property
    def value(self):
        return self.sim_s / self.wall_s if self.wall_s > 0.5 else self.prior


def task_plan(n_demos, n_reproductions, realtime=True):
    """The phases of a robot task as ``[(phase, demonstrations' worth, lockstep?)]``: the
    demonstrations, one item per reproduction (a reproduction lasts about one
    demonstration), and the realtime check (one more, on the wall clock)."""
    items = [('demonstrate', float(n_demos), True)]
    items += [('reproduce', 1.0, True)] * int(n_reproductions)
    if realtime:
        items.append(('realtime', 1.0, False))
    return items


def run_plan(tasks, n_demos, quick, realtime):
    """``[(task, task_plan)]`` of an lfd-experiment call over ``tasks`` (registered task
    names; a task without the robot and not the constraint group contributes nothing)."""
    from lfd_ros.tasks import get_task
    out = []
    for name in tasks:
        spec = get_task(name)
        if spec.robot:
            n_rep = len(spec.variants) + (spec.generalisation is not None)
            out.append((name, task_plan(n_demos, n_rep, realtime and not quick
                                        and bool(spec.main_variant))))
        elif name == 'constraint':   # drawing (maybe reused), tilted x2, 3 tilted, wiping x2
            out.append((name, [('demonstrate', float(n_demos), True)]
                        + [('reproduce', 1.0, True)] * 2
                        + [('demonstrate', 3.0, True), ('demonstrate', float(n_demos), True)]
                        + [('reproduce', 1.0, True)] * 2))
    return out


def remaining_wall_s(items, sim_per_wall, demo_s, done_sim_s=0.0):
    """Wall seconds left for ``items`` (``[(phase, demonstrations' worth, lockstep?)]``,
    the first being the one under way with ``done_sim_s`` of it simulated), a
    demonstration lasting ``demo_s`` simulated seconds: lockstep phases at
    ``sim_per_wall``, wall-clock phases at 1."""
    total = 0.0
    for i, (_, units, lockstep) in enumerate(items):
        left = max(units * demo_s - (done_sim_s if i == 0 else 0.0), 0.0)
        total += left / (sim_per_wall if lockstep else 1.0)
    return total


def parse_demo_state(text):
    """(k, N) of lfd_demonstrator's state ``'demonstrating k/N'``, else (None, None)."""
    if not text or not text.startswith('demonstrating '):
        return None, None
    try:
        k, n = text.split(' ', 1)[1].split('/', 1)
        return int(k), int(n)
    except ValueError:
        return None, None


def plain_line(task, phase, k=None, n=None, sim_s=None, phase_left=None, run_left=None):
    """The non-terminal progress line: one line, no carriage return."""
    parts = [f'[{task}] {phase}']
    if k is not None and n:
        parts.append(f'{k}/{n}')
    if sim_s is not None:
        parts.append(f'{sim_s:.1f} s simulated')
    if phase_left is not None:
        parts.append(f'phase ~{format_duration(phase_left)} left')
    if run_left is not None:
        parts.append(f'run ~{format_duration(run_left)} left')
    return '  '.join(parts)


class Progress:
    """One task's progress: a line per phase (``phase``/``note``/``end``, the wall time
    of each in ``timings``) and, while a phase runs, ``update`` from the experiment's
    waits: a tqdm bar in a terminal, a plain line per step (demonstration k of N)
    otherwise.

    ``run`` (shared by the tasks of one ``lfd-experiment`` call, see
    :meth:`plan_run`) holds the rest of the run's phases for the whole run's estimate.
    """

    def __init__(self, task, stream=None, run=None, clock=time.monotonic):
        self.task = task
        self.clock = clock                  # wall clock [s] (a test's own)
        self.stream = sys.stdout if stream is None else stream
        self.t0 = self.clock()
        self.timings = {}
        self._phase = None
        self._start = None
        self._bar = None
        self._step = None
        self._step_sim0 = self._sim0 = self._sim_last = None
        self._demo_s = []
        self._broken = False
        self._last_line = -float('inf')     # wall time of the last plain progress line
        self.run = run if run is not None else {'rate': SimRate(), 'items': []}

    @staticmethod
    def plan_run(tasks):
        """The shared run state for ``tasks``: ``[(task, [(phase, sim s, lockstep)])]``."""
        return {'rate': SimRate(), 'items': [(t, list(items)) for t, items in tasks]}

    # -------------------------------------------------------------- estimates
    def _tty(self):
        return bool(getattr(self.stream, 'isatty', lambda: False)())

    def demo_seconds(self):
        """A demonstration's simulated length: the measured mean, else the nominal."""
        if self._demo_s:
            return sum(self._demo_s) / len(self._demo_s)
        return NOMINAL_DEMO_S.get(self.task, DEFAULT_DEMO_S)

    def estimates(self, done_sim_s=0.0):
        """(phase's wall s left or None, run's wall s left) with the current rate."""
        rate = self.run['rate'].value
        phase_left, run_left = None, 0.0
        for task, items in self.run['items']:
            demo_s = (self.demo_seconds() if task == self.task
                      else NOMINAL_DEMO_S.get(task, DEFAULT_DEMO_S))
            for it in items:
                if task == self.task and it[0] == self._phase and phase_left is None:
                    phase_left = remaining_wall_s([it], rate, demo_s, done_sim_s)
                    run_left += phase_left
                else:
                    run_left += remaining_wall_s([it], rate, demo_s)
        return phase_left, run_left

    # -------------------------------------------------------------- phases
    def phase(self, name, what=''):
        self.end()
        self._phase, self._start = name, self.clock()
        self._step = self._step_sim0 = self._sim0 = self._sim_last = None
        print(f'[{self.task}] {name}: {what}', file=self.stream, flush=True)

    def note(self, msg):
        text = f'[{self.task}]   {msg}'
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def update(self, sim_time, k=None, n=None):
        """The phase is at simulated time ``sim_time`` [s] (the sim's clock, None if not
        known yet), on step ``k`` of ``n`` (demonstration k of N, from 1)."""
        if self._phase is None or sim_time is None or self._broken:
            return
        try:
            self._update(sim_time, k, n)
        except Exception as exc:  # noqa: BLE001 - a display never aborts the experiment
            self._broken = True
            print(f'[{self.task}]   progress display off: {exc!r}', file=self.stream,
                  flush=True)

    def _update(self, sim_time, k, n):
        if self._sim0 is None or sim_time < self._sim_last:
            # the first clock of the phase, or a new sim's (its time starts from 0; the
            # client may have shown the previous sim's last time first)
            self._sim0 = sim_time
            if self._step_sim0 is not None:
                self._step_sim0 = sim_time
        self._sim_last = sim_time
        new_step = k != self._step or self._step_sim0 is None
        if new_step:
            if self._step is not None and self._phase == 'demonstrate':
                self._demo_s.append(max(sim_time - self._step_sim0, 0.0))
            self._step, self._step_sim0 = k, sim_time
        sim_s = max(sim_time - self._step_sim0, 0.0)
        phase_left, run_left = self.estimates(max(sim_time - self._sim0, 0.0))
        if self._tty():
            self._draw_bar(k, n, sim_s, phase_left, run_left)
        elif new_step or self.clock() - self._last_line >= PLAIN_PERIOD_S:
            # plain: a line per step and every PLAIN_PERIOD_S, never a carriage return
            self._last_line = self.clock()
            print(plain_line(self.task, self._phase, k, n, sim_s, phase_left, run_left),
                  file=self.stream, flush=True)

    def _draw_bar(self, k, n, sim_s, phase_left, run_left):
        from tqdm import tqdm
        if self._bar is None:
            self._bar = tqdm(total=n or None, desc=f'[{self.task}] {self._phase}',
                             file=self.stream, leave=False, dynamic_ncols=True,
                             bar_format='{desc} {n_fmt}/{total_fmt} |{bar}| {postfix}')
        if n and k is not None and self._bar.n != k:
            self._bar.n = k
        self._bar.set_postfix_str(
            f'{sim_s:.1f} s simulated, phase ~{format_duration(phase_left)}, run '
            f'~{format_duration(run_left)} left', refresh=True)

    def end(self):
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self._phase is not None:
            dt = self.clock() - self._start
            self.timings[self._phase] = round(self.timings.get(self._phase, 0.0) + dt, 3)
            own = next((items for task, items in self.run['items'] if task == self.task), [])
            for i, (name, _, lockstep) in enumerate(own):
                if name == self._phase:      # done: off the run's plan
                    if lockstep and self._sim0 is not None:   # the measured rate
                        self.run['rate'].add(self._sim_last - self._sim0, dt)
                    del own[i]
                    break
            print(f'[{self.task}]   {self._phase} done in {dt:.1f} s', file=self.stream,
                  flush=True)
            self._phase = None
