"""colcon/ament_python build of the ROS package fish_bringup (see ../README.md)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robofish_ament import setup_package  # noqa: E402

setup_package(
    __file__,
    executables={'fish': 'fish_bringup.cli:main'},
    # share/fish_bringup/config: the system description and the nodes' parameter files
    data={'config': ['*.yaml'], 'config/paths': ['*.yaml']},
    # `fish` on PATH once install/setup.bash is sourced (ros2 run fish_bringup fish works too)
    bin_scripts=['bin/fish'],
)
