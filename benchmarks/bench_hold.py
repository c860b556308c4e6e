"""The sim node's ``target_interpolation``: the cruising speed with the cpg's 50 Hz targets
ramped (``linear``, the default: each target reached one interval after its stamp, through the
node's own :class:`~fish_dynamics_sim.realtime.TargetRamp`) against held (``hold``: a step at
each stamp, as a bare servo board). Offline, no ROS graph; prints figures, asserts nothing.

    .venv/bin/python benchmarks/bench_hold.py [--gait cruising_straight] [--duration 20]
"""

import argparse

import numpy as np

from fish_dynamics_sim.model import build_model
from fish_dynamics_sim.realtime import TargetRamp
from fish_dynamics_sim.simulator import Simulator
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py.gait import PRESETS
from fish_msgs_py.metrics import swimming_metrics

RATE_HZ = 50.0  # the cpg's control_rate
STEP_S = 1e-6  # a held target's step: well within one 1 ms integration step


def ramped(times, table):
    """The series the sim node follows with ``target_interpolation: linear``."""
    ramp = TargetRamp(table.shape[1], t=0.0, interval=1.0 / RATE_HZ, keep=times.size + 1)
    for t, row in zip(times, table, strict=True):
        ramp.add(t, row)
    return ramp.series()


def held(times, table):
    """The series of ``target_interpolation: hold``: each target from its stamp to the next."""
    t = np.repeat(times, 2)[1:]
    t[1::2] -= STEP_S
    t = np.append(t, times[-1] + 1.0 / RATE_HZ)
    return t, np.repeat(table, 2, axis=0)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--gait', default='cruising_straight', choices=sorted(PRESETS))
    parser.add_argument('--duration', type=float, default=20.0)
    args = parser.parse_args()
    gait = PRESETS[args.gait]
    times, table = gait_targets(gait, args.duration + 1.0, rate_hz=RATE_HZ)
    print(f'{args.gait}, {RATE_HZ:g} Hz targets, {args.duration:g} s from rest, open water:')
    for name, (t, v) in (('linear', ramped(times, table)), ('hold', held(times, table))):
        sim = Simulator(build_model({'walls': 0.0}))
        traj = sim.run(t, v, args.duration, record_dt=0.01)
        metrics = swimming_metrics(
            traj.t, traj.cm[0], traj.link_angles()[0, :, 0], 1.0 / gait.frequency
        )
        print(f'  target_interpolation {name:6}: mean_speed_m_s {metrics["mean_speed_m_s"]:.3f}')


if __name__ == '__main__':
    main()
