"""The learned pilot side by side with the integral LOS pilot, in the offline closed loop.

Both fly the same 50 seeded goals and 10 seeded paths (start poses and targets drawn by
fish_learn.envs.sample_episode from seeds 0..49 and 100..109, the tank's walls on) through
fish_pilot.offline.fly with the busy machine's camera (30 Hz, 2 mm and 0.05 rad of noise,
0.1 s delay: fish_learn.envs.BUSY_CAMERA, each run's noise seeded alike). Printed: arrival
rate, median and mean time to goal, path length of the centre of mass to arrival, wall
contacts, cross-track RMS (paths), cost of transport; a table (CSV) and a figure.

Also the vectorised environment's speed: environment steps per second with 64 fish, the
serial and the parallel numba kernel.

    .venv/bin/python benchmarks/bench_learned_pilot.py [--policy FILE] [-o DIR]
        [--goals 50] [--paths 10] [--no-speed]
"""

import argparse
import json
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fish_dynamics_sim.model import build_model
from fish_learn.envs import BUSY_CAMERA, FishVectorEnv, sample_episode
from fish_msgs_py.figures import save_figure
from fish_msgs_py.metrics import cost_of_transport
from fish_msgs_py.robot import PROTOTYPE
from fish_msgs_py.tables import write_csv
from fish_pilot.geometry import polyline_length
from fish_pilot.learned import shipped_policy_path
from fish_pilot.offline import default_pilot, flight_metrics, fly
from fish_pilot.pilot import AT_REST

GOAL_S = 60.0
PATH_S = 120.0


def _path_length(traj, until):
    t = traj.t
    sel = t <= (t[-1] if until is None else until) + 1e-9
    cm = traj.cm[0][sel][:: max(1, int(round(0.1 / (t[1] - t[0]))))]
    return float(np.sum(np.hypot(*np.diff(cm, axis=0).T)))


def _cot(traj, model, until):
    t = traj.t
    end = t[-1] if until is None else until
    power = np.maximum(traj.joint_torques()[0] * traj.joint_rates()[0], 0.0).sum(axis=1)
    length = _path_length(traj, until)
    speed = length / max(end, 1e-9)
    return cost_of_transport(t, power, float(np.sum(model.body.masses_kg)), speed, 0.0, end)


def run(controller, policy, task, seed, model):
    tank = default_pilot().tank
    pose, request = sample_episode(task, np.random.default_rng(seed), tank)
    settings = {'controller': controller}
    if controller == 'learned':
        settings['policy_file'] = str(policy)
    pilot = default_pilot(**settings)
    camera = replace(BUSY_CAMERA, seed=seed)
    result = fly(
        pilot,
        [(0.0, request)],
        GOAL_S if task == 'goto' else PATH_S,
        model=model,
        pose=pose,
        camera=camera,
        gait=AT_REST,
    )
    m = flight_metrics(result)
    until = m['reached_at_s']
    return {
        'controller': controller,
        'task': task,
        'seed': seed,
        'arrived': until is not None,
        'time_to_goal_s': until,
        'path_length_m': _path_length(result.trajectory, until),
        # the shortest way: straight to the goal, or along the path's polyline
        'straight_m': polyline_length([pose[:2], *(pilot.waypoints or [pilot.goal])]),
        'wall_contacts': m['wall_contacts'],
        'cross_track_rms_m': m['cross_track_rms_m'] if task == 'path' else None,
        'cost_of_transport': _cot(result.trajectory, model, until),
        'fence_events': m['fence_events'],
    }


def summary(rows):
    arrived = [r for r in rows if r['arrived']]
    times = [r['time_to_goal_s'] for r in arrived]
    cts = [r['cross_track_rms_m'] for r in rows if r['cross_track_rms_m'] is not None]
    cots = [r['cost_of_transport'] for r in arrived if r['cost_of_transport'] is not None]
    return {
        'runs': len(rows),
        'arrival_rate': len(arrived) / len(rows),
        'median_time_s': statistics.median(times) if times else None,
        'mean_time_s': statistics.fmean(times) if times else None,
        'mean_path_length_m': statistics.fmean(r['path_length_m'] for r in arrived)
        if arrived
        else None,
        'mean_path_over_straight': statistics.fmean(
            r['path_length_m'] / r['straight_m'] for r in arrived
        )
        if arrived
        else None,
        'wall_contacts': sum(r['wall_contacts'] for r in rows),
        'cross_track_rms_m': statistics.fmean(cts) if cts else None,
        'median_cost_of_transport': statistics.median(cots) if cots else None,
        'fence_events': sum(r['fence_events'] for r in rows),
    }


def speed(n=64, steps=10):
    out = {}
    rng = np.random.default_rng(0)
    for kernel in ('serial', 'parallel'):
        env = FishVectorEnv('goto', n, kernel=kernel)
        env.reset(seed=0)
        env.step(rng.uniform(-1, 1, (n, 4)))  # warm
        t = time.perf_counter()
        for _ in range(steps):
            env.step(rng.uniform(-1, 1, (n, 4)))
        out[kernel] = n * steps / (time.perf_counter() - t)
    return out


def plot(rows, output):
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    colours = {'los': 'tab:blue', 'learned': 'tab:orange'}
    for c in ('los', 'learned'):
        goal = [r for r in rows if r['controller'] == c and r['task'] == 'goto']
        t = [r['time_to_goal_s'] for r in goal if r['arrived']]
        axes[0].hist(t, bins=15, alpha=0.6, color=colours[c], label=f'{c} ({len(t)}/{len(goal)})')
        axes[1].scatter(
            [r['straight_m'] for r in goal if r['arrived']],
            [r['path_length_m'] for r in goal if r['arrived']],
            s=12,
            color=colours[c],
            label=c,
        )
        path = [r for r in rows if r['controller'] == c and r['task'] == 'path']
        axes[2].bar(
            [i + (0.2 if c == 'learned' else -0.2) for i in range(len(path))],
            [100 * (r['cross_track_rms_m'] or 0) for r in path],
            width=0.4,
            color=colours[c],
            label=c,
        )
    axes[0].set_xlabel('time to goal (s)')
    axes[0].set_ylabel('goals')
    axes[0].legend(fontsize=8)
    axes[1].plot([0, 3], [0, 3], color='0.6', lw=0.8)
    axes[1].set_xlabel('straight distance (m)')
    axes[1].set_ylabel('path length of the CM (m)')
    axes[1].legend(fontsize=8)
    axes[2].set_xlabel('seeded path')
    axes[2].set_ylabel('cross-track RMS (cm)')
    axes[2].legend(fontsize=8)
    return save_figure(
        fig, output, title='learned pilot against integral LOS (offline, busy camera)'
    )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--policy', default=str(shipped_policy_path()), help='policy.npz')
    parser.add_argument('-o', '--output', default='learn_output/bench')
    parser.add_argument('--goals', type=int, default=50)
    parser.add_argument('--paths', type=int, default=10)
    parser.add_argument('--no-speed', action='store_true')
    args = parser.parse_args(argv)
    if not Path(args.policy).is_file():
        print(f'no policy at {args.policy}: train one (make learn)', file=sys.stderr)
        return 2
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    model = build_model({}, PROTOTYPE)
    rows = []
    started = time.perf_counter()
    jobs = [('goto', s) for s in range(args.goals)] + [
        ('path', 100 + s) for s in range(args.paths)
    ]
    for i, (task, seed) in enumerate(jobs):
        for controller in ('los', 'learned'):
            rows.append(run(controller, args.policy, task, seed, model))
        print(f'\r{i + 1}/{len(jobs)} runs pairs', end='', file=sys.stderr, flush=True)
    print(file=sys.stderr)
    table = {}
    for c in ('los', 'learned'):
        for task in ('goto', 'path'):
            sel = [r for r in rows if r['controller'] == c and r['task'] == task]
            if sel:
                table[f'{c} {task}'] = summary(sel)
    keys = list(rows[0])
    write_csv(out / 'runs.csv', keys, [[r[k] for k in keys] for r in rows])
    heads = list(next(iter(table.values())))
    print(f'{"":14s}' + ''.join(f'{h[:18]:>20s}' for h in heads))
    for name, s in table.items():
        cells = ''.join(
            f'{"-" if v is None else (f"{v:.3g}" if isinstance(v, float) else v):>20}'
            for v in s.values()
        )
        print(f'{name:14s}' + cells)
    figures = {'table': table, 'wall_time_s': round(time.perf_counter() - started, 1)}
    if not args.no_speed:
        figures['vector_env_steps_per_s_64_fish'] = speed()
        print(
            'vectorised env, 64 fish: '
            + ', '.join(
                f'{k} {v:.0f} env steps/s'
                for k, v in figures['vector_env_steps_per_s_64_fish'].items()
            )
        )
    (out / 'bench.json').write_text(json.dumps(figures, indent=2) + '\n')
    try:
        print(plot(rows, out / 'learned_vs_los.png'))
    except ImportError:
        pass
    print(out / 'runs.csv')
    print(out / 'bench.json')
    return 0


if __name__ == '__main__':
    sys.exit(main())
