"""Benchmark of the tank's walls: what they cost per step, and what a contact looks like.

Prints, asserts nothing:
  * one fish (numba, one core) at 1 ms and 10 ms: the cost of a step in open water (walls
    off), with the walls far away (the default start at the tank's centre) and against a
    wall (cruising into it from 1 cm, so it presses and slides along it all the run);
    the numpy fallback at 10 ms;
  * a batch of 100 fish (all cores) cruising into a wall, walls on and off: fish-steps/s;
  * the contact: a fish coasting nose first at 0.3 and 0.5 m/s into a wall (no motor,
    joints held straight), at 1 ms and 10 ms: the deepest penetration of its surface, the
    rebound speed, the energy left, the contacts counted; and cruising_straight from 0.5 m:
    when the nose reaches the wall and how far it gets from it afterwards.

Run: python benchmarks/bench_walls.py [--duration S]
"""

import argparse
import os
import platform
import time

import numpy as np

from fish_dynamics_sim import dynamics_numba
from fish_dynamics_sim.model import FishModel, Walls
from fish_dynamics_sim.simulator import DEFAULT_POSE, Simulator
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py.gait import PRESETS


def nose_pose(model, gap_m):
    """fish_head's pose heading +x with the nose's surface ``gap_m`` before the wall x = L."""
    return (
        model.walls.tank_length_m - gap_m - model.body.lengths_m[0] / 2 - model.body.width_m[0],
        model.walls.tank_width_m / 2,
        0.0,
    )


def cost_per_step(cases, dt, duration, backend='numba', repeat=5, n_fish=1):
    """Wall s per fish-step of each (model, pose) case, the best of ``repeat`` rounds that
    run every case in turn (so a busy spell of the machine hits them alike); and the last
    trajectory of each."""
    times, table = gait_targets(PRESETS['cruising_straight'], duration + 0.5)
    sims = []
    for model, pose in cases:
        sim = Simulator([model] * n_fish, dt=dt, backend=backend, poses=pose, parallel=n_fish > 1)
        sim.warm_up()
        sims.append((sim, pose))
    best = [np.inf] * len(cases)
    trajs = [None] * len(cases)
    for _ in range(repeat):
        for k, (sim, pose) in enumerate(sims):
            sim.reset(pose)
            t0 = time.perf_counter()
            trajs[k] = sim.run(times, table, duration, record_dt=0.05)
            best[k] = min(best[k], time.perf_counter() - t0)
    steps = int(round(duration / dt)) * n_fish
    return [b / steps for b in best], trajs


def contact_figures(speed, dt):
    model = FishModel()
    sim = Simulator(model, dt=dt, poses=nose_pose(model, 0.02))
    n = model.n
    sim.y[0, 2 * n + 2 :] = (speed, 0.0)
    traj = sim.run(np.array([0.0]), np.zeros((1, model.n_joints)), 1.0, record_dt=dt)
    return (
        -traj.wall_clearance()[0].min(),
        -traj.cm_velocity[0, :, 0].min(),
        int(traj.wall_contacts[0]),
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=5.0, help='simulated s per run')
    args = parser.parse_args()
    d = args.duration
    print(
        f'python {platform.python_version()}, numpy {np.__version__}, numba '
        f'{dynamics_numba.numba.__version__ if dynamics_numba.AVAILABLE else "absent"}, '
        f'{os.cpu_count()} cores, {platform.machine()}'
    )
    walled, open_water = FishModel(), FishModel(walls=Walls(walls=False))
    centre = DEFAULT_POSE
    at_wall = nose_pose(walled, 0.01)
    print(f'one fish, cruising_straight, {d:g} s, best of 5 interleaved rounds (us per step)')
    for dt in (0.001, 0.01):
        (free, far, near), trajs = cost_per_step(
            [(open_water, centre), (walled, centre), (walled, at_wall)], dt, d
        )
        print(
            f'  numba dt {dt * 1e3:2.0f} ms: open water {free * 1e6:6.2f}, walls far '
            f'{far * 1e6:6.2f} ({100 * (far / free - 1):+.0f} %), against a wall '
            f'{near * 1e6:6.2f} ({100 * (near / free - 1):+.0f} %; '
            f'{int(trajs[2].wall_contacts[0])} contacts)'
        )
    (free, near), _ = cost_per_step(
        [(open_water, centre), (walled, at_wall)], 0.01, 1.0, 'numpy', 1
    )
    print(
        f'  numpy dt 10 ms: open water {free * 1e6:6.0f}, against a wall {near * 1e6:6.0f} '
        f'({100 * (near / free - 1):+.0f} %)'
    )
    print(f'100 fish cruising into a wall, dt 1 ms, {d:g} s, all cores')
    (on, off), _ = cost_per_step(
        [(walled, at_wall), (open_water, at_wall)], 0.001, d, n_fish=100, repeat=2
    )
    print(f'  walls on {1 / on:12,.0f} fish-steps/s, walls off {1 / off:12,.0f}')
    print('a fish coasting nose first into a wall, joints held straight (1 s)')
    for speed in (0.3, 0.5):
        for dt in (0.001, 0.01):
            depth, rebound, contacts = contact_figures(speed, dt)
            print(
                f'  {speed:.1f} m/s, dt {dt * 1e3:2.0f} ms: deepest {depth * 1e3:5.2f} mm, '
                f'back at up to {rebound:.3f} m/s, {contacts} contact(s)'
            )
    print('cruising_straight at a wall from 0.5 m (12 s)')
    for dt in (0.001, 0.01):
        model = FishModel()
        times, table = gait_targets(PRESETS['cruising_straight'], 12.5)
        traj = Simulator(model, dt=dt, poses=nose_pose(model, 0.5)).run(
            times, table, 12.0, record_dt=dt
        )
        gap = traj.wall_clearance()[0]
        nose = gap[:, 0]  # the head link's surface
        first = int(np.argmax(nose < 1e-3))
        print(
            f'  dt {dt * 1e3:2.0f} ms: nose at the wall after {traj.t[first]:.2f} s, then at '
            f'most {nose[first:].max() * 1e3:.0f} mm off it; deepest {-gap.min() * 1e3:.2f} '
            f'mm; {int(traj.wall_contacts[0])} contacts'
        )


if __name__ == '__main__':
    main()
