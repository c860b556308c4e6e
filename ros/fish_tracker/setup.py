"""colcon/ament_python build of the ROS package fish_tracker (see ../README.md)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robofish_ament import setup_package  # noqa: E402

setup_package(
    __file__,
    executables={
        'fish-tracker': 'fish_tracker.node:main',
        'fish-camera': 'fish_tracker.camera_node:main',
    },
)
