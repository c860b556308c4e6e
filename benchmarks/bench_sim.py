"""Benchmark of the dynamics simulator: speed and the accuracy it reached.

Prints, asserts nothing:
  * one fish at the default gait: simulated seconds per wall second, at the default step
    and at 2 ms, each with its forward-speed error against a ten times finer run;
  * batches of 1, 10, 100 and 1000 fish (a spread of gaits): fish-steps per second, and
    the worst forward-speed error of three sampled fish against fine single runs;
  * the numpy fallback on the same work, for comparison.

With ``--steady N``: only the numba kernel's speed, the best of N repeats of one fish and of
a batch of 20 (no accuracy runs), the figure to compare two versions of the kernel on a
noisy machine (run it in turns from each tree, with ``NUMBA_NUM_THREADS=1``).

With ``--compile N``: the compile time of each kernel (serial, parallel) on a first start,
the best and the median of N: each in a fresh process with an empty numba cache
(``NUMBA_CACHE_DIR`` a new temporary directory), the seconds of its warm-up (the compile and
the writing of the cache); then the seconds a second fresh process takes to load it from
that cache. A compile takes a core for a minute or so: run it on a quiet machine.

Run: python benchmarks/bench_sim.py [--duration S] [--quick] [--steady N] [--compile N]
"""

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from fish_dynamics_sim import dynamics_numba
from fish_dynamics_sim.model import FishModel
from fish_dynamics_sim.simulator import DEFAULT_DT, Simulator
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py.gait import PRESETS


def mean_forward_speed(gait, duration, dt, backend='auto'):
    times, table = gait_targets(gait, duration + 0.5)
    traj = Simulator(FishModel(), dt=dt, backend=backend).run(times, table, duration)
    return traj.forward_speed()[0].mean()


def one_fish(duration, dt, backend='auto', repeat=3):
    gait = PRESETS['cruising_straight']
    times, table = gait_targets(gait, duration + 0.5)
    Simulator(FishModel(), dt=dt, backend=backend).run(times, table, 0.05)  # JIT warm-up
    best = np.inf
    for _ in range(repeat):
        sim = Simulator(FishModel(), dt=dt, backend=backend)
        t0 = time.perf_counter()
        traj = sim.run(times, table, duration, record_dt=0.01)
        best = min(best, time.perf_counter() - t0)
    speed = traj.forward_speed()[0].mean()
    ref = mean_forward_speed(gait, duration, dt / 10, backend)
    return duration / best, abs(speed - ref) / abs(ref)


def batch(n_fish, duration, dt, backend='auto', check=3):
    base = PRESETS['cruising_straight']
    gaits = [base.replace(B=float(b)) for b in np.linspace(0.0, 2.0, n_fish)]
    tables = []
    for g in gaits:
        times, table = gait_targets(g, duration + 0.5)
        tables.append(table)
    tables = np.stack(tables)
    sim = Simulator([FishModel()] * n_fish, dt=dt, backend=backend)
    sim.run(times, tables, 0.01)  # warm-up
    sim.reset()
    t0 = time.perf_counter()
    traj = sim.run(times, tables, duration, record_dt=0.05)
    wall = time.perf_counter() - t0
    steps = n_fish * int(round(duration / dt))
    worst = 0.0
    for f in np.unique(np.linspace(0, n_fish - 1, min(check, n_fish)).astype(int)):
        ref = mean_forward_speed(gaits[f], duration, dt / 10)
        worst = max(worst, abs(traj.forward_speed()[f].mean() - ref) / abs(ref))
    return steps / wall, worst


def steady(repeats, duration, dt=DEFAULT_DT, n_batch=20):
    """(one fish's sim-s per wall-s, a batch's fish-steps/s): the best of ``repeats``."""
    gait = PRESETS['cruising_straight']
    times, table = gait_targets(gait, duration + 0.5)
    gaits = [gait.replace(B=float(b)) for b in np.linspace(0.0, 2.0, n_batch)]
    tables = np.stack([gait_targets(g, duration + 0.5)[1] for g in gaits])
    one, many = np.inf, np.inf
    Simulator(FishModel(), dt=dt).run(times, table, 0.05)  # JIT warm-up
    Simulator([FishModel()] * n_batch, dt=dt).run(times, tables, 0.05)
    for _ in range(repeats):
        sim = Simulator(FishModel(), dt=dt)
        t0 = time.perf_counter()
        sim.run(times, table, duration, record_dt=0.01)
        one = min(one, time.perf_counter() - t0)
        sim = Simulator([FishModel()] * n_batch, dt=dt)
        t0 = time.perf_counter()
        sim.run(times, tables, duration, record_dt=0.05)
        many = min(many, time.perf_counter() - t0)
    return duration / one, n_batch * round(duration / dt) / many


#: Run in a fresh process: the seconds of one kernel's warm-up (a compile, or a cache load).
_WARM_UP = (
    'import time, sys; from fish_dynamics_sim.simulator import Simulator; '
    'from fish_dynamics_sim.model import FishModel; '
    'sim = Simulator([FishModel()] * 2, kernel=sys.argv[1]); t0 = time.perf_counter(); '
    'sim.warm_up(); print(time.perf_counter() - t0)'
)


def _warm_up_seconds(kernel, cache_dir):
    """The seconds a fresh process takes to warm ``kernel`` up with ``cache_dir``."""
    env = dict(
        os.environ, NUMBA_CACHE_DIR=cache_dir, **{dynamics_numba._PRIMING_ENV: '1'}
    )  # compile here, not in a child
    out = subprocess.run(
        [sys.executable, '-c', _WARM_UP, kernel],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return float(out.split()[-1])


def compile_times(repeats):
    """{kernel: ([compile s], [load s])} over ``repeats`` fresh caches."""
    out = {}
    for kernel in dynamics_numba.KERNELS:
        compiled, loaded = [], []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory(prefix='fish-numba-') as cache_dir:
                compiled.append(_warm_up_seconds(kernel, cache_dir))
                loaded.append(_warm_up_seconds(kernel, cache_dir))
        out[kernel] = compiled, loaded
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=20.0, help='simulated s per run')
    parser.add_argument('--quick', action='store_true', help='shorter runs, fewer batches')
    parser.add_argument(
        '--steady',
        type=int,
        default=0,
        metavar='N',
        help='only the kernel speed, the best of N repeats (see the doc)',
    )
    parser.add_argument(
        '--compile',
        type=int,
        default=0,
        metavar='N',
        help='only the compile time of each kernel, best and median of N',
    )
    args = parser.parse_args()
    duration = 5.0 if args.quick else args.duration
    if args.compile:
        print(
            f'numba {dynamics_numba.numba.__version__}, {os.cpu_count()} cores: a first '
            f'start (an empty NUMBA_CACHE_DIR), best / median of {args.compile}'
        )
        for kernel, (compiled, loaded) in compile_times(args.compile).items():
            print(
                f'  {kernel:8s} compile {min(compiled):6.1f} / '
                f'{statistics.median(compiled):6.1f} s, load from the cache '
                f'{min(loaded):5.2f} / {statistics.median(loaded):5.2f} s'
            )
        return
    if args.steady:
        one, many = steady(args.steady, min(duration, 5.0))
        print(
            f'kernel, best of {args.steady}: one fish {one:.1f} sim-s/wall-s, 20 fish '
            f'{many:,.0f} fish-steps/s ({dynamics_numba.numba.config.NUMBA_NUM_THREADS} '
            'numba threads)'
        )
        return
    print(
        f'python {platform.python_version()}, numpy {np.__version__}, numba '
        f'{dynamics_numba.numba.__version__ if dynamics_numba.AVAILABLE else "absent"}, '
        f'{os.cpu_count()} cores, {platform.machine()}'
    )
    print(
        f'one fish, cruising_straight, {duration:g} s simulated (goal: >= 200 sim-s per '
        'wall-s within 1 % speed error)'
    )
    for dt in (DEFAULT_DT, 0.002):
        rate, err = one_fish(duration, dt)
        print(
            f'  numba  dt {dt * 1e3:.0f} ms: {rate:8.0f} sim-s/wall-s, forward-speed error '
            f'{100 * err:.3f} % vs dt/10'
        )
    rate, err = one_fish(min(duration, 2.0), DEFAULT_DT, backend='numpy', repeat=1)
    print(f'  numpy  dt {DEFAULT_DT * 1e3:.0f} ms: {rate:8.1f} sim-s/wall-s (fallback)')
    sizes = (1, 10, 100) if args.quick else (1, 10, 100, 1000)
    print(
        f'batched, gaits B = 0..2, dt {DEFAULT_DT * 1e3:.0f} ms, all cores '
        '(goal: >= 1,000,000 fish-steps/s)'
    )
    for n in sizes:
        d = duration if n <= 100 else duration / 4
        rate, err = batch(n, d, DEFAULT_DT)
        print(
            f'  numba  {n:5d} fish: {rate:12,.0f} fish-steps/s, worst forward-speed error '
            f'{100 * err:.3f} % vs dt/10 ({d:g} s runs)'
        )
    rate, _ = batch(100, 0.5, DEFAULT_DT, backend='numpy', check=0)
    print(f'  numpy    100 fish: {rate:12,.0f} fish-steps/s (fallback)')


if __name__ == '__main__':
    main()
