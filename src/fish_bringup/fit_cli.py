"""`fish fit`: measured swims in, a fitted model out (model.yaml, fit.json, fit.png).

A measurement is one of:

- a metrics table (CSV with the columns ``gait``, ``frequency`` and any of the metrics; see
  :func:`fish_dynamics_sim.fit.read_metrics_table`);
- a recorded run, a bag with ``/fish/joint_targets`` and ``/fish/head_pose`` (else
  ``/fish/odom``): the recorded targets drive the simulated fish from the recorded start
  pose, and the metrics of the recorded head path are the measurement;
- a track CSV (``fish track`` output) with the gait it swam: ``PATH=GAIT``.
"""

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from fish_bringup.errors import fail as _fail
from fish_bringup.offline_args import evaluation_progress, interruptible, model_settings
from fish_bringup.track_cli import _is_bag
from fish_cpg.errors import CpgError
from fish_dynamics_sim import fit as F
from fish_dynamics_sim import offline
from fish_dynamics_sim.cluster import Runner, SchedulerError, parse_scheduler
from fish_dynamics_sim.errors import SimError
from fish_dynamics_sim.model import build_model
from fish_dynamics_sim.simulator import DEFAULT_DT, SimulationError
from fish_msgs_py.errors import GaitCommandError
from fish_msgs_py.figures import save_figure
from fish_msgs_py.robot import RobotError, load_robot


def load_measurements(sources, robot=None):
    """The :class:`~fish_dynamics_sim.fit.Case` list of every source (see the module)."""
    cases = []
    for source in sources:
        path, sep, gait_text = source.partition('=')
        if sep and not Path(source).exists():
            cases.append(_track_case(path, gait_text, robot))
        elif not Path(source).exists():
            raise F.FitError(f'{source}: no such file or bag')
        elif _is_bag(source):
            cases.append(_bag_case(source, robot))
        else:
            with open(source, newline='') as f:
                header = next(csv.reader(f), [])
            if 'gait' in header:
                cases.extend(F.read_metrics_table(source))
            elif {'t', 'x', 'y', 'yaw'} <= set(header):
                raise F.FitError(
                    f'{source} is a track CSV: say which gait it swam, '
                    f'{source}=cruising_turn (or a quoted YAML mapping)'
                )
            else:
                raise F.FitError(
                    f'{source}: neither a metrics table (a gait column) nor a '
                    f'track CSV (t, x, y, yaw); its columns: {header}'
                )
    return cases


def _track_case(path, gait_text, robot=None):
    from fish_tracker.errors import TrackerError
    from fish_tracker.trajectory import read_track_csv

    if not Path(path).exists():
        raise F.FitError(f'{path}: no such track CSV')
    try:
        track = read_track_csv(path)
    except TrackerError as exc:
        raise F.FitError(str(exc)) from None
    gait = F._gait(gait_text, path)
    return _recorded_case(path, track, gait.period, gait=gait, robot=robot)


def _bag_case(path, robot=None):
    from fish_bringup.replay import ReplayError, read_targets, recorded_path
    from fish_tracker.errors import TrackerError
    from fish_tracker.offline import gait_period_from_bag

    try:
        times, table = read_targets(path)
        topic, rec = recorded_path(path)
        period = gait_period_from_bag(path)
    except (ReplayError, TrackerError) as exc:
        raise F.FitError(str(exc)) from None
    if rec is None:
        raise F.FitError(
            f'{path}: no /fish/head_pose (or /fish/odom) to measure the swim '
            'from: record the run with the tracker on'
        )
    if period is None:
        raise F.FitError(
            f'{path}: no /fish/gait in it to take the period from: record it '
            'with `fish up --record` (the gait topic is latched)'
        )
    # the live sim's ramp rule (as fish simulate --from-bag): each target ramped in over one
    # message interval after it was sent
    t0 = times[0]
    interval = float(np.median(np.diff(times)))
    sim_times = np.concatenate([[0.0], times - t0 + interval])
    sim_table = np.vstack([np.zeros((1, table.shape[1])), table])
    shifted = {k: v for k, v in rec.items()}
    keep = shifted['t'] >= t0
    shifted = {k: v[keep] for k, v in shifted.items()}
    return _recorded_case(
        f'{path} ({topic})',
        shifted,
        period,
        targets=(sim_times, sim_table),
        t0=t0,
        end=float(sim_times[-1]),
        robot=robot,
    )


def _recorded_case(label, track, period, gait=None, targets=None, t0=None, end=None, robot=None):
    """The case of a recorded swim: measured over the whole cycles of its last half before
    its first wall contact (the robot's body and tank, default the prototype's), and
    simulated over the same window."""
    from fish_msgs_py.robot import load_robot
    from fish_tracker.trajectory import wall_contact

    t = np.asarray(track['t'], float)
    if t.size < 10:
        raise F.FitError(f'{label}: only {t.size} tracked samples')
    t0 = t[0] if t0 is None else t0
    tr = t - t0
    duration = float(tr[-1]) if end is None else min(float(tr[-1]), end)
    if duration < 4 * period:
        raise F.FitError(
            f'{label}: {duration:.1f} s tracked is under four periods '
            f'({period:g} s each): record a longer run'
        )
    from fish_tracker.errors import TrackerError

    try:
        contact = wall_contact(robot or load_robot(None), tr, track['x'], track['y'], track['yaw'])
    except TrackerError as exc:
        raise F.FitError(f'{label}: {exc}') from None
    try:
        measured = F.run_metrics(
            tr, track['x'], track['y'], track['yaw'], period, duration, contact_s=contact
        )
    except F.FitError as exc:
        raise F.FitError(f'{label}: {exc}: this swim cannot be fitted on') from None
    window = measured.pop('metrics_window')
    measured = {k: v for k, v in measured.items() if v is not None}
    first = int(np.argmin(np.abs(tr)))
    pose = (float(track['x'][first]), float(track['y'][first]), float(track['yaw'][first]))
    return F.Case(
        str(label),
        measured,
        gait=gait,
        targets=targets,
        duration=duration,
        period=period,
        pose=pose,
        end_s=None if contact is None else window['end_s'],
    )


def main(args):
    try:
        robot = load_robot(args.robot)
        settings = model_settings(args)
        base = build_model(settings, robot)
        free = [F.parse_free(text, base, robot) for text in args.free]
        if len({p.name for p in free}) != len(free):
            raise F.FitError('a parameter is named twice in --free')
        fixed = {k: v for k, v in settings.items() if k not in {p.name for p in free}}
        cases = load_measurements(args.measurements, robot)
        if args.evaluations < 1:
            raise F.FitError(f'--evaluations must be at least 1, received {args.evaluations}')
        scheduler = parse_scheduler(args.scheduler, args.workers)
    except (SimError, RobotError, GaitCommandError, CpgError) as exc:
        return _fail(str(exc))
    n = sum(len(c.measured) for c in cases)
    print(
        f'fitting {", ".join(p.name for p in free)} to {n} measured values of '
        f'{len(cases)} swims ({args.method}, at most {args.evaluations} evaluations of '
        f'{len(cases)} fish each); Ctrl-C keeps the best so far',
        file=sys.stderr,
    )
    progress = evaluation_progress(
        args.evaluations,
        50,
        lambda n, best: f'fit: {n} evaluations, best RMS relative error {100 * best:.2f} %',
        first=True,
    )

    try:
        with Runner(*scheduler) as runner, interruptible():
            result = F.fit(
                cases,
                free,
                settings=fixed,
                robot=robot,
                method=args.method,
                max_evaluations=args.evaluations,
                dt=args.dt or DEFAULT_DT,
                backend=args.backend,
                progress=progress,
                seed=args.seed,
                runner=runner,
            )
    except (F.FitError, offline.OfflineError, SimulationError, SchedulerError) as exc:
        return _fail(str(exc))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    report = result.as_dict(cases)
    report['fixed'] = {**fixed, 'walls': fixed.get('walls', 0.0)}
    (out / 'fit.json').write_text(json.dumps(report, indent=2, default=float) + '\n')
    nothing = len(report['infeasible']) == len(cases)  # no measured swim matched at the end
    paths = [out / 'fit.json']
    if not nothing:
        (out / 'model.yaml').write_text(
            '# fitted by fish fit; fish-sim --ros-args --params-file model.yaml, or\n'
            '# fish simulate --model model.yaml\n' + F.model_yaml(result, fixed)
        )
        paths.append(out / 'model.yaml')
    body = F.body_values(result, fixed)
    # per-link values: the sim node takes them from a robot file, not parameters
    if body and not nothing:
        (out / 'robot.yaml').write_text(
            f'# fitted by fish fit ({", ".join(body)}): --robot robot.yaml of fish up, the '
            'nodes and fish simulate\n' + F.robot_yaml(robot, body)
        )
        paths.append(out / 'robot.yaml')
    try:
        paths.append(plot_fit(report, out / 'fit.png'))
    except ImportError:
        print('fish: matplotlib is not installed: no fit.png', file=sys.stderr)
    print(describe(report))
    for p in paths:
        print(p)
    if nothing:
        reasons = '; '.join(
            f'{label}: {why}' for label, why in report['infeasible_reasons'].items()
        )
        return _fail(
            f'no measured swim could be compared at the fitted values ({reasons}): '
            'no model.yaml written. Swim in open water (the default, drop --set '
            'walls=1), or give swims that stay clear of the walls',
            code=1,
        )
    return 0


def describe(report):
    before, after = report['rms_relative_error_before'], report['rms_relative_error_after']
    lines = [
        f'{report["method"]}: RMS relative error {100 * before:.1f} % -> '
        f'{100 * after:.1f} % in '
        f'{report["evaluations"]} evaluations ({report["fish_simulated"]} fish, '
        f'{report["wall_time_s"]:.1f} s)' + (' [interrupted]' if report['interrupted'] else '')
    ]
    for p in report['parameters']:
        if p['relative_uncertainty'] is None:
            spread = 'not seen by these measurements'
        else:
            spread = f'+- {100 * p["relative_uncertainty"]:.1f} %'
        flags = [
            f
            for f, on in (
                ('POORLY DETERMINED', p['poorly_determined']),
                ('at a bound', p['at_bound']),
            )
            if on
        ]
        lines.append(
            f'  {p["name"]:4s} {p["start"]:.6g} -> {p["fitted"]:.6g} ({spread})'
            + (f' [{", ".join(flags)}]' if flags else '')
        )
    for label, why in report['infeasible_reasons'].items():
        lines.append(f'  not scored at the fitted values: {label}: {why}')
    runs = report['infeasible_runs']
    if runs['count']:
        kinds = {}
        for run in runs['first']:
            kind = (
                'touched a wall' if run['reason'].startswith('touched a wall') else run['reason']
            )
            kinds[kind] = kinds.get(kind, 0) + 1
        lines.append(
            f'  {runs["count"]} simulated swims not scored during the search '
            f'(infeasible; the first {len(runs["first"])}: '
            + ', '.join(f'{n} {k}' for k, n in kinds.items())
            + ')'
        )
    return '\n'.join(lines)


def plot_fit(report, output):
    """Measured against simulated, before and after, one panel per metric."""
    from fish_bringup.plotting import _pyplot

    plt = _pyplot()
    metrics = [m for m in F.METRICS if any(m in c['measured'] for c in report['measurements'])]
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.6 * len(metrics), 4.4), squeeze=False)
    for ax, m in zip(axes[0], metrics, strict=True):
        rows = [c for c in report['measurements'] if m in c['measured']]
        meas = np.array([c['measured'][m] for c in rows], float)

        def column(key, rows=rows, m=m):
            return np.array([np.nan if c[key][m] is None else c[key][m] for c in rows], float)

        before, after = column('simulated_before'), column('simulated_after')
        finite = np.concatenate([meas, before[np.isfinite(before)], after[np.isfinite(after)]])
        lo, hi = float(finite.min()), float(finite.max())
        pad = 0.05 * (hi - lo or 1.0)
        ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], color='0.6', lw=1)
        ax.plot(meas, before, 'o', mfc='none', color='tab:gray', label='before')
        ax.plot(meas, after, 'o', color='tab:red', label='after')
        for x, b, a in zip(meas, before, after, strict=True):
            if math.isfinite(b) and math.isfinite(a):
                ax.plot([x, x], [b, a], color='0.8', lw=0.8, zorder=0)
        ax.set_xlabel(f'measured {m}')
        ax.set_ylabel(f'simulated {m}')
        ax.set_aspect('equal', adjustable='datalim')
        ax.legend(fontsize=8)
    names = ', '.join(f'{p["name"]} {p["fitted"]:.3g}' for p in report['parameters'])
    title = (
        f'fish fit ({report["method"]}): {names}; RMS relative error '
        f'{100 * report["rms_relative_error_before"]:.1f} % -> '
        f'{100 * report["rms_relative_error_after"]:.1f} %'
    )
    return save_figure(fig, output, title)
