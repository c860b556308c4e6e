"""`fish simulate` and `fish sweep`: argument handling around fish_dynamics_sim.offline."""

import json
from pathlib import Path

from fish_bringup.errors import fail as _fail
from fish_bringup.offline_args import model_settings
from fish_cpg.errors import CpgError
from fish_dynamics_sim import offline
from fish_dynamics_sim.cluster import Runner, parse_scheduler
from fish_dynamics_sim.errors import SimError
from fish_dynamics_sim.model import build_model
from fish_dynamics_sim.simulator import DEFAULT_DT
from fish_dynamics_sim.targets import TargetError, read_csv
from fish_msgs_py.errors import FishMsgsError, GaitCommandError
from fish_msgs_py.gait import GaitCommand, read_gait_text
from fish_msgs_py.robot import RobotError, load_robot


def _schedule(args):
    command = GaitCommand.parse(read_gait_text(args.gait))
    gait = command.resolve()
    schedule = [(0.0, gait)]
    for item in args.switch:
        when, sep, text = item.partition('=')
        try:
            t = float(when)
            if not sep or t <= 0:
                raise ValueError
        except ValueError:
            raise offline.OfflineError(
                f"--switch takes T=GAIT with T > 0 s, e.g. '4={{B: 3}}'; received {item!r}"
            ) from None
        gait = GaitCommand.parse(text).resolve(gait)
        schedule.append((t, gait))
    return sorted(schedule, key=lambda s: s[0])


def simulate(args):
    if getattr(args, 'from_bag', None):
        return _from_bag(args)
    if getattr(args, 'pilot', None):
        from fish_bringup.pilot_offline import simulate_pilot

        return simulate_pilot(args)
    try:
        robot = load_robot(args.robot)
        settings = model_settings(args)
        model = build_model(settings, robot)
        targets = None
        schedule = None
        if args.joint_targets:
            targets = read_csv(args.joint_targets)
            if targets[1].shape[1] != model.n_joints:
                raise TargetError(
                    f'{args.joint_targets} has {targets[1].shape[1]} joints; '
                    f'the fish has {model.n_joints}'
                )
        elif args.gait:
            schedule = _schedule(args)
        else:
            raise offline.OfflineError('give --gait PRESET|YAML or --joint-targets CSV')
        result = offline.simulate(
            schedule,
            args.duration,
            dt=args.dt or DEFAULT_DT,
            model=model,
            joint_targets=targets,
            period=args.period,
            backend=args.backend,
            progress=not args.json,
            pose=(*robot.tank.centre, 0.0),
        )
        plot = (not args.json) if getattr(args, 'plot', None) is None else args.plot
        paths = offline.write_outputs(result, args.output, plot=plot)
    except (GaitCommandError, CpgError, SimError, RobotError) as exc:
        return _fail(str(exc))
    if args.json:
        print(json.dumps(result.metrics))
    else:
        print(describe_metrics(result.metrics))
        print(f'written into {Path(args.output).resolve()}:')
        for path in paths.values():
            print(f'  {path}')
    return 0


def describe_metrics(m):
    """The text lines of `fish simulate`: the metrics (or why there are none), the window
    they were taken over and why, and the run."""
    run = f'{m["duration_s"]:g} s simulated in {m["wall_time_s"]:.2f} s ({m["backend"]})'
    window = m['metrics_window']
    if m['mean_speed_m_s'] is None:
        return f'{window["reason"]}\n{run}'
    radius = m['turning_radius_m']
    return (
        f'mean speed {m["mean_speed_m_s"]:.4f} m/s, mean yaw rate '
        f'{m["mean_yaw_rate_deg_s"]:.2f} deg/s (CCW +), turning radius '
        f'{"straight" if radius is None else f"{radius:.3f} m"}, over {m["cycles"]} '
        f'cycles; {run}\n{window["reason"]}'
    )


def _from_bag(args):
    from fish_bringup.replay import ReplayError, describe, replay

    if args.gait or args.joint_targets:
        return _fail(
            '--from-bag replays the recorded joint targets: drop --gait and --joint-targets'
        )
    try:
        settings = model_settings(args)
        model = build_model(settings, load_robot(args.robot))
        result, report, paths = replay(
            args.from_bag,
            args.output,
            dt=args.dt,
            backend=args.backend,
            period=args.period,
            model=model,
        )
    except (ReplayError, FishMsgsError, SimError) as exc:
        return _fail(str(exc))
    if args.json:
        print(json.dumps({**result.metrics, 'replay': report}))
        return 0
    print(describe(report))
    print(f'written into {Path(args.output).resolve()}:')
    for path in paths.values():
        print(f'  {path}')
    return 0


def sweep(args):
    if getattr(args, 'pilot', None):
        from fish_bringup.pilot_offline import sweep_pilot

        if args.scheduler or args.workers:
            return _fail(
                '--scheduler and --workers spread gait and model sweeps; a --pilot '
                'sweep runs in this process: drop them'
            )

        return sweep_pilot(args)
    if not args.gait:
        return _fail('fish sweep needs --gait PRESET|YAML (or --pilot REQUEST)')
    try:
        robot = load_robot(args.robot)
        base = GaitCommand.parse(read_gait_text(args.gait)).resolve()
        varies = [offline.parse_vary(v) for v in args.vary]
        settings = model_settings(args)
        build_model(settings, robot)  # validate before the long run
        scheduler = parse_scheduler(args.scheduler, args.workers)
        with Runner(*scheduler) as runner:
            rows, info = offline.sweep(
                base,
                varies,
                args.duration,
                dt=args.dt or DEFAULT_DT,
                settings=settings,
                grid=args.grid,
                backend=args.backend,
                robot=robot,
                runner=runner,
            )
        paths = offline.write_sweep(rows, varies, args.output, args.gait, args.grid)
    except (GaitCommandError, CpgError, SimError, RobotError) as exc:
        return _fail(str(exc))
    where = (
        ''
        if info['scheduler'] == 'serial'
        else (f', {info["tasks"]} tasks on Dask ({info["scheduler"]})')
    )
    print(
        f'{info["fish"]} fish, {args.duration:g} s each, in {info["wall_time_s"]:.1f} s '
        f'({info["fish_steps_per_s"]:,.0f} fish-steps/s, {info["backend"]}{where})'
    )
    touched = [r for r in rows if r['first_wall_contact_s'] is not None]
    if touched:
        empty = sum(r['mean_speed_m_s'] is None for r in touched)
        print(
            f'{len(touched)} of {len(rows)} fish touched a wall: their metrics are over the '
            'whole cycles before it'
            + (f', and {empty} of them none' if empty else '')
            + ' (sweep.csv: window_start_s, window_end_s, first_wall_contact_s, '
            'metrics_window)'
        )
    print(f'written into {Path(args.output).resolve()}:')
    for path in paths.values():
        print(f'  {path}')
    return 0
