"""Wall time and recovery of a `fish fit` of 4 parameters to 20 measured swims, and the
wall time of a 400-evaluation `fish optimize`.

The "measurements" are simulated with known coefficients (TRUTH) and 1 % noise on every
metric; the fit starts from the paper's defaults. Prints the wall time, the evaluations,
the fitted values against the truth with their uncertainties, and writes the worked
example's files (fit.json, model.yaml, fit.png) into --output.

    python benchmarks/bench_fit.py [--method lsq|cmaes] [--output DIR] [--skip-fit]
        [--scheduler processes --workers 2]   (on a local Dask cluster; bench_dask.py
                                               compares the two)
"""

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from fish_dynamics_sim import fit as F
from fish_dynamics_sim.model import build_model
from fish_msgs_py.gait import PRESETS

TRUTH = {'C_D': 0.5, 'C_f': 0.05, 'C_M': 0.6, 'K_d': 0.25}
GAITS = ('cruising_straight', 'cruising_turn', 'small_radius_turn', 'c_turn', 's_turn')
FREQUENCIES = (0.6, 0.9, 1.2, 1.5)


def measured(noise=0.01, seed=7, duration=10.0):
    cases = []
    for name in GAITS:
        for f in FREQUENCIES:
            g = PRESETS[name].replace(frequency=f)
            cases.append(
                F.Case(f'{name} {f:g} Hz', {}, gait=g, duration=duration, period=g.period)
            )
    truth = F.Evaluator(cases, list(TRUTH)).metrics([list(TRUTH.values())])[0]
    rng = np.random.default_rng(seed)
    for case, got in zip(cases, truth, strict=True):
        keep = {'mean_speed_m_s': got['mean_speed_m_s']}
        if not case.label.startswith('cruising_straight'):
            keep['mean_yaw_rate_deg_s'] = got['mean_yaw_rate_deg_s']
            if got['turning_radius_m']:
                keep['turning_radius_m'] = got['turning_radius_m']
        case.measured = {k: float(v * (1 + noise * rng.normal())) for k, v in keep.items()}
    return cases


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--method', choices=['lsq', 'cmaes'], default='lsq')
    ap.add_argument('--evaluations', type=int, default=400)
    ap.add_argument('--output', default='fit_example')
    ap.add_argument('--skip-fit', action='store_true', help='the optimisation only')
    ap.add_argument('--optimize-evaluations', type=int, default=400)
    ap.add_argument('--scheduler', default=None, help='as fish fit --scheduler (default serial)')
    ap.add_argument('--workers', type=int, default=None)
    args = ap.parse_args()
    from fish_dynamics_sim.cluster import Runner

    with Runner(args.scheduler, args.workers) as runner:
        print(f'scheduler: {runner.scheduler}')
        if not args.skip_fit:
            fit_figures(args, runner)
        optimize_figures(args.optimize_evaluations, runner)


def optimize_figures(evaluations, runner=None):
    from fish_dynamics_sim import optimize as O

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
    print(
        f'optimize speed of cruising_straight over M, k, c1, c2: {result.evaluations} '
        f'evaluations of 12 s ({result.infeasible} infeasible: {result.reasons}) in '
        f'{result.wall_time_s:.1f} s; {result.base_value:.4f} -> {result.best_value:.4f} m/s'
    )
    print(
        '  best: ' + ', '.join(f'{b.name} {getattr(result.best_gait, b.name):.4g}' for b in bounds)
    )


def fit_figures(args, runner=None):
    t0 = time.perf_counter()
    cases = measured()
    made = time.perf_counter() - t0
    n = sum(len(c.measured) for c in cases)
    print(f'{len(cases)} swims, {n} measured values, simulated with {TRUTH} in {made:.1f} s')
    base = build_model({})
    free = [F.parse_free(name, base) for name in TRUTH]

    def progress(evaluations, best):
        print(
            f'  {evaluations:4d} evaluations, best RMS relative error {100 * best:.2f} %',
            file=sys.stderr,
            flush=True,
        )

    result = F.fit(
        cases,
        free,
        method=args.method,
        max_evaluations=args.evaluations,
        progress=progress,
        runner=runner,
    )
    report = result.as_dict(cases)
    print(
        f'{args.method}: {result.evaluations} evaluations ({result.fish_simulated} fish of '
        f'10 s) in {result.wall_time_s:.1f} s; RMS relative error '
        f'{100 * result.rms_before:.1f} % -> {100 * result.rms_after:.2f} %'
    )
    print('  name   start     fitted    truth     error    1-sigma')
    for p in report['parameters']:
        truth = TRUTH[p['name']]
        sigma = p['relative_uncertainty']
        print(
            f'  {p["name"]:5s} {p["start"]:8.4g} {p["fitted"]:9.4g} {truth:8.4g} '
            f'{100 * math.log(p["fitted"] / truth):+7.2f} %  '
            + (f'{100 * sigma:6.2f} %' if sigma is not None else '  unseen')
            + ('  POORLY DETERMINED' if p['poorly_determined'] else '')
        )
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'fit.json').write_text(json.dumps(report, indent=2, default=float) + '\n')
    (out / 'model.yaml').write_text(F.model_yaml(result))
    try:
        from fish_bringup.fit_cli import plot_fit

        print(plot_fit(report, out / 'fit.png'))
    except ImportError:
        pass


if __name__ == '__main__':
    main()
