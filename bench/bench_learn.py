#!/usr/bin/env python3
"""Benchmark: the whole learning pipeline (issue target: 5 demos of 30 s at 100 Hz in < 2 s).

Times ``lfd_ros.core.learning.learn`` (DTW alignment to the first demonstration, rolling-window
inference, DMP fit with 500 kernels) on 5 synthetic watering demonstrations of 30 s at
100 Hz, phase by phase, and a baseline assembled in the same run from public libraries
when installed (``pip install -e .[bench]``): dtw-python on the same cost matrices for the
alignment plus movement_primitives' CartesianDMP.imitate on the mean. Prints seconds and
ratios (ours / baseline and ours / the 2 s target). Asserts nothing.

Run: ``python bench/bench_learn.py [--repeat N]``
"""
import argparse
import statistics
import time

import numpy as np

from lfd_ros.core.alignment import cost_matrix
from lfd_ros.pipeline import learn
from lfd_ros.core.synthetic import watering_demonstrations


def ours(demos):
    t0 = time.perf_counter()
    model = learn(demos)
    return time.perf_counter() - t0, model.meta['timings_s']


def baseline(demos):
    """dtw-python alignment (same costs) + movement_primitives CartesianDMP on the base demo."""
    import dtw as dtwpy
    from movement_primitives.dmp import CartesianDMP
    t0 = time.perf_counter()
    base = demos[0]
    for d in demos[1:]:
        dtwpy.dtw(cost_matrix(base, d), step_pattern='symmetric1')
    y = np.hstack([base.position, base.quaternion])
    dmp = CartesianDMP(execution_time=base.t[-1], dt=0.01, n_weights_per_dim=500)
    dmp.imitate(base.t, y)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeat', type=int, default=3)
    args = ap.parse_args()
    demos = watering_demonstrations(n_demos=5, duration=30.0, rate=100.0, seed=0)
    print(f'5 demonstrations, {[len(d) for d in demos]} samples')
    runs = [ours(demos) for _ in range(args.repeat)]
    total = statistics.median(r[0] for r in runs)
    phases = {k: statistics.median(r[1][k] for r in runs) for k in runs[0][1]}
    print(f'lfd_ros learn: {total:.3f} s  (' + ', '.join(f'{k} {v:.3f} s'
                                                      for k, v in phases.items()) + ')')
    print(f'  ratio to the 2 s target: {total / 2.0:.2f}')
    try:
        base = statistics.median(baseline(demos) for _ in range(args.repeat))
    except ImportError as exc:
        print(f'baseline skipped ({exc}); pip install -e .[bench]')
        return
    print(f'baseline (dtw-python + movement_primitives CartesianDMP): {base:.3f} s')
    print(f'  ratio ours / baseline: {total / base:.2f}')


if __name__ == '__main__':
    main()
