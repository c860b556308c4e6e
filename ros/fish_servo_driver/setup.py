"""colcon/ament_python build of the ROS package fish_servo_driver (see ../README.md)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robofish_ament import setup_package  # noqa: E402

setup_package(
    __file__,
    executables={
        'fish-servo-driver': 'fish_servo_driver.node:main',
        'fish-servo-emulator': 'fish_servo_driver.emulator:main',
    },
)
