"""colcon/ament_python build of the ROS package fish_dynamics_sim (see ../README.md)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robofish_ament import setup_package  # noqa: E402

setup_package(
    __file__,
    executables={
        'fish-sim': 'fish_dynamics_sim.node:main',
        'fish-sim-camera': 'fish_dynamics_sim.camera_node:main',
    },
    pip_only=['cma'],  # CMA-ES of fish fit --method cmaes and fish optimize
)
