"""csrc/reference.c against its specification, lfd_ros.core.control.setpoints / .watchdog /
.reference: the C and the Python driven with the same seeded random inputs (restamped,
dropped, replaced and late stamps, gaps, pushes past capacity, samples before, inside and
past the setpoints, resets, holds, watchdog expiry, arrival timing), every output, status,
internal array and counter compared after every track call and every Reference tick.
The structs are mirrored with ctypes (their sizes checked against the C's)."""
import ctypes as C
import math

import numpy as np
import pytest
from cbuild import build

from lfd_ros.core.control.reference import ArrivalPlacer, Reference
from lfd_ros.core.control.setpoints import (ACCEPTED, DROPPED, REPLACED, RESTAMPED,
                                            LatestBefore, SetpointTrack)
from lfd_ros.core.control.watchdog import StreamWatchdog

TOL = 1e-12
CAP, MAXS, LCAP = 64, 36, 64        # LFD_TRACK_CAPACITY, LFD_TRACK_MAX_SIZE, LFD_LATEST_CAPACITY
STATUS = {ACCEPTED: 0, REPLACED: 1, RESTAMPED: 2, DROPPED: 3}
COUNTS = ('setpoints_pose', 'setpoints_frame', 'restamped_setpoints', 'dropped_setpoints',
          'late_setpoints', 'late_frames', 'watchdog_trips', 'wrench_timeouts',
          'frame_timeouts')
K0 = np.diag([600.0, 600, 600, 15, 15, 15])
D = C.c_double
VEC = C.c_double * MAXS


class Track(C.Structure):
    _fields_ = [('size', C.c_int), ('vsize', C.c_int), ('quaternion', C.c_int),
                ('capacity', C.c_int), ('max_extrapolation', D), ('max_gap', D),
                ('stamp_tolerance', D), ('n', C.c_int), ('anchored', C.c_int),
                ('moving', C.c_int), ('t', D * (CAP + 1)), ('v', VEC * (CAP + 1)),
                ('rate', VEC * CAP), ('accel', VEC * CAP), ('step', C.c_ubyte * CAP),
                ('held', VEC), ('value', VEC), ('velocity', VEC), ('acceleration', VEC)]


class Latest(C.Structure):
    _fields_ = [('dim', C.c_int), ('capacity', C.c_int), ('min_age', D),
                ('stamp_tolerance', D), ('i', C.c_int), ('n', C.c_int), ('newest', C.c_int),
                ('has_last_stamp', C.c_int), ('last_stamp', D), ('t', D * LCAP),
                ('v', VEC * LCAP)]


class Watchdog(C.Structure):
    _fields_ = [('timeout', D), ('active', C.c_int), ('known_until', D)]


class Placer(C.Structure):
    _fields_ = [('ramp', D), ('has_last', C.c_int * 4), ('last', D * 4)]


class Ref(C.Structure):
    _fields_ = ([(name, Track) for name in ('pos', 'quat', 'wrench', 'k', 'frame')]
                + [('arrival', C.c_int), ('placer', Placer)]
                + [(name, Watchdog) for name in ('pose_watch', 'wrench_watch', 'frame_watch')]
                + [(name, C.c_int64) for name in COUNTS] + [('frame_out', D * 4)])


@pytest.fixture(scope='module')
def lib():
    lib = build(['reference.c'])
    P = C.c_void_p
    sigs = {
        'lfd_track_init': (C.c_int, [P, C.c_int, C.c_int, C.c_int, D, D, D]),
        'lfd_track_reset': (None, [P, P]),
        'lfd_track_push': (C.c_int, [P, D, P, D]),
        'lfd_track_newest_stamp': (C.c_int, [P, P]),
        'lfd_track_sample': (C.c_int, [P, D]),
        'lfd_latest_before_init': (C.c_int, [P, C.c_int, C.c_int, D, D]),
        'lfd_latest_before_push': (None, [P, D, P]),
        'lfd_latest_before_get': (P, [P, D]),
        'lfd_latest_before_newest_stamp': (D, [P]),
        'lfd_watchdog_init': (None, [P, D]),
        'lfd_watchdog_feed': (None, [P, D, D]),
        'lfd_watchdog_expired': (C.c_int, [P, D]),
        'lfd_watchdog_stop': (None, [P]),
        'lfd_arrival_placer_init': (None, [P, D]),
        'lfd_arrival_place': (D, [P, C.c_int, D]),
        'lfd_reference_init': (None, [P, P, P, C.c_int, D, D, D, D, D, P]),
        'lfd_reference_set_timeout': (None, [P, D]),
        'lfd_reference_push_pose': (C.c_int, [P, D, P, P, D]),
        'lfd_reference_push_wrench': (None, [P, D, P, D]),
        'lfd_reference_push_frame': (None, [P, D, P, D]),
        'lfd_reference_push_stiffness': (None, [P, P, D]),
        'lfd_reference_hold': (None, [P, P, P]),
        'lfd_reference_reset_frame': (None, [P, P]),
        'lfd_reference_expire': (C.c_int, [P, D, P, P, P]),
        'lfd_reference_sample': (C.c_int, [P, D, P, P]),
    }
    for name, (res, args) in sigs.items():
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
    for name in ('track', 'latest_before', 'watchdog', 'arrival_placer', 'reference'):
        getattr(lib, f'lfd_{name}_sizeof').restype = C.c_size_t
    return lib


def ptr(a):
    """A float64 array as a C pointer argument (the argument keeps the array alive), or
    None for NULL."""
    return None if a is None else f64(a).ctypes


def f64(x):
    return np.ascontiguousarray(x, dtype=np.float64)


def close(c, py, what):
    """c == py to TOL, NaN matching NaN and inf matching inf."""
    c, py = np.asarray(c, dtype=float), np.asarray(py, dtype=float)
    assert c.shape == py.shape, what
    if ((c == py) | ((c != c) & (py != py))).all():       # the usual case: bitwise equal
        return
    with np.errstate(invalid='ignore'):
        ok = (c == py) | (np.abs(c - py) <= TOL) | (np.isnan(c) & np.isnan(py))
    if not ok.all():
        np.testing.assert_allclose(c, py, rtol=0, atol=TOL, equal_nan=True, err_msg=what)


def track_views(c):
    """Live numpy views of a C track's arrays."""
    return {name: np.ctypeslib.as_array(getattr(c, name))
            for name in ('t', 'v', 'rate', 'accel', 'step', 'held', 'value', 'velocity',
                         'acceleration')}


def track_state(c, py, views=None):
    """(C, Python) flat vectors of every attribute of a track, and its flags."""
    n, s, vs = py.n, c.size, c.vsize
    v = views or track_views(c)
    cs = np.concatenate((v['t'][:n], v['v'][:n, :s].ravel(), v['rate'][:n, :vs].ravel(),
                         v['accel'][:n, :vs].ravel(), v['step'][:n], v['held'][:s],
                         v['value'][:s], v['velocity'][:vs], v['acceleration'][:vs]))
    ps = np.concatenate((py.t[:n], py.v[:n].ravel(), py.rate[:n].ravel(),
                         py.accel[:n].ravel(), py.step[:n], py.held.ravel(), py.value.ravel(),
                         py.velocity.ravel(), py.acceleration.ravel()))
    return cs, ps, (c.n, bool(c.anchored), bool(c.moving)), (n, py.anchored, py._moving)


def check_track(c, py, what, views=None):
    """Every attribute of the C track against the Python one."""
    cs, ps, cf, pf = track_state(c, py, views)
    assert cf == pf, what
    close(cs, ps, what)


def test_struct_mirrors_match_the_c_layout(lib):
    assert lib.lfd_track_sizeof() == C.sizeof(Track)
    assert lib.lfd_latest_before_sizeof() == C.sizeof(Latest)
    assert lib.lfd_watchdog_sizeof() == C.sizeof(Watchdog)
    assert lib.lfd_arrival_placer_sizeof() == C.sizeof(Placer)
    assert lib.lfd_reference_sizeof() == C.sizeof(Ref)


def test_invalid_track_parameters_are_refused(lib):
    tr = Track()
    assert lib.lfd_track_init(C.byref(tr), 3, 1, 64, 0.02, 0.1, 1.0) == -1   # quaternion (3,)
    assert lib.lfd_track_init(C.byref(tr), 3, 0, 3, 0.02, 0.1, 1.0) == -1    # capacity < 4
    assert lib.lfd_track_init(C.byref(tr), 3, 0, CAP + 1, 0.02, 0.1, 1.0) == -1
    assert lib.lfd_track_init(C.byref(tr), 37, 0, 64, 0.02, 0.1, 1.0) == -1
    for shape, q in (((3,), True), ((3,), False)):
        with pytest.raises(ValueError):
            SetpointTrack(shape, quaternion=q, capacity=3)


# -- random inputs ------------------------------------------------------------------------

def random_stamp(rng, clock, newest, max_gap):
    """A stamp of a random kind relative to the clock and the newest stamp."""
    base = clock if newest is None else newest
    kind = rng.choice(['ahead', 'ahead', 'ahead', 'next', 'next', 'late', 'zero', 'negative',
                       'far', 'older', 'equal', 'gap'])
    return {'ahead': lambda: clock + rng.uniform(0.0, 0.03),
            'next': lambda: base + rng.uniform(0.0005, 0.012),
            'late': lambda: clock - rng.uniform(0.0, 0.02),
            'zero': lambda: 0.0,
            'negative': lambda: -rng.uniform(0.0, 5.0),
            'far': lambda: clock + rng.choice([-1.0, 1.0]) * rng.uniform(1.0001, 100.0),
            'older': lambda: base - rng.uniform(0.0005, 0.05),
            'equal': lambda: base,
            'gap': lambda: base + max_gap + rng.uniform(1e-6, 0.2)}[kind]()


def random_quat(rng, prev):
    """Near the previous one (sometimes with the sign flipped), or anywhere; not unit."""
    if prev is not None and rng.random() < 0.7:
        q = prev + rng.normal(scale=0.05, size=4)
        return q * rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 2.0)
    return rng.normal(size=4)


def random_value(rng, shape, quaternion, prev):
    if quaternion:
        return random_quat(rng, prev)
    if prev is not None and rng.random() < 0.7:
        return prev + rng.normal(scale=0.01, size=shape)
    return rng.normal(scale=rng.choice([0.1, 1.0, 100.0]), size=shape)


def random_sample_time(rng, clock, track, max_extrapolation):
    """Before, inside (also exactly at a stamp) or past the setpoints."""
    n = track.n
    if n == 0 or rng.random() < 0.2:
        return clock + rng.uniform(-0.01, 0.01)
    t0, t1 = float(track.t[0]), float(track.t[n - 1])
    kind = rng.choice(['before', 'inside', 'inside', 'inside', 'stamp', 'extrapolate',
                       'limit', 'beyond', 'newest'])
    return {'before': lambda: t0 - rng.uniform(0.0, 0.01),
            'inside': lambda: rng.uniform(t0, t1),
            'stamp': lambda: float(track.t[rng.integers(n)]),
            'extrapolate': lambda: t1 + rng.uniform(0.0, max_extrapolation),
            'limit': lambda: t1 + max_extrapolation,
            'beyond': lambda: t1 + max_extrapolation + rng.uniform(1e-9, 0.05),
            'newest': lambda: t1}[kind]()


TRACK_CASES = [
    # shape, quaternion, capacity, max_extrapolation, max_gap, seed
    ((3,), False, 64, 0.02, 0.1, 0),
    ((3,), False, 8, 0.02, 0.1, 1),
    ((4,), True, 64, 0.02, 0.1, 2),
    ((4,), True, 5, 0.05, 0.02, 3),
    ((6,), False, 16, 0.0, 0.1, 4),
    ((6, 6), False, 64, 0.0, 0.1, 5),
    ((6, 6), False, 4, 0.03, 0.05, 6),
]


@pytest.mark.parametrize('shape, quaternion, capacity, max_ex, max_gap, seed', TRACK_CASES)
def test_track_matches_python_on_random_sequences(lib, shape, quaternion, capacity, max_ex,
                                                  max_gap, seed):
    rng = np.random.default_rng(seed)
    size = int(np.prod(shape))
    py = SetpointTrack(shape, quaternion=quaternion, capacity=capacity, max_extrapolation=max_ex,
                       max_gap=max_gap, stamp_tolerance=1.0)
    c = Track()
    assert lib.lfd_track_init(C.byref(c), size, int(quaternion), capacity, max_ex, max_gap,
                              1.0) == 0
    check_track(c, py, 'init')
    clock, prev, seen = (0.2 if seed % 2 else 10.0), None, set()
    for k in range(350):
        clock += rng.choice([0.0, 0.001, 0.001, 0.0005, rng.uniform(0.0, 0.05)])
        a = rng.random()
        what = f'step {k}'
        if a < 0.5:
            stamp = random_stamp(rng, clock, py.newest_stamp, max_gap)
            prev = value = random_value(rng, shape, quaternion, prev)
            status = py.push(stamp, value, clock)
            seen.add(status)
            assert lib.lfd_track_push(C.byref(c), stamp, ptr(value), clock) == \
                STATUS[status], what
            s = D()
            has = lib.lfd_track_newest_stamp(C.byref(c), C.byref(s))
            assert (s.value if has else None) == py.newest_stamp, what
        elif a < 0.96:
            t = random_sample_time(rng, clock, py, max_ex)
            py.sample(t)
            assert lib.lfd_track_sample(C.byref(c), t) == 0, what
        else:
            prev = value = random_value(rng, shape, quaternion, None)
            py.reset(value)
            lib.lfd_track_reset(C.byref(c), ptr(value))
        check_track(c, py, what)
    assert seen == set(STATUS)                         # every status came up


def test_track_boundaries_are_the_pythons(lib):
    """Binary-exact stamps at the rules' boundaries: a stamp exactly stamp_tolerance from
    the clock is used, one ulp further is restamped; a zero stamp within tolerance of the
    clock is restamped; a gap of exactly max_gap is a ramp, one ulp longer a step; an
    extrapolation of exactly max_extrapolation moves, one ulp longer holds."""
    up = lambda x: float(np.nextafter(x, np.inf))  # noqa: E731
    v = [np.array([0.0, 1.0, 2.0]), np.array([1.0, -1.0, 0.5]), np.array([3.0, 0.0, 0.0])]
    seqs = [
        [('push', 0.0, 0, 0.5), ('push', 0.0, 1, 0.5), ('sample', 0.5)],
        [('push', 10.0, 0, 10.0), ('push', 10.125, 1, 10.0), ('sample', 10.0625),
         ('sample', 10.1875), ('sample', up(10.1875)), ('push', up(10.25), 2, 10.0),
         ('sample', 10.2), ('sample', 10.3), ('push', 11.0, 0, 10.0),
         ('push', up(11.0), 1, 10.0), ('push', 12.0, 1, 11.0), ('push', 12.0, 2, 11.0)],
        [('push', 10.0, 0, 10.0), ('push', up(10.125), 1, 10.0), ('sample', 10.0625),
         ('sample', 10.2)],
    ]
    for seq in seqs:
        py = SetpointTrack((3,), capacity=8, max_extrapolation=0.0625, max_gap=0.125,
                           stamp_tolerance=1.0)
        c = Track()
        lib.lfd_track_init(C.byref(c), 3, 0, 8, 0.0625, 0.125, 1.0)
        for op in seq:
            if op[0] == 'push':
                _, stamp, j, t_now = op
                assert lib.lfd_track_push(C.byref(c), stamp, ptr(v[j]), t_now) == \
                    STATUS[py.push(stamp, v[j], t_now)], op
            else:
                py.sample(op[1])
                lib.lfd_track_sample(C.byref(c), op[1])
            check_track(c, py, str(op))


# -- LatestBefore, the watchdog, the placer -------------------------------------------------

@pytest.mark.parametrize('capacity, min_age, seed', [(8, 0.0005, 0), (3, 0.0, 1), (1, 0.002, 2)])
def test_latest_before_matches_python(lib, capacity, min_age, seed):
    rng = np.random.default_rng(seed)
    py = LatestBefore(6, capacity=capacity, min_age=min_age, stamp_tolerance=1.0)
    c = Latest()
    assert lib.lfd_latest_before_init(C.byref(c), 6, capacity, min_age, 1.0) == 0
    clock = 5.0
    for k in range(400):
        clock += 0.001
        if rng.random() < 0.5:
            stamp = rng.choice([clock - 0.001, clock, clock - rng.uniform(0, 0.01), 0.0,
                                clock + rng.uniform(-3.0, 3.0)])
            value = rng.normal(size=6)
            py.push(stamp, value)
            lib.lfd_latest_before_push(C.byref(c), stamp, ptr(value))
        t = clock + rng.choice([0.0, 0.0, -0.0005, rng.uniform(-0.01, 0.01)])
        got, p = py.get(t), lib.lfd_latest_before_get(C.byref(c), t)
        if got is None:
            assert p is None
        else:
            close(np.ctypeslib.as_array((D * 6).from_address(p)), got, f'step {k}')
        assert (c.last_stamp if c.has_last_stamp else None) == py.last_stamp
        assert lib.lfd_latest_before_newest_stamp(C.byref(c)) == py.newest_stamp()


def test_watchdog_and_placer_match_python(lib):
    rng = np.random.default_rng(7)
    py, c = StreamWatchdog(0.125), Watchdog()
    lib.lfd_watchdog_init(C.byref(c), 0.125)
    for _ in range(300):
        t = rng.uniform(0.0, 3.0)
        a = rng.random()
        if a < 0.4:
            place = t + rng.uniform(-0.2, 0.2)
            py.feed(t, place)
            lib.lfd_watchdog_feed(C.byref(c), t, place)
        elif a < 0.5:
            py.stop()
            lib.lfd_watchdog_stop(C.byref(c))
        assert lib.lfd_watchdog_expired(C.byref(c), t) == py.expired(t)
        assert bool(c.active) == py.active
        assert (c.known_until if py.known_until is not None else None) == py.known_until
    # binary-exact boundary: 0.125 s past is not stale, one ulp more is
    lib.lfd_watchdog_feed(C.byref(c), 1.25, 1.5)
    assert not lib.lfd_watchdog_expired(C.byref(c), 1.625)
    assert lib.lfd_watchdog_expired(C.byref(c), np.nextafter(1.625, 2.0))
    pp, cp = ArrivalPlacer(0.01), Placer()
    lib.lfd_arrival_placer_init(C.byref(cp), 0.01)
    keys = ['pose', 'wrench', 'frame', 'k']
    t = 1.0
    for _ in range(400):
        t += rng.choice([0.0, 0.001, 0.01, 0.03, -0.05])        # bursts and clock jumps back
        key = int(rng.integers(4))
        assert lib.lfd_arrival_place(C.byref(cp), key, t) == pp.place(keys[key], t)
    assert math.isnan(lib.lfd_arrival_place(C.byref(cp), 4, t))


# -- Reference -----------------------------------------------------------------------------

class Pair:
    """A Python Reference and its C port, driven together and compared after every call."""

    def __init__(self, lib, frame, frame_default=None, **kw):
        self.lib = lib
        self.py = Reference(K0, frame.copy(), frame_default=frame_default, **kw)
        self.c = Ref()
        p = dict(arrival=False, arrival_ramp=0.01, max_extrapolation=0.02, max_gap=0.1,
                 stamp_tolerance=1.0, timeout=0.1)
        p.update(kw)
        lib.lfd_reference_init(C.byref(self.c), ptr(K0), ptr(frame),
                               int(p['arrival']), p['arrival_ramp'], p['max_extrapolation'],
                               p['max_gap'], p['stamp_tolerance'], p['timeout'],
                               ptr(frame_default))
        self.views = {name: track_views(getattr(self.c, name))
                      for name in ('pos', 'quat', 'wrench', 'k', 'frame')}
        self.check('init')

    def call(self, name, *args):
        """Python method name(*args) and lfd_reference_<name>(ref, *args)."""
        res = getattr(self.py, name)(*args)
        cargs = [ptr(a) if isinstance(a, np.ndarray) else a for a in args]
        return res, getattr(self.lib, 'lfd_reference_' + name)(C.byref(self.c), *cargs)

    def check(self, what):
        py, c = self.py, self.c
        cs, ps = [np.ctypeslib.as_array(c.frame_out)], [py.frame_out]
        for name in ('pos', 'quat', 'wrench', 'k', 'frame'):
            cv, pv, cf, pf = track_state(getattr(c, name), getattr(py, name), self.views[name])
            assert cf == pf, f'{what}: {name}'
            cs.append(cv)
            ps.append(pv)
        for name in ('pose_watch', 'wrench_watch', 'frame_watch'):
            w, pw = getattr(c, name), getattr(py, name)
            assert (bool(w.active), w.timeout) == (pw.active, pw.timeout), f'{what}: {name}'
            if pw.known_until is not None:
                cs.append([w.known_until])
                ps.append([pw.known_until])
        assert [getattr(c, k) for k in COUNTS] == [py.counts[k] for k in COUNTS], what
        self.py_state = np.concatenate(ps)
        close(np.concatenate(cs), self.py_state, what)


POSE_FAULTS = ('position', 'quaternion', 'zero quaternion', 'stamp', 'inf stamp', 't_now')


def drive(pair, rng, steps, inject=None, clock=20.0):
    """Random ticks: setpoint streams that start, stop and stall, holds, frame resets,
    timeout changes; every tick expires and samples. inject: (step, kind) of one
    non-finite input."""
    py = pair.py
    streaming, q, fq = True, None, None
    for k in range(steps):
        what = f'step {k}'
        clock += rng.choice([0.001, 0.001, 0.001, 0.002, rng.uniform(0.0, 0.3)])
        if rng.random() < 0.03:
            streaming = not streaming
        bad = inject[1] if inject is not None and inject[0] == k else None
        nan = float('nan')
        if (streaming and rng.random() < 0.4) or bad in POSE_FAULTS:
            stamp = random_stamp(rng, clock, py.pos.newest_stamp, 0.1)
            pos = rng.normal(scale=0.01, size=3) + 0.3
            q = random_quat(rng, q)
            if bad == 'position':
                pos[1] = nan
            elif bad == 'quaternion':
                q = np.array([nan, 0.0, 0.0, 1.0])
            elif bad == 'zero quaternion':
                q = np.zeros(4)
            elif bad == 'stamp':
                stamp = nan
            elif bad == 'inf stamp':
                stamp = float('inf')
            t_now = nan if bad == 't_now' else clock
            started, cs = pair.call('push_pose', stamp, pos, q, t_now)
            assert cs == int(started), what
        if (streaming and rng.random() < 0.2) or bad == 'wrench':
            w = rng.normal(size=6)
            if bad == 'wrench':
                w[4] = float('inf')
            pair.call('push_wrench', random_stamp(rng, clock, py.wrench.newest_stamp, 0.1),
                      w, clock)
        if streaming and rng.random() < 0.15:
            fq = random_quat(rng, fq)
            pair.call('push_frame', random_stamp(rng, clock, py.frame.newest_stamp, 0.1), fq,
                      clock)
        if rng.random() < 0.1 or bad == 'stiffness':
            kk = K0 + np.diag(rng.uniform(-5.0, 5.0, 6))
            if bad == 'stiffness':
                kk[2, 3] = nan
            pair.call('push_stiffness', kk, clock)
        a = rng.random()
        if a < 0.02:
            pair.call('hold', rng.normal(size=3), rng.normal(size=4))
        elif a < 0.04:
            pair.call('reset_frame', rng.normal(size=4))
        elif a < 0.05:
            pair.call('set_timeout', float(rng.choice([0.02, 0.05, 0.1, 0.3])))
        mp, mq = rng.normal(size=3), rng.normal(size=4)
        out = np.zeros(1)
        tripped = py.expire(clock, mp, mq)
        ct = pair.lib.lfd_reference_expire(C.byref(pair.c), clock, ptr(mp), ptr(mq), ptr(out))
        assert ct == (tripped is not None), what
        if tripped is not None:
            close(out[0], tripped, what + ': tripped')
        t = nan if bad == 'sample' else clock + rng.choice([0.0, 0.0, rng.uniform(-0.02, 0.04)])
        twist, acc = np.full(6, 7.0), np.full(6, 7.0)
        pyt, pya = twist.copy(), acc.copy()
        py.sample(t, pyt, pya)
        pick = rng.random()                       # twist / accel passed or not
        assert pair.lib.lfd_reference_sample(
            C.byref(pair.c), t, ptr(twist) if pick < 0.8 else None,
            ptr(acc) if pick > 0.2 else None) == 0, what
        if pick < 0.8:
            close(twist, pyt, what + ': twist')
        if pick > 0.2:
            close(acc, pya, what + ': accel')
        pair.check(what + ' tick')
        if bad is not None and bad != 'inf stamp' and not (bad == 'stamp' and py.arrival):
            # it reached the state (an inf stamp is restamped; arrival timing ignores stamps)
            assert not np.isfinite(pair.py_state).all(), what


REF_CASES = [
    dict(seed=0),
    dict(seed=1, timeout=0.02),
    dict(seed=2, max_extrapolation=0.0, max_gap=0.03),
    dict(seed=3, arrival=True),
    dict(seed=4, arrival=True, arrival_ramp=0.004, timeout=0.03),
    dict(seed=5, stamp_tolerance=0.05, max_extrapolation=0.05, frame_default=True),
    dict(seed=6, clock=0.1),
]


@pytest.mark.parametrize('case', REF_CASES, ids=[str(c['seed']) for c in REF_CASES])
def test_reference_matches_python_on_random_sequences(lib, case):
    case = dict(case)
    rng = np.random.default_rng(case.pop('seed'))
    frame = rng.normal(size=4)
    frame /= np.linalg.norm(frame)
    if case.pop('frame_default', None):
        case['frame_default'] = rng.normal(size=4)
    clock = case.pop('clock', 20.0)
    pair = Pair(lib, frame, **case)
    drive(pair, rng, 300, clock=clock)
    counts = pair.py.counts
    # the sequences reached the branches they are meant to test
    assert counts['setpoints_pose'] > 50 and counts['setpoints_frame'] > 10
    assert counts['watchdog_trips'] and counts['wrench_timeouts'] and counts['frame_timeouts']
    if not case.get('arrival'):
        assert counts['restamped_setpoints'] and counts['dropped_setpoints']
        assert counts['late_setpoints'] and counts['late_frames']


@pytest.mark.parametrize('kind', ['position', 'quaternion', 'zero quaternion', 'stamp',
                                  'inf stamp', 't_now', 'wrench', 'stiffness', 'sample'])
@pytest.mark.parametrize('arrival', [False, True])
def test_non_finite_inputs_behave_as_in_python(lib, kind, arrival):
    """A NaN / inf input (or a zero quaternion) is not rejected: it propagates as in the
    Python, through the same comparisons, for the rest of the run."""
    rng = np.random.default_rng(11)
    pair = Pair(lib, np.array([1.0, 0.0, 0.0, 0.0]), arrival=arrival)
    with np.errstate(all='ignore'):
        drive(pair, rng, 80, inject=(30, kind))


def test_nan_sample_of_a_full_track_is_flagged_where_python_raises(lib):
    """NaN t falls through to the row past the newest: read (NaN value) while the track has
    room, an IndexError in the Python when it is full (the C returns -1)."""
    for n, raises in ((3, False), (4, True)):
        py = SetpointTrack((3,), capacity=4)
        c = Track()
        lib.lfd_track_init(C.byref(c), 3, 0, 4, 0.02, 0.1, 1.0)
        for j in range(n):
            v = np.full(3, float(j))
            py.push(1.0 + 0.01 * j, v, 1.0)
            lib.lfd_track_push(C.byref(c), 1.0 + 0.01 * j, ptr(v), 1.0)
        rc = lib.lfd_track_sample(C.byref(c), float('nan'))
        if raises:
            with pytest.raises(IndexError):
                py.sample(float('nan'))
            assert rc == -1
            assert np.isnan(np.ctypeslib.as_array(c.value)[:3]).all()
        else:
            with np.errstate(all='ignore'):
                py.sample(float('nan'))
            assert rc == 0
            check_track(c, py, f'n={n}')
