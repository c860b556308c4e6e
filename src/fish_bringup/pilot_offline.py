"""`fish simulate --pilot` and `fish sweep --pilot`: the pilot core in the offline loop."""

import itertools
import json
import math
import os
import sys
import time
from pathlib import Path

from fish_bringup.errors import fail as _fail
from fish_bringup.offline_args import model_settings
from fish_cpg.errors import CpgError
from fish_dynamics_sim import offline
from fish_dynamics_sim.errors import SimError
from fish_dynamics_sim.model import build_model
from fish_dynamics_sim.simulator import DEFAULT_DT
from fish_msgs_py.errors import GaitCommandError
from fish_msgs_py.gait import PRESETS, GaitCommand
from fish_msgs_py.progress import Progress
from fish_msgs_py.robot import RobotError, load_robot
from fish_msgs_py.tables import cell, write_csv
from fish_pilot.config import SETTINGS, PilotConfig
from fish_pilot.errors import PilotError
from fish_pilot.offline import Camera, flight_metrics, fly, plot_flight
from fish_pilot.pilot import Pilot, load_path

#: The gait before the pilot's first command: at rest.
AT_REST = PRESETS['cruising_straight'].replace(M=0.0)


def pilot_settings(items):
    """{name: value} of ``--pilot-set NAME=VALUE`` items (numbers or choice words)."""
    out = {}
    for item in items:
        name, sep, text = item.partition('=')
        name = name.strip()
        if not sep or name not in SETTINGS:
            raise PilotError(
                f'--pilot-set takes NAME=VALUE with NAME one of '
                f'{", ".join(SETTINGS)}; received {item!r}'
            )
        if SETTINGS[name].choices or isinstance(SETTINGS[name].default, str):
            out[name] = text.strip()
        else:
            try:
                out[name] = float(text)
            except ValueError:
                raise PilotError(f'--pilot-set {name} needs a number, received {text!r}') from None
    return out


def request_of(text):
    """The pilot request of ``--pilot``: a request text, or a path file made into one."""
    if text.endswith(('.yaml', '.yml')) or Path(text).is_file():
        points, loop = load_path(text)
        words = ' '.join(f'{x:.10g} {y:.10g}' for x, y in points)
        return f'path {words}' + (' loop' if loop else '')
    return text


def _setup(args, robot, settings):
    model = build_model(model_settings(args), robot)
    pilot = Pilot(
        PilotConfig().replace(**settings), tank=robot.tank.size, body_length=sum(robot.lengths_m)
    )
    gait = GaitCommand.parse(args.gait).resolve() if args.gait else AT_REST
    pose = tuple(args.pose) if args.pose else (*robot.tank.centre, 0.0)
    camera = Camera(
        rate=args.camera_rate,
        noise_m=args.camera_noise,
        noise_rad=args.camera_noise / 0.04,
        delay_s=args.camera_delay,
    )
    return model, pilot, gait, pose, camera


def _check_camera(args):
    if not (math.isfinite(args.camera_rate) and 1.0 <= args.camera_rate <= 1000.0):
        raise PilotError(f'--camera-rate must be 1..1000 Hz, received {args.camera_rate}')
    if not (args.camera_noise >= 0 and args.camera_delay >= 0):
        raise PilotError('--camera-noise and --camera-delay must be >= 0')


def simulate_pilot(args):
    try:
        _check_camera(args)
        robot = load_robot(args.robot)
        settings = pilot_settings(args.pilot_set)
        request = request_of(args.pilot)
        _setup(args, robot, settings)[1].request(request, 0.0)  # refused here, with the reason
        started = time.perf_counter()
        bar = Progress(args.duration, 'pilot', enabled=not args.json)
        result = _fly(args, robot, settings, request, progress=bar.update)
        metrics = flight_metrics(result, time.perf_counter() - started)
        out = Path(args.output)
        out.mkdir(parents=True, exist_ok=True)
        (out / 'metrics.json').write_text(json.dumps(metrics, indent=2) + '\n')
        offline.write_trajectory_csv(out / 'trajectory.csv', result.trajectory)
        paths = [out / 'metrics.json', out / 'trajectory.csv']
        try:
            paths.append(plot_flight(result, out / 'pilot.png', title=request[:80]))
        except ImportError:
            pass
    except (PilotError, GaitCommandError, CpgError, SimError, RobotError) as exc:
        return _fail(str(exc))
    if args.json:
        print(json.dumps(metrics))
        return 0
    print(
        f'{request[:60]}: {metrics["status"]}'
        + (f', reached at {metrics["reached_at_s"]:.1f} s' if metrics['reached_at_s'] else '')
        + (
            f', cross-track rms {metrics["cross_track_rms_m"] * 100:.1f} cm'
            if metrics['cross_track_rms_m'] is not None
            else ''
        )
        + f', closest link to a wall {metrics["min_link_clearance_m"]:.2f} m; '
        f'{metrics["duration_s"]:.0f} s simulated in {metrics["wall_time_s"]:.1f} s'
    )
    for path in paths:
        print(path)
    return 0


def _fly(args, robot, settings, request, progress=None):
    """One closed-loop run of ``request`` from t = 0 with the options ``args``."""
    model, pilot, gait, pose, camera = _setup(args, robot, settings)
    return fly(
        pilot,
        [(0.0, request)],
        args.duration,
        model=model,
        pose=pose,
        dt=args.dt or DEFAULT_DT,
        camera=camera,
        gait=gait,
        backend=args.backend,
        progress=progress,
    )


def _one(job):
    args, robot_source, settings, request = job
    result = _fly(args, load_robot(robot_source), settings, request)
    return {**settings, **flight_metrics(result)}


def sweep_pilot(args):
    """`fish sweep --pilot REQUEST --vary kp=4:20:5 ...`: one closed-loop run per point,
    spread over the cores; sweep.csv with the settings and the pilot figures."""
    from concurrent.futures import ProcessPoolExecutor

    try:
        _check_camera(args)
        robot = load_robot(args.robot)
        base = pilot_settings(args.pilot_set)
        numeric = [n for n, s in SETTINGS.items() if not s.choices]
        varies = [offline.parse_vary(v, numeric) for v in args.vary]
        names = [n for n, _ in varies]
        if args.grid:
            points = [
                dict(zip(names, map(float, combo), strict=True))
                for combo in itertools.product(*(v for _, v in varies))
            ]
        else:
            points = [{n: float(v)} for n, values in varies for v in values]
        request = request_of(args.pilot)
        for point in points:  # every point's settings and the request valid before the run
            Pilot(
                PilotConfig().replace(**{**base, **point}),
                tank=robot.tank.size,
                body_length=sum(robot.lengths_m),
            ).request(request, 0.0)
        jobs = [(args, robot.source, {**base, **p}, request) for p in points]
        started = time.perf_counter()
        rows = []
        with ProcessPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            for i, row in enumerate(pool.map(_one, jobs), start=1):
                rows.append(row)
                print(f'\r[sweep] {i}/{len(jobs)} runs', end='', file=sys.stderr, flush=True)
        print(file=sys.stderr)
        wall = time.perf_counter() - started
    except (PilotError, GaitCommandError, CpgError, SimError, RobotError) as exc:
        return _fail(str(exc))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    columns = list(
        dict.fromkeys(k for row in rows for k in row if not isinstance(row[k], (list, dict)))
    )
    write_csv(
        out / 'sweep.csv',
        columns,
        ([cell(row.get(c), float_format=None) for c in columns] for row in rows),
    )
    print(f'{len(rows)} closed-loop runs of {args.duration:g} s in {wall:.1f} s')
    print(out / 'sweep.csv')
    return 0
