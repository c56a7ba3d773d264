"""lfd_recorder as a real process: bags against a known published motion.

A FakeSim in the test process publishes /clock, /franka/ee_pose and /ft_sensor/wrench at
1 kHz; the pose is a known function of its stamp and every wrench carries its own stamp,
so the bag contents are checked sample by sample against what was published (and opened
with rosbags directly, not only through lfd_ros.io.bags).
"""
import math
import os
import signal
import time

import numpy as np
import pytest
import yaml

from lfd_ros.experiment.processes import wait_until
from lfd_ros.io.bags import read_demonstration
from lfd_ros.nodes.recorder import PairSampler

from rclpy_harness import ros_session, NS, FakeSim, linear_pose, wait_log

RATE = 100.0


@pytest.fixture
def ros():
    with ros_session() as session:
        yield session


def _read_bag(path):
    """{topic: [(bag_time_ns, msg), ...]} and custom_data, with rosbags alone."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    out = {}
    with Reader(path) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, store.deserialize_cdr(raw, conn.msgtype)))
    with open(os.path.join(path, 'metadata.yaml'), encoding='utf-8') as f:
        custom = yaml.safe_load(f)['rosbag2_bagfile_information']['custom_data']
    return out, custom


def _stamp_ns(msg):
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def _start_recorder(group, tmp_path, **params):
    p = {'demo_dir': str(tmp_path), 'task': 'watering', 'use_sim_time': True}
    p.update(params)
    return group.start('lfd_recorder', params=p)


def _grid_reference(raw_pose_msgs, g0, rate=RATE):
    """Stamps [s] the pairing rule selects from received poses: the first valid pose at
    or after each grid point g0 + k / rate; and the number of jumps over grid points."""
    t = np.array(sorted(_stamp_ns(m) for _, m in raw_pose_msgs
                        if np.isfinite(m.pose.position.x)))
    g0_ns = int(round(g0 * NS))
    t = t[t >= g0_ns]
    grid = g0_ns + np.round(np.arange(0, (t[-1] - g0_ns) * rate / NS + 1) * NS / rate)
    chosen = np.unique(np.searchsorted(t, grid, side='left'))
    chosen = chosen[chosen < len(t)]
    jumps = np.diff(np.searchsorted(grid, t[chosen], side='right'))
    return t[chosen] / NS, int(np.sum(jumps > 1))


def _assert_grid(stamps, ref, custom):
    """The samples are the grid selection applied to the poses the recorder received:
    exactly, or (a pose whose wrench had not arrived yet is a rejected pair, counted, and
    the next pose takes its grid point: seen on a loaded machine) that less the rejected."""
    rejected = int(custom['rejected_pairs'])
    if rejected == 0:
        assert np.array_equal(stamps, ref[:len(stamps)]) and len(ref) - len(stamps) <= 1, \
            (len(ref), len(stamps), np.setdiff1d(ref, stamps)[:5])
    else:
        assert np.all(np.isin(stamps, ref)), np.setdiff1d(stamps, ref)
        assert 0 <= len(ref) - len(stamps) <= 1 + rejected, (len(ref), len(stamps), rejected)


def _check_samples(msgs, sim, max_pair_age=0.006):
    """Each paired sample equals what FakeSim published at its stamp; returns stamps [s].

    The pose is the one published with the sample's stamp; the wrench is the mean of the
    wrenches the recorder received (its raw topic) stamped in the sample period centred on
    the pose stamp (the default ``wrench_pairing: mean``), recomputed here from the raw
    messages.
    """
    msgs_pose, msgs_wrench = msgs['/franka/ee_pose'], msgs['/ft_sensor/wrench']
    raw_w = msgs['/raw/ft_sensor/wrench']
    t_raw = np.array([_stamp_ns(m) for _, m in raw_w])
    fx_raw = np.array([m.wrench.force.x for _, m in raw_w])
    stamps = np.array([_stamp_ns(m) for _, m in msgs_pose])
    assert len(msgs_wrench) == len(msgs_pose)
    assert np.array_equal(stamps, [_stamp_ns(m) for _, m in msgs_wrench])
    half = NS // (2 * int(RATE))
    dts, full = [], []
    for (_, pm), (_, wm) in zip(msgs_pose, msgs_wrench):
        t = (_stamp_ns(pm) - sim.t0_ns) / NS
        pos, quat = linear_pose(t)
        p, o = pm.pose.position, pm.pose.orientation
        np.testing.assert_allclose([p.x, p.y, p.z], pos, atol=1e-12)
        np.testing.assert_allclose([o.w, o.x, o.y, o.z], quat, atol=1e-12)
        # FakeSim's wrench carries its own stamp [s] in force.x: the mean over the window
        win = (t_raw >= _stamp_ns(pm) - half) & (t_raw < _stamp_ns(pm) + half)
        if win.any():     # else none came in the period: the closest within max_pair_age
            np.testing.assert_allclose(wm.wrench.force.x, fx_raw[win].mean(), rtol=0,
                                       atol=1e-9)
        dts.append(wm.wrench.force.x - t)
        full.append(win.sum() == NS // int(RATE) // sim.step_ns)
        np.testing.assert_allclose([wm.wrench.force.y, wm.wrench.torque.z], [1.0, 0.3],
                                   rtol=0, atol=1e-12)
    dts = np.array(dts)
    assert np.all(np.abs(dts) <= max_pair_age + 1e-9), np.abs(dts).max()
    # FakeSim stamps wrenches 0.4 ms after the pose at 1 kHz: ten in each 10 ms window,
    # their mean 0.1 ms before the pose wherever the recorder received all ten (how many
    # windows are complete is the machine's matter; the mean of the others is checked above)
    full = np.array(full, bool)
    np.testing.assert_allclose(dts[full], -0.5e-3 + sim.wrench_offset_ns / NS, rtol=0,
                               atol=1e-9)
    return stamps / NS


def test_pair_sampler_against_brute_force():
    """Grid sampling and closest-stamp pairing vs a numpy formulation of the same rule."""
    rng = np.random.default_rng(7)
    ms = 1_000_000
    for trial in range(20):
        n = 600
        t_pose = 10**9 + np.cumsum(rng.integers(1 * ms, 3 * ms, n))   # jittery ~500 Hz
        t_wr = 10**9 + np.cumsum(rng.integers(0, 2 * ms, 2 * n))      # jittery ~1 kHz
        keep = rng.random(2 * n) > 0.05                               # 5 % lost
        t_wr = t_wr[keep]
        if trial % 4 == 0:
            t_wr = t_wr[(t_wr < t_pose[200]) | (t_wr > t_pose[260])]  # wrench dead a while
        events = [(t, 'p', i) for i, t in enumerate(t_pose)] + \
                 [(t, 'w', i) for i, t in enumerate(t_wr)]
        # arrival order: stamp plus a random latency (each stream stays in order)
        lat = {'p': rng.integers(0, 2 * ms), 'w': rng.integers(0, 2 * ms)}
        events.sort(key=lambda e: (e[0] + lat[e[1]], e[1]))
        smp = PairSampler(rate=100.0, max_pair_age=0.006, wrench_buffer=10**6)
        out = []
        for t, kind, i in events:
            if kind == 'p':
                out += smp.add_pose(t, np.array([i, 0, 0.0]), np.array([1.0, 0, 0, 0]))
            else:
                out += smp.add_wrench(t, np.array([t, 0, 0, 0, 0, 0.0]))
        out += smp.flush()
        # reference: the first pose at/after each 10 ms grid point from the first pose
        grid = t_pose[0] + np.arange(0, t_pose[-1] - t_pose[0] + 1, 10 * ms)
        chosen = np.unique(np.searchsorted(t_pose, grid, side='left'))
        d = np.abs(t_wr[None, :] - t_pose[chosen][:, None])
        j = np.argmin(d, axis=1)  # ties: the earlier stamp (first in sorted order)
        ok = d[np.arange(len(chosen)), j] <= 6 * ms
        assert [int(s[1][0]) for s in out] == list(chosen[ok])
        assert [int(s[3][0]) for s in out] == list(t_wr[j[ok]])
        assert smp.rejected == int(np.sum(~ok)) and smp.n_samples == int(np.sum(ok))
        jumps = np.diff(np.searchsorted(grid, t_pose[chosen], side='right'))
        assert smp.gaps == int(np.sum(jumps > 1))
        assert smp.missed == int(np.sum(jumps - 1))


def test_pair_sampler_mean_pairing_against_brute_force():
    """wrench_pairing 'mean': the mean over [t - T/2, t + T/2) of the wrenches, else the
    closest within max_pair_age, vs numpy on random stamps and arrival orders."""
    rng = np.random.default_rng(11)
    ms = 1_000_000
    n_fallback = 0
    for trial in range(20):
        n = 600
        t_pose = 10**9 + np.cumsum(rng.integers(1 * ms, 3 * ms, n))   # jittery ~500 Hz
        t_wr = 10**9 + np.cumsum(rng.integers(0, 2 * ms, 2 * n))      # jittery ~1 kHz
        t_wr = t_wr[rng.random(2 * n) > 0.05]
        if trial % 4 == 0:   # the wrench stream thins out to ~100 Hz for a while
            mid = (t_wr > t_pose[200]) & (t_wr < t_pose[320])
            t_wr = t_wr[~mid | (rng.random(len(t_wr)) < 0.1)]
        val = rng.normal(size=len(t_wr))
        events = [(t, 'p', i) for i, t in enumerate(t_pose)] + \
                 [(t, 'w', i) for i, t in enumerate(t_wr)]
        lat = {'p': rng.integers(0, 2 * ms), 'w': rng.integers(0, 2 * ms)}
        events.sort(key=lambda e: (e[0] + lat[e[1]], e[1]))
        smp = PairSampler(rate=100.0, max_pair_age=0.006, wrench_buffer=10**6,
                          pairing='mean')
        out = []
        for t, kind, i in events:
            if kind == 'p':
                out += smp.add_pose(t, np.array([i, 0, 0.0]), np.array([1.0, 0, 0, 0]))
            else:
                out += smp.add_wrench(t, np.array([val[i], t, 0, 0, 0, 0.0]))
        out += smp.flush()
        grid = t_pose[0] + np.arange(0, t_pose[-1] - t_pose[0] + 1, 10 * ms)
        chosen = np.unique(np.searchsorted(t_pose, grid, side='left'))
        ref_idx, ref_w = [], []
        for c in chosen:
            tp = t_pose[c]
            win = (t_wr >= tp - 5 * ms) & (t_wr < tp + 5 * ms)
            if win.any():
                ref_idx.append(c)
                ref_w.append(val[win].mean())
                continue
            d = np.abs(t_wr - tp)
            if d.min() <= 6 * ms:
                n_fallback += 1
                ref_idx.append(c)
                ref_w.append(val[np.argmin(d)])
        assert [int(s[1][0]) for s in out] == ref_idx
        np.testing.assert_allclose([s[3][0] for s in out], ref_w, rtol=0, atol=1e-12)
        assert smp.rejected == len(chosen) - len(ref_idx)
    assert n_fallback > 0    # the thinned stretches exercised the fallback


@pytest.mark.parametrize('rate', [20.0, 5.0])
def test_pair_sampler_mean_over_a_long_period(rate):
    """5-20 Hz samples of a 1 kHz wrench: the mean over the 50-200 ms around each pose
    (longer than max_pair_age: still paired; more readings than the config's old 64-long
    buffer), exactly the numpy mean; the buffer keeps only what a pairing can use."""
    ms = 1_000_000
    n = 4000
    t = 10**9 + np.arange(0, n) * ms                       # pose and wrench at 1 kHz
    val = np.sin(np.arange(n) * 0.05)
    smp = PairSampler(rate=rate, max_pair_age=0.006, wrench_buffer=10000, pairing='mean')
    out, kept = [], 0
    for i, ti in enumerate(t):
        out += smp.add_pose(ti, np.zeros(3), np.array([1.0, 0, 0, 0]))
        out += smp.add_wrench(ti, np.array([val[i], 0, 0, 0, 0, 0.0]))
        kept = max(kept, len(smp.wrenches))
    out += smp.flush()
    step = int(round(1000 / rate))
    assert smp.rejected == 0 and len(out) == n // step
    for k, s in enumerate(out[:-1]):                        # the last window is cut by stop
        assert s[0] == t[step * k]
        win = (t >= t[step * k] - step // 2 * ms) & (t < t[step * k] + step // 2 * ms)
        np.testing.assert_allclose(s[3][0], val[win].mean(), rtol=0, atol=1e-12)
    assert kept <= step + 10                                # one period, not all of it


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_recording_leaves_complete_bag(tmp_path, ros, sig):
    group, h, sims = ros
    sim = FakeSim(h).start()
    sims.append(sim)
    rec = _start_recorder(group, tmp_path)
    try:
        h.call('/recorder/start', timeout=15.0)  # discovery; stop again below
    except TimeoutError:
        pytest.fail('recorder did not come up:\n' + rec.log_text())
    h.call('/recorder/stop')
    t_req = sim.now
    resp = h.call('/recorder/start')
    t_a = sim.now
    assert resp.success, resp.message
    assert resp.message.endswith('at 100 Hz') and 'demo_001' in resp.message
    time.sleep(2.5)
    t_b = sim.now
    rec.signal(sig)
    rc = rec.popen.wait(60)
    t_c = sim.now          # the recorder has stopped by now
    sim.stop()
    assert rc == 0, rec.log_text()
    bag = tmp_path / 'watering' / 'demo_001'
    msgs, custom = _read_bag(str(bag))
    stamps = _check_samples(msgs, sim)
    n = len(stamps)
    # duration x rate: the recording started between the start request and its reply
    # (t_req, t_a) and stopped between the signal and the recorder's exit (t_b, t_c), in
    # FakeSim's time; a grid point with no pose received is a counted miss, checked below
    expected = (t_b - t_a) * RATE
    n_grid = n + int(custom['missed_samples'])
    # (the end within 20 ms of the signal: the drain, checked below)
    assert (t_b - t_a - 0.02) * RATE - 1 <= n_grid <= (t_c - t_req) * RATE + 1, (
        n_grid, t_req, t_a, t_b, t_c, stamps[0], stamps[-1])
    # the samples are exactly the grid selection applied to the poses the recorder
    # received (its raw topic): none missing, none extra, none duplicated
    raw = msgs['/raw/franka/ee_pose']
    ref, ref_gaps = _grid_reference(raw, stamps[0])
    _assert_grid(stamps, ref, custom)
    assert int(custom['gap_count']) == ref_gaps
    # every sample up to the signal is in the bag, none from before the start request
    assert stamps[-1] >= t_b - 0.02 and t_req - 0.001 <= stamps[0] <= t_a + 0.011, (
        stamps[[0, -1]], t_req, t_a, t_b)
    # every grid point from the first to the last sample: a sample or a counted miss (the
    # misses themselves are checked against the raw stream below: gap_count; a rejected
    # pair's grid point can go to the next pose or stay empty)
    span = round((stamps[-1] - stamps[0]) * RATE) + 1
    assert 0 <= span - n_grid <= int(custom['rejected_pairs']), (span, n_grid, custom)
    assert int(custom['sample_count']) == n
    assert custom['task'] == 'watering' and float(custom['rate_hz']) == RATE
    assert custom['frame'] == 'base'
    assert custom['stop_reason'] == f'{signal.Signals(sig).name} received'
    # the raw streams are what FakeSim published, each message once and in order: the
    # poses on its 1 ms grid, the wrenches 0.4 ms after, none from after the stop (how many
    # of the 1 kHz messages a Python recorder receives on a busy machine is the machine's
    # matter; the checks above are relative to what it received)
    for topic, offset in (('/raw/franka/ee_pose', 0), ('/raw/ft_sensor/wrench',
                                                       sim.wrench_offset_ns)):
        t_raw = np.array([_stamp_ns(m) for _, m in msgs[topic]]) - sim.t0_ns - offset
        assert len(t_raw) and np.all(np.diff(t_raw) > 0), topic
        assert np.all(t_raw % sim.step_ns == 0), (topic, t_raw[t_raw % sim.step_ns != 0][:5])
        assert t_raw[-1] <= (t_c - sim.t0_ns / NS) * NS + 1, topic
    print(f'\n{signal.Signals(sig).name}: {n} samples over {t_b - t_a:.3f} s sim time '
          f'(expected {expected:.1f}, error {100 * (n - expected) / expected:+.2f} %, '
          f'start request latency {1e3 * (t_a - t_req):.0f} ms), span '
          f'{stamps[-1] - stamps[0]:.3f} s, {len(raw)} raw poses')


def test_stop_service_indices_and_malformed_input(tmp_path, ros):
    group, h, sims = ros
    sim = FakeSim(h, nan_every=50).start()  # a NaN pose every 50 ms
    sims.append(sim)
    rec = _start_recorder(group, tmp_path, storage='sqlite3')
    resp = h.call('/recorder/stop', timeout=15.0)
    assert not resp.success and resp.message == 'not recording'
    time.sleep(0.3)
    t_req = [sim.now]   # sim time just before each start and stop request ...
    first = h.call('/recorder/start')
    t_resp = [sim.now]  # ... and just after its response
    assert first.success and str(tmp_path / 'watering' / 'demo_000') in first.message
    again = h.call('/recorder/start')
    assert not again.success and 'already recording' in again.message
    time.sleep(1.5)
    t_req.append(sim.now)
    stop = h.call('/recorder/stop')
    t_resp.append(sim.now)
    assert stop.success, stop.message
    bag0 = str(tmp_path / 'watering' / 'demo_000')
    assert stop.message.startswith(bag0 + ':') and ' samples over ' in stop.message
    size0 = sorted((f, os.path.getsize(os.path.join(bag0, f))) for f in os.listdir(bag0))
    t_req.append(sim.now)
    second = h.call('/recorder/start')
    t_resp.append(sim.now)
    assert second.success and 'demo_001' in second.message
    time.sleep(0.5)
    t_req.append(sim.now)
    stop2 = h.call('/recorder/stop')
    t_resp.append(sim.now)
    assert stop2.success
    assert rec.alive()
    log = rec.log_text()
    sim.stop()
    assert 'malformed message dropped' in log
    # demo_000 untouched by the second recording
    assert size0 == sorted((f, os.path.getsize(os.path.join(bag0, f))) for f in os.listdir(bag0))
    for i, bag in enumerate((bag0, str(tmp_path / 'watering' / 'demo_001'))):
        msgs, custom = _read_bag(bag)
        stamps = _check_samples(msgs, sim)
        assert not set((stamps * NS).round().astype(int)) & set(sim.nan_stamps)
        ref, _ = _grid_reference(msgs['/raw/franka/ee_pose'], stamps[0])
        _assert_grid(stamps, ref, custom)
        # the samples cover the time between the start and the stop request, no more
        t0_req, t0_resp, t1_req, t1_resp = t_req[2 * i], t_resp[2 * i], t_req[2 * i + 1], \
            t_resp[2 * i + 1]
        assert t0_req - 1e-3 <= stamps[0] <= t0_resp + 0.011, (stamps[0], t0_req, t0_resp)
        assert t1_req - 0.011 <= stamps[-1] <= t1_resp + 1e-3, (stamps[-1], t1_req, t1_resp)
        # every NaN pose the recorder received (its raw stream keeps them) was dropped
        nan_raw = sum(1 for _, m in msgs['/raw/franka/ee_pose']
                      if not math.isfinite(m.pose.position.x))
        assert int(custom['dropped_pose_msgs']) == nan_raw > 0, (custom['dropped_pose_msgs'],
                                                                 nan_raw)
        # the bag reads back through lfd_ros.io.bags; the motion is linear in t (slerp at a
        # constant rate about z), so the resampled demonstration equals it to rounding
        demo = read_demonstration(bag)
        t_abs = demo.meta['t0_stamp'] + demo.t - sim.t0
        ref = [linear_pose(t) for t in t_abs]
        np.testing.assert_allclose(demo.position, [r[0] for r in ref], atol=1e-9)
        np.testing.assert_allclose(demo.quaternion, [r[1] for r in ref], atol=1e-9)
        assert demo.meta['custom_data']['task'] == 'watering'
        assert len(demo) == round((stamps[-1] - stamps[0]) * RATE) + 1


def test_publisher_dies_mid_demo(tmp_path, ros):
    group, h, sims = ros
    sim = FakeSim(h, publish_clock=False).start()
    sims.append(sim)
    rec = _start_recorder(group, tmp_path, use_sim_time=False, stale_timeout=0.3)
    t_req = sim.now
    h.call('/recorder/start', timeout=15.0)
    time.sleep(1.0)
    sim.silent.set()  # the publisher dies: no pose, no wrench (its clock goes on)
    t_death = sim.now
    log = wait_log(rec, 'publisher gone', 30.0)     # (a bound on a hang only)
    assert 'publisher gone' in log and '/franka/ee_pose' in log
    time.sleep(0.3)
    sim.silent.clear()  # ... and comes back
    t_back = sim.now
    assert wait_until(lambda: sim.now >= t_back + 0.5, 60.0)   # 0.5 s published again
    t_stop = sim.now
    stop = h.call('/recorder/stop')
    assert stop.success
    assert rec.alive()
    log = rec.log_text()
    sim.stop()
    msgs, custom = _read_bag(str(tmp_path / 'watering' / 'demo_000'))
    stamps = _check_samples(msgs, sim)
    assert np.all(np.diff(stamps) > 0)  # no stale duplicate while the publisher was gone
    before = stamps[stamps <= t_death + 1e-9]
    assert before[0] >= t_req - 1e-3 and before[-1] >= t_death - 0.011  # samples kept
    ref, ref_gaps = _grid_reference(msgs['/raw/franka/ee_pose'], stamps[0])
    # every sample is one the pairing rule selects; a pose whose wrench had not arrived yet
    # when the publisher came back is a rejected pair (counted), and the next pose takes
    # its grid point: then the samples are the reference less that pose (seen in CI)
    _assert_grid(stamps, ref, custom)
    assert not np.any((stamps > t_death + 1e-9) & (stamps < t_back - 1e-9))
    # samples resume with the publisher, up to the stop request
    assert stamps[-1] >= t_stop - 0.011 and np.any(stamps >= t_back - 1e-9), \
        (stamps[-1], t_back, t_stop)
    assert int(custom['gap_count']) == ref_gaps >= 1
    missed = int(custom['missed_samples'])
    # the grid points between the last sample before the death and the first after the
    # return are the misses (the test's own clock of the two moments is good to a few ms
    # only on a loaded machine: the samples are the reference)
    last, first = stamps[stamps <= t_death + 1e-9][-1], stamps[stamps >= t_back - 1e-9][0]
    # (one less where the pose at the first grid point back was a rejected pair)
    assert missed >= round((first - last) * RATE) - 2 >= (t_back - t_death) * RATE - 5, \
        (missed, first - last, t_back - t_death)
    assert 'messages again' in log


def test_demo_session_begins_on_motion_ends_when_still_and_is_discarded(tmp_path, ros):
    """ILoSA-style session: armed at start, recording from 5 mm of motion on, ended by
    0.5 s of stillness; recorder/state follows; recorder/discard removes the bag."""
    import json
    from std_msgs.msg import String
    from lfd_ros.ros import qos
    group, h, sims = ros
    motion = {'t': None}          # FakeSim time [s, relative] the motion starts; None: rest
    v = 0.05                      # [m/s] along x, for 1 s

    def pose_fn(t):
        p, q = linear_pose(0.0)
        s = 0.0 if motion['t'] is None else min(max(t - motion['t'], 0.0), 1.0)
        return p + np.array([v * s, 0.0, 0.0]), q
    sim = FakeSim(h, pose_fn=pose_fn).start()
    sims.append(sim)
    states = h.collect(String, '/recorder/state', qos.LATCHED)
    _start_recorder(group, tmp_path, start_distance=0.005, stop_when_still=0.5,
                    still_radius=0.002)
    assert wait_until(lambda: states, 30.0)
    assert json.loads(states[-1][1].data)['state'] == 'idle'
    assert h.call('/recorder/start').success
    assert wait_until(lambda: json.loads(states[-1][1].data)['state'] == 'armed', 10.0)
    refused = h.call('/recorder/discard')
    assert not refused.success and 'stop first' in refused.message
    time.sleep(0.3)
    motion['t'] = sim.now - sim.t0 + 0.2
    assert wait_until(lambda: json.loads(states[-1][1].data)['state'] == 'idle', 30.0), \
        [m.data for _, m in states]
    seen = [json.loads(m.data)['state'] for _, m in states]
    assert seen[-3:] == ['armed', 'recording', 'idle']
    last = json.loads(states[-1][1].data)
    bag = str(tmp_path / 'watering' / 'demo_000')
    assert last['kept'] == 1 and last['last_bag'] == bag
    msgs, custom = _read_bag(bag)
    assert custom['stop_reason'] == 'still for 0.5 s'
    stamps = np.array([_stamp_ns(m) for _, m in msgs['/franka/ee_pose']]) / NS
    x = np.array([m.pose.position.x for _, m in msgs['/franka/ee_pose']])
    np.testing.assert_allclose(x, [pose_fn(t - sim.t0)[0][0] for t in stamps], atol=1e-12)
    t_move = motion['t'] + sim.t0
    # begins at the first grid sample once the TCP is 5 mm away: 0.1 s into the motion
    x0 = linear_pose(0.0)[0][0]
    assert x[0] - x0 > 0.005 and stamps[0] - t_move == pytest.approx(0.1, abs=0.011)
    # ends 0.5 s after the TCP last left a 2 mm ball: within the last 40 ms of the 1 s
    # motion (+ the 10 ms sample grid)
    t_still = stamps[-1] - 0.5
    assert t_move + 1.0 - 0.002 / v - 0.011 <= t_still <= t_move + 1.0 + 0.011, \
        (t_still, t_move + 1.0)
    # discard: the bag goes, the state says so; a second discard has nothing left
    resp = h.call('/recorder/discard')
    assert resp.success and bag in resp.message, resp.message
    assert not os.path.exists(bag)
    assert wait_until(lambda: json.loads(states[-1][1].data)['kept'] == 0, 10.0)
    assert json.loads(states[-1][1].data)['discarded'] == 1
    again = h.call('/recorder/discard')
    assert not again.success and 'nothing to discard' in again.message


def test_start_waits_for_the_first_messages_and_refuses_without_them(tmp_path, ros):
    """A start before any pose or wrench has come (a publisher still being discovered, or
    none at all): it waits start_timeout for them, then refuses naming the topics."""
    group, h, sims = ros
    _start_recorder(group, tmp_path, start_timeout=0.5)
    h.wait_for_service('/recorder/start')
    resp = h.call('/recorder/start', timeout=15.0)
    assert not resp.success
    assert 'no /franka/ee_pose and no /ft_sensor/wrench received yet' in resp.message
    assert not (tmp_path / 'watering').exists() or not any((tmp_path / 'watering').iterdir())
    sim = FakeSim(h).start()
    sims.append(sim)
    assert wait_until(lambda: h.call('/recorder/start', timeout=15.0).success, 20.0)
    time.sleep(0.3)
    stop = h.call('/recorder/stop')
    assert stop.success and ' samples over ' in stop.message
