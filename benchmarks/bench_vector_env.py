"""The vectorised environment's speed: FishVectorEnv('goto', 64) with random actions.

Printed: environment steps per second (one step = one decision of each fish's policy:
FRAMES_PER_ACTION camera frames of 33 ms, 264 integration steps of 1 ms per fish) with the
serial and the parallel numba kernel; then a cProfile of serial steps split into the numba
kernel, the pilots (their pose filter, safety and observation each frame), the batched cpg
(GaitBatch) and the rest (the simulator's Python around the kernel, the camera's noise and
delay, rewards); and the kernel's own ceiling: the env steps per second if all but the
kernel took no time.

    nice -n 19 .venv/bin/python benchmarks/bench_vector_env.py [--fish 64] [--steps 10]

It runs for well under a minute (each kernel warmed with one step first, its numba
compile cached by ``python -m fish_dynamics_sim.dynamics_numba``).
"""

import argparse
import cProfile
import os
import pstats
import time

import numpy as np

from fish_learn.envs import FRAMES_PER_ACTION, FishVectorEnv

#: (label, file name ending, function names) of each share of the profile; the rest is
#: what none of them holds.
PARTS = (
    ('numba kernel', 'dynamics_numba.py', ('integrate',)),
    ('pilots', 'fish_pilot/pilot.py', ('step', 'apply_action', 'add_pose')),
    ('cpg (GaitBatch)', 'fish_cpg/generator.py', ('joint_targets', 'advance', 'set_gait')),
)


def speed(n, steps, kernel, profile=None):
    """Env steps per second of ``n`` fish over ``steps`` steps (after one to warm up)."""
    env = FishVectorEnv('goto', n, kernel=kernel)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    env.step(rng.uniform(-1, 1, (n, 4)))
    actions = [rng.uniform(-1, 1, (n, 4)) for _ in range(steps)]
    if profile is not None:
        profile.enable()
    t = time.perf_counter()
    for a in actions:
        env.step(a)
    wall = time.perf_counter() - t
    if profile is not None:
        profile.disable()
    return n * steps / wall, env


def split(profile):
    """{label: seconds} of the profile's parts, 'rest' and 'total'."""
    stats = pstats.Stats(profile).stats
    total = max(ct for (_, _, name), (_, _, _, ct, _) in stats.items() if name == 'step')
    out = {}
    for label, ending, names in PARTS:
        out[label] = sum(
            ct
            for (path, _, name), (_, _, _, ct, _) in stats.items()
            if path.endswith(ending) and name in names
        )
    out['rest'] = total - sum(out.values())
    out['total'] = total
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--fish', type=int, default=64)
    parser.add_argument('--steps', type=int, default=10)
    args = parser.parse_args()
    n, steps = args.fish, args.steps
    print(
        f'FishVectorEnv goto, {n} fish, random actions, {steps} steps after one to warm up; '
        f'a step = {FRAMES_PER_ACTION} frames = 264 integration steps of 1 ms per fish; '
        f'{os.cpu_count()} cores'
    )
    for kernel in ('serial', 'parallel'):
        rate, _ = speed(n, steps, kernel)
        print(f'  {kernel:8s} kernel: {rate:7.0f} env steps/s')
    profile = cProfile.Profile()
    rate, env = speed(n, steps, 'serial', profile)
    parts = split(profile)
    total = parts.pop('total')
    print(f'cProfile of the serial steps ({rate:.0f} env steps/s under the profiler):')
    for label, seconds in parts.items():
        print(f'  {label:16s} {seconds:6.3f} s  {100 * seconds / total:3.0f} %')
    kernel_s = parts['numba kernel']
    fish_steps = n * steps * FRAMES_PER_ACTION * env.fleet.steps_per_frame
    print(
        f'the serial kernel alone: {n * steps / kernel_s:.0f} env steps/s '
        f'({fish_steps / kernel_s / 1e6:.2f} M fish-steps/s of 1 ms): the ceiling of one core'
    )


if __name__ == '__main__':
    main()
