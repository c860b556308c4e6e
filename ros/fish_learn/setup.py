"""colcon/ament_python build of the ROS package fish_learn (see ../README.md)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robofish_ament import setup_package  # noqa: E402

setup_package(
    __file__,
    executables={},
    # no rosdep keys: the learn extra (gymnasium, stable-baselines3, torch for the CPU)
    pip_only={
        'gymnasium': 'gymnasium',
        'stable_baselines3': 'stable-baselines3',
        'torch': 'torch',
    },
)
