"""lfd-experiment's progress (issue 22): the time-left arithmetic, and plain lines (no
carriage return, no bar) when the output is not a terminal."""
import io

import pytest

from lfd_ros.experiment.progress import (Progress, SimRate, format_duration,
                                         parse_demo_state, plain_line, remaining_wall_s,
                                         run_plan, task_plan)


def test_remaining_wall_time_is_simulated_left_over_the_rate():
    items = task_plan(n_demos=5, n_reproductions=3, realtime=True)
    assert [i[0] for i in items] == ['demonstrate'] + ['reproduce'] * 3 + ['realtime']
    # 5 demos of 10 s at 0.5 sim/wall: 100 s; 3 reproductions: 60 s; realtime 10 s at 1
    assert remaining_wall_s(items, 0.5, 10.0) == pytest.approx(100 + 60 + 10)
    # 12 s of the first phase done: 24 wall s less
    assert remaining_wall_s(items, 0.5, 10.0, done_sim_s=12.0) == pytest.approx(146.0)
    # more done than planned: that phase contributes 0, never negative
    assert remaining_wall_s(items[:1], 0.5, 10.0, done_sim_s=80.0) == 0.0


def test_sim_rate_is_sum_over_sum_with_a_prior():
    r = SimRate(prior=0.4)
    assert r.value == 0.4
    r.add(10.0, 20.0)
    r.add(30.0, 20.0)
    assert r.value == pytest.approx(40.0 / 40.0)
    r.add(-1.0, 5.0)                 # nonsense samples are ignored
    assert r.value == pytest.approx(1.0)


def test_run_plan_counts_each_tasks_reproductions():
    plan = dict(run_plan(['watering', 'drawing', 'orientation', 'constraint'], 5,
                         quick=False, realtime=True))
    assert 'orientation' not in plan               # no robot, no simulated time
    w = [i[0] for i in plan['watering']]
    assert w.count('reproduce') == 4 and w[-1] == 'realtime'   # 3 variants + generalised
    assert [i[0] for i in plan['drawing']].count('reproduce') == 2
    assert sum(u for p, u, _ in plan['constraint'] if p == 'demonstrate') == 13.0
    quick = dict(run_plan(['watering'], 2, quick=True, realtime=True))
    assert 'realtime' not in [i[0] for i in quick['watering']]


def test_format_and_parse():
    assert format_duration(42.4) == '42 s'
    assert format_duration(185) == '3 min 05 s'
    assert format_duration(3725) == '1 h 02 min'
    assert format_duration(None) == '?' and format_duration(-1) == '?'
    assert parse_demo_state('demonstrating 2/5') == (2, 5)
    assert parse_demo_state('idle') == (None, None)
    assert parse_demo_state('demonstrating x/5') == (None, None)
    assert plain_line('drawing', 'demonstrate', 2, 5, 3.25, 70, 400) == (
        '[drawing] demonstrate  2/5  3.2 s simulated  phase ~1 min 10 s left  '
        'run ~6 min 40 s left')


def test_not_a_terminal_gives_plain_lines_per_demonstration_and_learns_the_rate():
    out = io.StringIO()                               # isatty() is False
    run = Progress.plan_run([('drawing', task_plan(3, 2, realtime=False))])
    wall = [100.0]
    p = Progress('drawing', stream=out, run=run, clock=lambda: wall[0])
    p.phase('demonstrate', '3 demonstrations')
    for t, k in [(0.0, 1), (4.0, 1), (10.0, 2), (15.0, 2), (20.0, 3), (25.0, 3)]:
        p.update(t, k, 3)
    wall[0] = 150.0
    p.update(26.0, 3, 3)                             # 50 s since the line of 3/3: one more
    p.update(26.5, 3, 3)                             # and not again right after                                   # 25 simulated s in 50 wall s
    assert p.demo_seconds() == pytest.approx(10.0)     # two measured: 10 s each
    p.end()
    text = out.getvalue()
    assert '\r' not in text and '\x1b' not in text
    lines = text.splitlines()
    assert [ln for ln in lines if ' 1/3 ' in ln or ' 2/3 ' in ln or ' 3/3 ' in ln] == [
        ln for ln in lines if 'simulated' in ln]
    assert sum('simulated' in ln for ln in lines) == 4   # one per demonstration, + 1 (30 s)
    assert '3/3  6.0 s simulated' in text
    assert lines[-1].startswith('[drawing]   demonstrate done in ')
    # the phase's simulated 25 s over its wall time is the rate now; the rest of the run:
    # two reproductions of one 10 s demonstration each at that rate
    rate = run['rate'].value
    assert p.timings['demonstrate'] == 50.0 and rate == pytest.approx(26.5 / 50.0)
    p.phase('reproduce', 'K_var')
    phase_left, run_left = p.estimates(0.0)
    assert phase_left == pytest.approx(10.0 / rate)
    assert run_left == pytest.approx(20.0 / rate)


def test_a_terminal_gets_a_tqdm_bar():
    class Tty(io.StringIO):
        def isatty(self):
            return True
    out = Tty()
    p = Progress('watering', stream=out,
                 run=Progress.plan_run([('watering', task_plan(2, 1, False))]))
    p.phase('demonstrate', '2')
    p.update(0.0, 1, 2)
    p.update(3.0, 1, 2)
    assert p._bar is not None and p._bar.n == 1
    p.end()
    assert '\r' in out.getvalue() and '1/2' in out.getvalue()


def test_a_phase_without_steps_updates_from_its_first_clock():
    """A reproduction: no k/N, the simulated seconds count from the phase's first /clock;
    one plain line (its start), none per update."""
    out = io.StringIO()
    p = Progress('watering', stream=out, run=Progress.plan_run(
        [('watering', task_plan(1, 2, realtime=False))]))
    p.phase('reproduce', 'K_var')
    p.update(None)                     # no /clock yet: nothing
    for t in (12.0, 12.5, 14.0):
        p.update(t)
    p.end()
    lines = [ln for ln in out.getvalue().splitlines() if 'simulated' in ln]
    assert lines == ['[watering] reproduce  0.0 s simulated  phase ~22 s left  '
                     'run ~1 min 08 s left']
    # 9 s nominal at the 0.4 prior: 22.5 s each for this one, the other reproduction and
    # the demonstration still in the plan (it did not run here)


def test_a_new_sims_clock_from_zero_restarts_the_count():
    """The client may show the previous sim's last time before the new sim's first."""
    out = io.StringIO()
    wall = [0.0]
    p = Progress('constraint', stream=out, clock=lambda: wall[0],
                 run=Progress.plan_run([('constraint', task_plan(2, 0, False))]))
    p.phase('demonstrate', '2')
    p.update(40.0, 1, 2)          # stale: the previous sim's time
    p.update(0.5, 1, 2)           # the new sim's
    wall[0] = 31.0
    p.update(6.5, 1, 2)
    assert '1/2  6.0 s simulated' in out.getvalue()
