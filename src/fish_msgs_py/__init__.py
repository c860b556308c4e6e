"""The interface contract of the robotic fish suite, in Python.

Importing this package needs no ROS: :mod:`~fish_msgs_py.contract` (names, frames, the sign
convention) and :mod:`~fish_msgs_py.gait` (gaits, commands, presets) are pure Python.
:mod:`~fish_msgs_py.convert` (message converters) needs the ROS message packages and
:mod:`~fish_msgs_py.qos` needs rclpy.
"""

from fish_msgs_py.errors import FishMsgsError, GaitCommandError
from fish_msgs_py.gait import (
    DEFAULT_GAIT,
    FIELDS,
    PRESETS,
    Gait,
    GaitCommand,
    parse_gait_command,
)

__all__ = [
    'DEFAULT_GAIT',
    'FIELDS',
    'PRESETS',
    'FishMsgsError',
    'Gait',
    'GaitCommand',
    'GaitCommandError',
    'parse_gait_command',
]
