"""The vectorised environment's speed: FishVectorEnv('goto', 64) with random actions.

Printed: environment steps per second (one step = one decision of each fish's policy:
FRAMES_PER_ACTION camera frames of 33 ms, 264 integration steps of 1 ms per fish) with the
serial and the parallel numba kernel; then where the CPU time of serial steps goes (each
call timed): the numba kernel, the pilots (their pose filter, safety and observation each
frame), the batched cpg (GaitBatch) and the rest (the simulator's Python around the
kernel, the camera's noise and delay, rewards); and the kernel's own ceiling: the env
steps per second if all but the kernel took no time.

    nice -n 19 .venv/bin/python benchmarks/bench_vector_env.py [--fish 64] [--steps 5]
        [--repeats 6]

The speeds are the best of ``--repeats`` timed runs (the machine is shared), and per
CPU-second of this process too (the figure that other processes' load moves least; for the
serial kernel the same as wall time on an idle machine). It runs for well under a minute
(each kernel warmed with one step first, its numba compile cached by
``python -m fish_dynamics_sim.dynamics_numba``).
"""

import argparse
import os
import time
from contextlib import contextmanager

import numpy as np

from fish_cpg.generator import GaitBatch
from fish_dynamics_sim import dynamics_numba
from fish_learn.envs import FRAMES_PER_ACTION, FishVectorEnv
from fish_pilot.pilot import Pilot

#: (label, owner, attribute names) of each share of a step's time; the rest is what none of
#: them holds. None of them calls another.
PARTS = (
    ('numba kernel', dynamics_numba, ('integrate',)),
    ('pilots', Pilot, ('step', 'apply_action', 'add_pose')),
    ('cpg (GaitBatch)', GaitBatch, ('joint_targets', 'advance', 'set_gait')),
)


def speed(n, steps, kernel, repeats=1, spent=None):
    """(best env steps per wall second, best per CPU second of this process) of ``n`` fish
    over ``repeats`` runs of ``steps`` steps (after one to warm up), and the env; ``spent``
    (of :func:`timing_parts`) is set to 0 after the warm-up."""
    env = FishVectorEnv('goto', n, kernel=kernel)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    env.step(rng.uniform(-1, 1, (n, 4)))
    if spent is not None:
        spent.update(dict.fromkeys(spent, 0.0))
    wall, cpu = [], []
    for _ in range(repeats):
        actions = [rng.uniform(-1, 1, (n, 4)) for _ in range(steps)]
        t, c = time.perf_counter(), time.process_time()
        for a in actions:
            env.step(a)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return n * steps / min(wall), n * steps / min(cpu), env


@contextmanager
def timing_parts():
    """The CPU seconds of this process spent in each of :data:`PARTS` while inside (each
    call timed: what other processes take of the cores is left out)."""
    spent = {label: 0.0 for label, _, _ in PARTS}
    saved = []

    def timed(function, label):
        def call(*args, **kwargs):
            start = time.process_time()
            try:
                return function(*args, **kwargs)
            finally:
                spent[label] += time.process_time() - start

        return call

    for label, owner, names in PARTS:
        for name in names:
            saved.append((owner, name, owner.__dict__[name]))
            setattr(owner, name, timed(getattr(owner, name), label))
    try:
        yield spent
    finally:
        for owner, name, original in saved:
            setattr(owner, name, original)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--fish', type=int, default=64)
    parser.add_argument('--steps', type=int, default=5, help='steps per timed run')
    parser.add_argument('--repeats', type=int, default=6, help='timed runs per kernel')
    args = parser.parse_args()
    n, steps = args.fish, args.steps
    print(
        f'FishVectorEnv goto, {n} fish, random actions, {steps} steps after one to warm up; '
        f'a step = {FRAMES_PER_ACTION} frames = 264 integration steps of 1 ms per fish; '
        f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}'
    )
    for kernel in ('serial', 'parallel'):
        rate, per_cpu, _ = speed(n, steps, kernel, args.repeats)
        print(
            f'  {kernel:8s} kernel: {rate:7.0f} env steps/s (best of {args.repeats}; '
            f'{per_cpu:.0f} per CPU-second of the process)'
        )
    with timing_parts() as spent:
        _, per_cpu, env = speed(n, steps, 'serial', spent=spent)
    parts = dict(spent)
    total = n * steps / per_cpu
    parts['rest'] = total - sum(parts.values())
    print(f'where the CPU time of {steps} serial steps goes (each call of the parts timed):')
    for label, seconds in parts.items():
        print(f'  {label:16s} {seconds:6.3f} s  {100 * seconds / total:3.0f} %')
    kernel_s = parts['numba kernel']
    fish_steps = n * steps * FRAMES_PER_ACTION * env.fleet.steps_per_frame
    print(
        f'the serial kernel alone: {n * steps / kernel_s:.0f} env steps/s '
        f'({fish_steps / kernel_s / 1e6:.2f} M fish-steps of 1 ms per CPU-second in it): the '
        'ceiling of one core'
    )


if __name__ == '__main__':
    main()
