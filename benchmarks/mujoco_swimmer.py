"""Optional side-by-side figure: MuJoCo stepping an equivalent 6-link swimmer at 1 ms.

Not the paper's model: MuJoCo's own ellipsoid fluid model on six links of the prototype's
sizes and masses, hinge joints with position actuators (kp = 100) and joint damping 0.1,
in water. It times the physics only, for scale. Needs `pip install mujoco`.
Run: python benchmarks/mujoco_swimmer.py [--duration S]
"""

import argparse
import time

import numpy as np

from fish_dynamics_sim.model import (
    PROTOTYPE_HEIGHT_SEMI_AXIS_M,
    PROTOTYPE_LENGTHS_M,
    PROTOTYPE_MASSES_KG,
    PROTOTYPE_WIDTH_SEMI_AXIS_M,
)


def swimmer_xml(dt=0.001):
    bodies, close = [], []
    for i, (length, mass, a, b) in enumerate(
        zip(
            PROTOTYPE_LENGTHS_M,
            PROTOTYPE_MASSES_KG,
            PROTOTYPE_HEIGHT_SEMI_AXIS_M,
            PROTOTYPE_WIDTH_SEMI_AXIS_M,
            strict=True,
        )
    ):
        pos = '0 0 0' if i == 0 else f'{-PROTOTYPE_LENGTHS_M[i - 1] / 2 - length / 2} 0 0'
        joint = (
            ''
            if i == 0
            else (
                f'<joint name="j{i}" type="hinge" axis="0 0 1" '
                f'pos="{length / 2} 0 0" damping="0.1"/>'
            )
        )
        root = '<freejoint/>' if i == 0 else ''
        bodies.append(
            f'<body name="l{i}" pos="{pos}">{root}{joint}'
            f'<geom type="ellipsoid" size="{length / 2} {b} {a}" mass="{mass}" '
            f'fluidshape="ellipsoid"/>'
        )
        close.append('</body>')
    actuators = ''.join(f'<position joint="j{i}" kp="100"/>' for i in range(1, 6))
    return f"""<mujoco><option timestep="{dt}" density="1000" viscosity="0.001"
    gravity="0 0 0" integrator="implicitfast"/>
    <worldbody>{''.join(bodies)}{''.join(close)}</worldbody>
    <actuator>{actuators}</actuator></mujoco>"""


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=20.0)
    args = parser.parse_args()
    try:
        import mujoco
    except ImportError:
        print('mujoco is not installed (pip install mujoco): nothing to compare')
        return
    model = mujoco.MjModel.from_xml_string(swimmer_xml())
    data = mujoco.MjData(model)
    steps = int(args.duration / model.opt.timestep)
    phase = np.arange(5) * 0.6
    t0 = time.perf_counter()
    for k in range(steps):
        data.ctrl[:] = 0.4 * np.sin(2 * np.pi * k * model.opt.timestep - phase)
        mujoco.mj_step(model, data)
    wall = time.perf_counter() - t0
    print(
        f'mujoco {mujoco.__version__}, 6-link swimmer, dt 1 ms, implicitfast, ellipsoid '
        f'fluid: {args.duration / wall:.0f} sim-s/wall-s (one fish, Python loop setting '
        f'ctrl each step); moved {np.linalg.norm(data.qpos[:2]):.3f} m'
    )


if __name__ == '__main__':
    main()
