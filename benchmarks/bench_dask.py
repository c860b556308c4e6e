"""Wall time of `fish sweep`, `fish fit` and `fish optimize` in this process against a local
Dask cluster, and whether the results are the same to the bit.

The fit is bench_fit.py's (20 swims of 10 s, 4 parameters, least squares), cut short at
--fit-evaluations; the optimisation is its speed search of cruising_straight over M, k, c1
and c2 (12 s per candidate); the sweep runs --sweep-fish points of small_radius_turn for
10 s. The cluster's start (its processes, each loading the kernels) is timed apart.

    python benchmarks/bench_dask.py [--workers 2] [--fit-evaluations 10]
        [--optimize-evaluations 48] [--sweep-fish 24]
"""

import argparse
import json
import time

import numpy as np

from fish_dynamics_sim import fit as F
from fish_dynamics_sim import offline
from fish_dynamics_sim import optimize as O
from fish_dynamics_sim.cluster import Runner
from fish_dynamics_sim.model import build_model
from fish_msgs_py.gait import PRESETS


def sweep(runner, n):
    varies = [offline.parse_vary(f'B=3:10:{n}')]
    rows, _ = offline.sweep(
        PRESETS['small_radius_turn'], varies, 10.0, runner=runner, progress=False
    )
    return rows


def fit(runner, cases, evaluations):
    base = build_model({})
    free = [F.parse_free(name, base) for name in ('C_D', 'C_f', 'C_M', 'K_d')]
    result = F.fit(cases, free, max_evaluations=evaluations, runner=runner)
    report = result.as_dict(cases)
    report.pop('wall_time_s')
    return report


def optimize(runner, evaluations):
    limits = O.Limits(np.full(5, -1.2), np.full(5, 1.2), np.full(5, 20.0))
    bounds = [O.parse_bound(b) for b in ('M=1:6', 'k=1:6', 'c1=0:0.2', 'c2=0:0.3')]
    result = O.optimize(
        PRESETS['cruising_straight'],
        bounds,
        O.parse_objective('speed'),
        settings={'walls': 0.0},
        limits=limits,
        duration=12.0,
        max_evaluations=evaluations,
        runner=runner,
    )
    return {
        'best_gait': result.best_gait.as_dict(),
        'best_value': result.best_value,
        'history': result.history,
        'evaluations': result.evaluations,
    }


def timed(function, *args):
    started = time.perf_counter()
    out = function(*args)
    return out, time.perf_counter() - started


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--fit-evaluations', type=int, default=10)
    ap.add_argument('--optimize-evaluations', type=int, default=48)
    ap.add_argument('--sweep-fish', type=int, default=24)
    args = ap.parse_args()
    from bench_fit import measured

    cases = measured()
    serial = Runner()
    sweep(serial, 2)  # the kernels loaded before any clock starts
    jobs = {
        f'sweep of {args.sweep_fish} fish x 10 s': (sweep, args.sweep_fish),
        f'fit, {args.fit_evaluations} evaluations of 20 swims x 10 s': (
            fit,
            cases,
            args.fit_evaluations,
        ),
        f'optimize, {args.optimize_evaluations} candidates x 12 s': (
            optimize,
            args.optimize_evaluations,
        ),
    }
    results = {}
    for label, (function, *rest) in jobs.items():
        results[label] = timed(function, serial, *rest)
    started = time.perf_counter()
    with Runner('processes', args.workers) as runner:
        up = time.perf_counter() - started
        print(
            f'local cluster of {args.workers} processes up in {up:.1f} s '
            f'(kernels alike: {runner.identical})'
        )
        print(f'{"":46s} {"serial":>9s} {"dask":>9s}  identical')
        for label, (function, *rest) in jobs.items():
            out, wall = timed(function, runner, *rest)
            ref, ref_wall = results[label]
            same = json.dumps(out, sort_keys=True, default=float) == json.dumps(
                ref, sort_keys=True, default=float
            )
            print(f'{label:46s} {ref_wall:8.1f}s {wall:8.1f}s  {"yes" if same else "NO"}')


if __name__ == '__main__':
    main()
