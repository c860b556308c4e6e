"""The servo model: its cost per step, and the fish's speed against frequency with a hobby
servo's speed limit (prints figures, asserts nothing).

    .venv/bin/python benchmarks/bench_servos.py [--plot servo_speed.png]
"""

import argparse
import time

import numpy as np

from fish_dynamics_sim.model import FishModel, Servos, Walls
from fish_dynamics_sim.simulator import Simulator
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py.gait import PRESETS
from fish_msgs_py.metrics import swimming_metrics

#: A hobby servo: 0.1 s per 60 degrees.
HOBBY_SPEED_RAD_S = np.radians(60) / 0.1
FREQUENCIES_HZ = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0)


def steps_per_second(servos, backend, fish=1, duration=2.0, rounds=3):
    model = FishModel(walls=Walls(walls=False), servos=servos)
    times, table = gait_targets(
        PRESETS['cruising_straight'].replace(frequency=3.0), duration + 0.5
    )
    best = 0.0
    for _ in range(rounds):
        sim = Simulator([model] * fish, backend=backend)
        sim.warm_up()
        start = time.perf_counter()
        sim.run(times, table, duration)
        best = max(best, fish * duration / sim.dt / (time.perf_counter() - start))
    return best


def speeds(servos, duration=12.0):
    """Mean speed (m/s, the design's metric) of cruising_straight at each frequency."""
    model = FishModel(walls=Walls(walls=False), servos=servos)
    tables = []
    for f in FREQUENCIES_HZ:
        times, table = gait_targets(
            PRESETS['cruising_straight'].replace(frequency=f), duration + 0.5
        )
        tables.append(table)
    sim = Simulator([model] * len(FREQUENCIES_HZ))
    traj = sim.run(times, np.stack(tables), duration)
    out = []
    for i, f in enumerate(FREQUENCIES_HZ):
        m = swimming_metrics(traj.t, traj.cm[i], traj.link_angles()[i, :, 0], 1.0 / f)
        out.append((m['mean_speed_m_s'], float(traj.speed_limited_share()[i].max())))
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--plot', help='write the speed against frequency figure here')
    args = parser.parse_args()
    on = Servos(max_speed_rad_s=HOBBY_SPEED_RAD_S, max_torque_N_m=0.2, deadband_rad=0.005)
    print('cost (cruising_straight at 3 Hz, 1 ms steps, best of 3):')
    for backend, fish in (('numba', 1), ('numba', 8), ('numpy', 1)):
        off = steps_per_second(Servos(), backend, fish, 2.0 if backend == 'numba' else 0.5)
        all_on = steps_per_second(on, backend, fish, 2.0 if backend == 'numba' else 0.5)
        print(
            f'  {backend:5} x{fish}: servos off {off:9.0f} fish-steps/s, all three limits on '
            f'{all_on:9.0f} ({all_on / off:.2f})'
        )
    print(
        f'\ncruising_straight in open water, 12 s, PD alone and with a '
        f'{HOBBY_SPEED_RAD_S:.1f} rad/s servo:'
    )
    free = speeds(Servos())
    limited = speeds(Servos(max_speed_rad_s=HOBBY_SPEED_RAD_S))
    print('| frequency, Hz | speed, PD alone, m/s | speed, servo, m/s | at the limit |')
    print('|---|---|---|---|')
    for f, (a, _), (b, share) in zip(FREQUENCIES_HZ, free, limited, strict=True):
        print(f'| {f:g} | {a:.3f} | {b:.3f} | {100 * share:.0f} % |')
    if args.plot:
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot(FREQUENCIES_HZ, [a for a, _ in free], 'o-', label='PD joints (the paper)')
        ax.plot(
            FREQUENCIES_HZ,
            [b for b, _ in limited],
            's-',
            label=f'servos at {HOBBY_SPEED_RAD_S:.1f} rad/s',
        )
        ax.set_xlabel('frequency, Hz')
        ax.set_ylabel('mean speed, m/s')
        ax.set_title('cruising_straight')
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f'wrote {args.plot}')


if __name__ == '__main__':
    main()
