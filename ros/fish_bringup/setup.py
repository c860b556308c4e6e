"""colcon/ament_python build of the ROS package fish_bringup (see ../README.md)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robofish_ament import setup_package  # noqa: E402

setup_package(
    __file__,
    executables={
        'fish': 'fish_bringup.cli:main',
        'fish-foxglove': 'fish_bringup.foxglove_bridge:main',
    },
    # share/fish_bringup/config: the system description, the nodes' parameter files and the
    # Foxglove layout
    data={'config': ['*.yaml', '*.json'], 'config/paths': ['*.yaml']},
    # `fish` on PATH once install/setup.bash is sourced (ros2 run fish_bringup fish works too)
    bin_scripts=['bin/fish'],
    # the Foxglove bridge's SDK has no rosdep key; its module foxglove comes from the
    # distribution foxglove-sdk (`pip install foxglove` is an unrelated project)
    pip_only={'foxglove': 'foxglove-sdk'},
)
