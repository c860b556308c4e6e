"""Offline tools (no ROS graph): `fish simulate` and `fish sweep`.

Both build joint targets with the real gait generator (fish_cpg), run the batched simulator
(numba over all cores when installed) and write plain files: CSV, JSON and PNG.
"""

import itertools
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fish_dynamics_sim.cluster import BatchJob, Runner, kernel_of
from fish_dynamics_sim.cluster import simulate as simulate_batch
from fish_dynamics_sim.errors import OfflineError
from fish_dynamics_sim.model import (
    MODEL_PARAMETERS,
    SERVO_PARAMETERS,
    FishModel,
    build_model,
)
from fish_dynamics_sim.simulator import (
    DEFAULT_DT,
    DEFAULT_POSE,
    SimulationError,
    Simulator,
    backend_name,
    run_chunked,
)
from fish_dynamics_sim.targets import DEFAULT_TARGET_RATE_HZ, TargetError, gait_targets
from fish_msgs_py.gait import FIELDS, Gait
from fish_msgs_py.metrics import (
    angular_impulse_per_cycle,
    cost_of_transport,
    first_contact,
    metrics_window,
    slip_ratio,
    strouhal,
    swimming_metrics,
    tail_beat_amplitude,
)
from fish_msgs_py.progress import Progress
from fish_msgs_py.tables import cell, write_csv

#: Words `--set walls=...` takes besides numbers.
_BOOLEANS = {'true': 1.0, 'on': 1.0, 'yes': 1.0, 'false': 0.0, 'off': 0.0, 'no': 0.0}


def parse_assignment(text):
    """``NAME=VALUE`` -> (name, float); true/false (on/off, yes/no) read as 1 and 0."""
    name, sep, value = text.partition('=')
    try:
        if not sep:
            raise ValueError
        word = value.strip().lower()
        return name.strip(), _BOOLEANS[word] if word in _BOOLEANS else float(value)
    except ValueError:
        raise OfflineError(f'expected NAME=VALUE, received {text!r}') from None


def parse_range(text, spec, option, example, error=OfflineError):
    """(LO, HI) of the ``LO:HI`` part ``spec`` of an option's ``NAME=LO:HI`` ``text``: both
    finite, LO < HI; else ``error`` naming the option, the text and an ``example``."""
    lo_text, colon, hi_text = spec.partition(':')
    try:
        if not colon:
            raise ValueError
        lo, hi = float(lo_text), float(hi_text)
    except ValueError:
        raise error(f'{option} {text!r}: give NAME=LO:HI, e.g. {example}') from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise error(f'{option} {text!r}: LO must be below HI (both finite)')
    return lo, hi


def parse_vary(text, names=None):
    """``NAME=START:STOP:COUNT`` -> (name, values) (COUNT evenly spaced values, ends in).

    Args:
        names: the names that may vary (default: the gait fields and model parameters).
    """
    name, sep, spec = text.partition('=')
    parts = spec.split(':')
    try:
        if not sep or len(parts) != 3:
            raise ValueError
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
        if count < 1 or not (math.isfinite(start) and math.isfinite(stop)):
            raise ValueError
    except ValueError:
        raise OfflineError(
            f'--vary takes NAME=START:STOP:COUNT (e.g. B=6:10:9), received {text!r}'
        ) from None
    name = name.strip()
    if names is not None:
        if name not in names:
            raise OfflineError(f'cannot vary {name!r}: choose one of {", ".join(names)}')
    elif name not in FIELDS and name not in MODEL_PARAMETERS:
        raise OfflineError(
            f'cannot vary {name!r}: choose a gait field ({", ".join(FIELDS)}) '
            f'or a model parameter ({", ".join(MODEL_PARAMETERS)})'
        )
    return name, np.linspace(start, stop, count)


@dataclass
class SimulationResult:
    """One offline run: the trajectory (a batch of one) and its metrics."""

    trajectory: object
    metrics: dict
    period: float


def simulate(
    schedule=None,
    duration=20.0,
    dt=DEFAULT_DT,
    model=None,
    joint_targets=None,
    period=None,
    target_rate=DEFAULT_TARGET_RATE_HZ,
    record_dt=0.01,
    backend='auto',
    progress=False,
    pose=DEFAULT_POSE,
):
    """Simulate one fish for ``duration`` s from rest (default: at the tank centre).

    Args:
        schedule: a :class:`Gait` or a list of (time, Gait) (see targets.gait_targets).
        joint_targets: instead of a gait, (times, table) to replay (wire order, rad).
        period: swimming period for the metrics (default: the last gait's).
        pose: initial (x, y, yaw) of ``fish_head`` in ``tank``, body straight behind it.

    Returns:
        :class:`SimulationResult`: the trajectory and the metrics (those of
        :data:`WINDOW_METRICS` None when no whole cycle before a wall contact was swum).
    """
    if not (math.isfinite(duration) and duration > 0):
        raise OfflineError(f'--duration must be > 0 s, received {duration}')
    model = model or FishModel()
    if joint_targets is not None:
        times, table = joint_targets
        period = period or 1.0
    else:
        if isinstance(schedule, Gait):
            schedule = [(0.0, schedule)]
        if not schedule:
            raise OfflineError('give a gait (or a schedule of gaits) or joint targets')
        times, table = gait_targets(
            schedule,
            duration + 1.0 / target_rate,
            target_rate,
            link_lengths=model.body.lengths_m[1:],
        )
        period = period or schedule[-1][1].period
    try:
        sim = Simulator(model, dt=dt, backend=backend, poses=pose)
    except SimulationError as exc:
        raise OfflineError(str(exc)) from None
    sim.warm_up()
    started = time.perf_counter()
    bar = Progress(duration, 'simulate', enabled=progress)
    traj = run_chunked(
        sim, times, table, duration, record_dt, bar, chunk_s=max(1.0, duration / 20)
    )
    wall = time.perf_counter() - started
    metrics = _metrics(traj, 0, period, duration, gait=schedule[-1][1] if schedule else None)
    metrics.update(wall_time_s=wall, dt_s=dt, backend=sim.backend)
    return SimulationResult(traj, metrics, period)


def wall_contact_time(traj, f):
    """When fish ``f`` of ``traj`` first touched a wall, s (None: never, or open water).

    A sample whose body surface is within :data:`~fish_msgs_py.metrics.WALL_TOUCH_M` of a
    wall touches it; a contact the simulator counted between two samples is put at the
    sample of the closest approach.
    """
    if not traj.models[f].walls.walls:
        return None
    # this fish's only (Trajectory.wall_clearance computes every fish of the batch)
    clearance = traj.models[f].wall_clearance(traj.theta[f], traj.cm[f]).min(axis=1)
    when = first_contact(traj.t, clearance)
    if when is None and traj.wall_contacts[f] > 0:
        when = float(traj.t[int(np.argmin(clearance))])
    return when


#: The metrics that a run without a contact-free whole cycle does not have (None in the
#: JSON, with ``metrics_window.reason`` saying why).
WINDOW_METRICS = (
    'mean_speed_m_s',
    'mean_yaw_rate_deg_s',
    'turning_radius_m',
    'mean_forward_speed_m_s',
    'tail_beat_amplitude_m',
    'strouhal_number',
    'mechanical_power_W',
    'cost_of_transport',
    'slip_ratio',
)


def _metrics(traj, f, period, duration, gait=None):
    """The metrics of fish ``f`` over the whole cycles of the last half of the run before
    its first wall contact (``metrics_window``: which, and why); an empty window gives None
    for every metric of :data:`WINDOW_METRICS`."""
    heading = traj.link_angles()[f, :, 0]
    window = metrics_window(traj.t, period, contact_s=wall_contact_time(traj, f))
    if window.empty and window.first_wall_contact_s is None:
        raise OfflineError(
            f'the analysed window holds no whole cycle of {period:g} s: run '
            f'longer (duration {duration:g} s, period {period:g} s)'
        )
    if window.empty:
        out = dict.fromkeys(WINDOW_METRICS[:3])
        out.update(cycles=0, window_s=None)
    else:
        out = swimming_metrics(traj.t, traj.cm[f], heading, period, window.start_s, window.end_s)
    out['metrics_window'] = window.as_dict()
    out['duration_s'] = float(duration)
    sel = (traj.t >= (window.start_s or 0.0) - 1e-12) & (traj.t <= (window.end_s or 0.0) + 1e-12)
    out['mean_forward_speed_m_s'] = (
        None if window.empty else float(traj.forward_speed()[f, sel].mean())
    )
    starts, impulse = angular_impulse_per_cycle(traj.t, traj.angular_momentum()[f], period)
    out['angular_impulse_per_cycle_N_m_s'] = [float(v) for v in impulse]
    # over the whole run: how often a link went from free to touching a wall
    out['wall_contacts'] = int(traj.wall_contacts[f])
    # the share of the run's steps the busiest servo spent at its speed limit (0: none or off)
    out['servo_speed_limited_share'] = float(traj.speed_limited_share()[f].max())
    if window.empty:
        out.update(dict.fromkeys(WINDOW_METRICS[4:8]))
        if gait is not None:
            out['slip_ratio'] = None
    else:
        out.update(
            biology_metrics(
                traj, f, period, window.start_s, out['mean_speed_m_s'], gait, end=window.end_s
            )
        )
    return out


def tail_tip(traj, f):
    """(R, 2) the tail tip of fish ``f``: the last link's centre less its half length along
    its heading."""
    X, Y = traj.link_positions()
    theta = traj.link_angles()[f, :, -1]
    half = traj.models[f].body.lengths_m[-1] / 2.0
    return np.column_stack(
        [X[f, :, -1] - half * np.cos(theta), Y[f, :, -1] - half * np.sin(theta)]
    )


def biology_metrics(traj, f, period, start, speed, gait=None, end=None):
    """Tail-beat amplitude (peak to peak of the tail tip), Strouhal number f A / U, cost of
    transport (positive mechanical power of the joint torques over m g U) and, given the
    gait, the slip ratio U / V of the body wave (docs/guides/simulate.md, the metrics), over
    ``start`` to ``end`` (default: the last sample)."""
    model = traj.models[f]
    frequency = 1.0 / period
    end = float(traj.t[-1]) if end is None else end
    try:
        amplitude = tail_beat_amplitude(traj.t, tail_tip(traj, f), traj.cm[f], period, start, end)
    except ValueError:
        amplitude = None
    power = np.maximum(traj.joint_torques()[f] * traj.joint_rates()[f], 0.0).sum(axis=1)
    sel = (traj.t >= start) & (traj.t <= end + 1e-12)
    out = {
        'tail_beat_amplitude_m': amplitude,
        'strouhal_number': (None if amplitude is None else strouhal(frequency, amplitude, speed)),
        'mechanical_power_W': float(power[sel].mean()),
        'cost_of_transport': cost_of_transport(
            traj.t, power, float(np.sum(model.body.masses_kg)), speed, start, end
        ),
    }
    if gait is not None:
        out['slip_ratio'] = slip_ratio(
            speed, frequency, gait.k, float(np.sum(model.body.lengths_m[1:]))
        )
    return out


def write_trajectory_csv(path, traj, f=0):
    """Trajectory CSV of fish ``f``: time, CM, head pose, speeds, moment, joints."""
    head = traj.head_pose()[f]
    columns = {
        't_s': traj.t,
        'cm_x_m': traj.cm[f, :, 0],
        'cm_y_m': traj.cm[f, :, 1],
        'head_x_m': head[:, 0],
        'head_y_m': head[:, 1],
        'heading_rad': head[:, 2],
        'forward_speed_m_s': traj.forward_speed()[f],
        'yaw_rate_rad_s': traj.yaw_rate()[f],
        'hydrodynamic_moment_N_m': traj.hydrodynamic_moment()[f],
    }
    angles, rates, torques = traj.joint_angles()[f], traj.joint_rates()[f], traj.joint_torques()[f]
    for j in range(angles.shape[1]):
        columns[f'joint_{j + 1}_rad'] = angles[:, j]
        columns[f'joint_{j + 1}_rate_rad_s'] = rates[:, j]
        columns[f'joint_{j + 1}_torque_N_m'] = torques[:, j]
    data = np.column_stack(list(columns.values()))
    return write_csv(path, list(columns), ([cell(float(v)) for v in row] for row in data))


def write_outputs(result, output, plot=True):
    """Write trajectory.csv, metrics.json and (with ``plot``, when matplotlib is installed)
    trajectory.png into ``output``; return their paths by kind (csv, json, png)."""
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        'csv': write_trajectory_csv(out / 'trajectory.csv', result.trajectory),
        'json': out / 'metrics.json',
    }
    paths['json'].write_text(json.dumps(result.metrics, indent=2) + '\n')
    if not plot:
        return paths
    try:
        from fish_dynamics_sim.plots import plot_trajectory
    except ImportError:
        return paths
    paths['png'] = plot_trajectory(result, out / 'trajectory.png')
    return paths


def sweep(
    base_gait,
    varies,
    duration=20.0,
    dt=DEFAULT_DT,
    settings=None,
    grid=False,
    target_rate=DEFAULT_TARGET_RATE_HZ,
    backend='auto',
    progress=True,
    robot=None,
    runner=None,
):
    """Sweep gait fields or model parameters; each point is one fish of one batch.

    Args:
        varies: list of (name, values). Several are swept one at a time (each around the
            base), or as their full product with ``grid``.
        runner: a :class:`~fish_dynamics_sim.cluster.Runner` spreading the batch over Dask
            (default: serial, in this process); the rows are the same either way.

    Returns:
        (rows, info): ``rows`` one dict per point (``swept``: the parameter varied, or
        ``grid``; every varied parameter's value; the metrics of :func:`sweep_metrics`),
        ``info`` the run: ``fish``, ``wall_time_s``, ``fish_steps_per_s``, ``backend``,
        ``scheduler``, ``tasks`` and ``identical`` (the Dask workers integrate as this
        process does).
    """
    settings = dict(settings or {})
    points = []  # list of {name: value}
    names = [n for n, _ in varies]
    if grid:
        points = [
            dict(zip(names, combo, strict=True))
            for combo in itertools.product(*(v for _, v in varies))
        ]
        swept = ['grid'] * len(points)
    else:
        points = [{name: float(v)} for name, values in varies for v in values]
        swept = [name for name, values in varies for _ in values]
    if not points:
        raise OfflineError('nothing to sweep: give at least one --vary')
    models, gaits = [], []
    for point in points:
        gait_changes = {k: v for k, v in point.items() if k in FIELDS}
        model_changes = {k: v for k, v in point.items() if k in MODEL_PARAMETERS}
        try:
            gaits.append(base_gait.replace(**gait_changes))
        except ValueError as exc:
            raise OfflineError(f'sweep point {point}: {exc}') from None
        models.append(build_model({**settings, **model_changes}, robot))
    # one target table per distinct gait
    unique, index = [], []
    for g in gaits:
        if g not in unique:
            unique.append(g)
        index.append(unique.index(g))
    tables = []
    times = None
    for g in unique:
        try:
            times, table = gait_targets(
                g,
                duration + 1.0 / target_rate,
                target_rate,
                link_lengths=models[0].body.lengths_m[1:],
            )
        except (TargetError, ValueError) as exc:
            raise OfflineError(str(exc)) from None
        tables.append(table)
    pose = DEFAULT_POSE if robot is None else (*robot.tank.centre, 0.0)
    runner = runner or Runner()
    n_fish = len(points)
    tables, index = np.stack(tables), np.array(index)
    if runner.serial:  # compiled (or loaded) before the clock starts, as before
        Simulator(models[:2], dt=dt, backend=backend, poses=pose).warm_up()
    started = time.perf_counter()
    parts = runner.split(n_fish)
    bar = Progress(
        duration if runner.serial else len(parts),
        f'sweep of {n_fish} fish' + ('' if runner.serial else f' in {len(parts)} tasks'),
        enabled=progress,
        unit=' s' if runner.serial else ' tasks',
    )
    shared = runner.share(tables)
    jobs = [
        BatchJob(
            models=models[a:b],
            poses=pose,
            times=times,
            tables=shared,
            table_index=index[a:b],
            duration=duration,
            dt=dt,
            backend=backend,
            kernel=kernel_of(n_fish),
            record_dt=0.02,
            chunk_s=1.0,
            raise_on_error=True,
            progress=bar if runner.serial else None,
            numba_threads=runner.numba_threads,
            reduce=sweep_metrics,
            reduce_args=([g.period for g in gaits[a:b]], gaits[a:b], duration),
        )
        for a, b in parts
    ]
    per_fish = [m for part in runner.map(simulate_batch, jobs, bar.update) for m in part]
    wall = time.perf_counter() - started
    base_model = build_model(settings, robot)
    rows = []
    for f, point in enumerate(points):
        metrics = per_fish[f]
        # every row names all swept parameters: the base value where this row keeps it
        full = {n: point.get(n, _base_value(n, base_gait, base_model)) for n in names}
        rows.append({'swept': swept[f], **full, **metrics})
    n_steps = int(round(duration / dt)) * len(points)
    info = {
        'fish': len(points),
        'wall_time_s': wall,
        'fish_steps_per_s': n_steps / wall,
        'backend': backend_name(backend),
        'scheduler': runner.scheduler,
        'tasks': len(parts),
        'identical': runner.identical,
    }
    return rows, info


def sweep_metrics(traj, periods, gaits, duration):
    """The sweep's metrics of every fish of ``traj`` (a task's part of the batch)."""
    out = []
    for f, (period, gait) in enumerate(zip(periods, gaits, strict=True)):
        metrics = _metrics(traj, f, period, duration, gait)
        metrics.pop('angular_impulse_per_cycle_N_m_s')
        metrics.pop('window_s')
        window = metrics.pop('metrics_window')
        # the window of every row, flat for the CSV: where, the first contact, and why
        metrics.update(
            window_start_s=window['start_s'],
            window_end_s=window['end_s'],
            first_wall_contact_s=window['first_wall_contact_s'],
            metrics_window=window['reason'],
        )
        out.append(metrics)
    return out


def _base_value(name, gait, model):
    if name in FIELDS:
        return getattr(gait, name)
    if name in ('current_x', 'current_y'):
        return model.fluid.current_m_s[0 if name == 'current_x' else 1]
    if name in ('K_p', 'K_d'):
        return float(np.mean(getattr(model, name)))
    if name in ('walls', 'tank_length', 'tank_width'):
        return float(getattr(model.walls, name if name == 'walls' else f'{name}_m'))
    if name in SERVO_PARAMETERS:
        return float(np.max(getattr(model.servos, SERVO_PARAMETERS[name])))
    return getattr(model.fluid, name)


def write_sweep(rows, varies, output, base_label='', grid=False):
    """sweep.csv of the rows and sweep.png (when matplotlib is installed): a panel per varied
    parameter, or for a grid of two parameters maps of speed and yaw rate; returns the paths
    ({'csv', 'png'})."""
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    keys = list(rows[0])
    csv_path = write_csv(
        out / 'sweep.csv', keys, ([cell(row.get(k)) for k in keys] for row in rows)
    )
    paths = {'csv': csv_path}
    try:
        from fish_dynamics_sim.plots import plot_sweep
    except ImportError:
        return paths
    paths['png'] = plot_sweep(rows, varies, out / 'sweep.png', base_label, grid)
    return paths
