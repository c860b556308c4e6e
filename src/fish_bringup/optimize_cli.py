"""`fish optimize`: a gait searched for an objective on the (fitted) model; best_gait.yaml,
optimize.json and optimize.png out."""

import json
import sys
from pathlib import Path

import numpy as np

from fish_bringup.errors import fail as _fail
from fish_bringup.offline_args import evaluation_progress, interruptible, model_settings
from fish_cpg.errors import CpgError
from fish_dynamics_sim import offline
from fish_dynamics_sim import optimize as O
from fish_dynamics_sim.cluster import Runner, SchedulerError, parse_scheduler
from fish_dynamics_sim.errors import SimError
from fish_dynamics_sim.model import build_model
from fish_dynamics_sim.simulator import DEFAULT_DT, SimulationError
from fish_msgs_py.errors import GaitCommandError
from fish_msgs_py.figures import save_figure
from fish_msgs_py.gait import FIELDS, GaitCommand, read_gait_text
from fish_msgs_py.parameter_file import write_parameter_file
from fish_msgs_py.robot import RobotError, load_robot


def limits_of(args, n_joints):
    """The joint angle and speed limits: the calibration file's, else the servo driver's
    defaults (what it would enforce on the fish)."""
    from fish_servo_driver.calibration import Calibration
    from fish_servo_driver.errors import CalibrationError

    try:
        cal = (
            Calibration.from_yaml(args.calibration)
            if args.calibration
            else Calibration.default(n_joints)
        )
    except CalibrationError as exc:
        raise O.OptimizeError(str(exc)) from None
    joints = cal.joints
    if len(joints) != n_joints:
        raise O.OptimizeError(f'{args.calibration}: {len(joints)} joints; the fish has {n_joints}')
    return O.Limits(
        np.array([j.min_rad for j in joints]),
        np.array([j.max_rad for j in joints]),
        np.array([j.max_speed_rad_s for j in joints]),
    )


def main(args):
    try:
        robot = load_robot(args.robot)
        settings = model_settings(args)
        settings.setdefault('walls', 0.0)  # open water: a wall would end a fast swim
        model = build_model(settings, robot)
        base = GaitCommand.parse(read_gait_text(args.gait)).resolve()
        bounds = [O.parse_bound(v) for v in args.vary]
        objective = O.parse_objective(args.objective)
        limits = limits_of(args, model.n_joints)
        if args.evaluations < 1:
            raise O.OptimizeError(f'--evaluations must be at least 1, received {args.evaluations}')
        scheduler = parse_scheduler(args.scheduler, args.workers)
    except (SimError, RobotError, GaitCommandError, CpgError) as exc:
        return _fail(str(exc))
    print(
        f'optimizing {objective.text} of {args.gait} over '
        f'{", ".join(f"{b.name} {b.lo:g}..{b.hi:g}" for b in bounds)} (CMA-ES, at most '
        f'{args.evaluations} evaluations of {args.duration:g} s); Ctrl-C keeps the best so far',
        file=sys.stderr,
    )
    progress = evaluation_progress(
        args.evaluations,
        20,
        lambda n, best: (
            f'optimize: {n} evaluations, best {objective.metric} '
            + ('none feasible yet' if best is None else f'{best:.6g}')
        ),
    )

    try:
        with Runner(*scheduler) as runner, interruptible():
            result = O.optimize(
                base,
                bounds,
                objective,
                settings=settings,
                robot=robot,
                limits=limits,
                duration=args.duration,
                max_evaluations=args.evaluations,
                seed=args.seed,
                dt=args.dt or DEFAULT_DT,
                backend=args.backend,
                progress=progress,
                runner=runner,
            )
    except (O.OptimizeError, offline.OfflineError, SimulationError, SchedulerError) as exc:
        return _fail(str(exc))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    found = result.best_value is not None  # a feasible candidate: the base or a better one
    best = result.best_gait.as_dict() if found else None
    paths = [out / 'optimize.json']
    if found:
        paths.insert(0, out / 'best_gait.yaml')
        write_parameter_file(
            out / 'best_gait.yaml',
            best,
            comment=f'fish optimize: {objective.text} = {result.best_value} ({args.gait}: '
            f'{result.base_value})\n'
            'fish gait --file best_gait.yaml; fish-cpg --ros-args --params-file '
            'best_gait.yaml;\n'
            f'fish simulate --gait best_gait.yaml --duration {args.duration:g}'
            + ''.join(f' --set {k}={v:g}' for k, v in settings.items()),
        )
    report = {
        'objective': objective.text,
        'metric': objective.metric,
        'sense': {1: 'maximise', -1: 'minimise', 0: f'target {objective.target}'}[objective.sense],
        'best_value': result.best_value,
        'base_value': result.base_value,
        'base_gait': result.base_gait.as_dict(),
        'best_gait': best,
        'best_metrics': result.best_metrics if found else None,
        'bounds': {b.name: [b.lo, b.hi] for b in bounds},
        'model': settings,
        'duration_s': args.duration,
        'limits': {
            'min_rad': limits.min_rad.tolist(),
            'max_rad': limits.max_rad.tolist(),
            'max_speed_rad_s': limits.max_speed_rad_s.tolist(),
            'from': args.calibration or 'the servo driver defaults',
        },
        # every candidate of the search; the infeasible ones (not scored as a swim), by reason
        'evaluations': result.evaluations,
        'infeasible': result.infeasible,
        'infeasible_reasons': result.reasons,
        'non_finite': result.failed,
        'wall_time_s': result.wall_time_s,
        'message': result.message,
        'interrupted': result.interrupted,
        # the candidates that went non-finite or gave no metrics (scored as infeasible; the
        # search went on): their gaits and why, the first 20
        'failed_runs': {
            'count': len(result.failed_runs),
            'first': [{'gait': g.as_dict(), 'reason': why} for g, why in result.failed_runs[:20]],
        },
        'history': [
            {'evaluation': e, 'value': v, 'feasible': f, **({'reason': w} if w else {})}
            for e, _, v, f, w in result.history
        ],
    }
    (out / 'optimize.json').write_text(json.dumps(report, indent=2, default=float) + '\n')
    try:
        paths.append(plot_optimize(result, out / 'optimize.png', robot))
    except ImportError:
        print('fish: matplotlib is not installed: no optimize.png', file=sys.stderr)
    base_v, best_v = result.base_value, result.best_value
    print(
        f'{objective.text}: {args.gait} {_num(base_v)} -> best {_num(best_v)} in '
        f'{result.evaluations} evaluations ({describe_infeasible(result)}, '
        f'{result.wall_time_s:.1f} s)' + (' [interrupted]' if result.interrupted else '')
    )
    if found:
        print(
            '  best gait: '
            + ', '.join(f'{k} {best[k]:.4g}' for k in FIELDS if k in {b.name for b in bounds})
        )
    for p in paths:
        print(p)
    if not found:
        return _fail(
            f'no candidate gave {objective.metric}: all {result.evaluations} '
            f'evaluated are infeasible ({describe_infeasible(result)}); no '
            'best_gait.yaml written. Widen or move --vary, choose another '
            '--objective, or swim longer (--duration)',
            code=1,
        )
    return 0


def describe_infeasible(result):
    """``N infeasible: a reason, b reason`` (or ``none infeasible``)."""
    if not result.infeasible:
        return 'none infeasible'
    return f'{result.infeasible} infeasible: ' + ', '.join(
        f'{n} {why}' for why, n in result.reasons.items()
    )


def _num(value):
    return 'n/a' if value is None else f'{value:.5g}'


def plot_optimize(result, output, robot):
    """The objective over the evaluations; the best gait's path against the base gait's."""
    from fish_bringup.plotting import _pyplot

    plt = _pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.4))
    h = result.history
    feasible = [(e, v) for e, _, v, f, _ in h if f and v is not None]
    if feasible:
        e, v = zip(*feasible, strict=True)
        a.plot(e, v, '.', color='0.6', ms=4, label='feasible candidates')
        sense = result.objective.sense or -1
        run = []
        for value in v:
            best = (
                value if not run else (max(run[-1], value) if sense > 0 else min(run[-1], value))
            )
            if result.objective.target is not None:
                t = result.objective.target
                best = value if not run or abs(value - t) < abs(run[-1] - t) else run[-1]
            run.append(best)
        a.plot(e, run, color='tab:red', lw=1.5, label='best so far')
    if result.objective.target is not None:
        a.axhline(result.objective.target, color='k', lw=0.8, ls='--', label='target')
    if not feasible:
        a.text(
            0.5,
            0.5,
            f'no feasible candidate\n({describe_infeasible(result)})',
            ha='center',
            va='center',
            transform=a.transAxes,
            fontsize=8,
            wrap=True,
        )
    a.set_xlabel('evaluation')
    a.set_ylabel(result.objective.metric)
    if a.get_legend_handles_labels()[0]:
        a.legend(fontsize=8)
    for (tr, f), label, colour in (
        (result.base_trajectory, 'base gait', '0.5'),
        (result.best_trajectory, 'best gait', 'tab:red'),
    ):
        if tr is None or f is None:
            continue
        head = tr.head_pose()[f]
        b.plot(head[:, 0], head[:, 1], color=colour, lw=1.2, label=label)
        b.plot(head[0, 0], head[0, 1], 'ko', ms=3)
    b.set_aspect('equal', adjustable='datalim')
    b.set_xlabel('x (m, open water)')
    b.set_ylabel('y (m)')
    if b.get_legend_handles_labels()[0]:
        b.legend(fontsize=8)
    base_v, best_v = result.base_value, result.best_value
    title = (
        f'fish optimize {result.objective.text}: {_num(base_v)} -> {_num(best_v)}'
        f' in {result.evaluations} evaluations'
    )
    return save_figure(fig, output, title)
