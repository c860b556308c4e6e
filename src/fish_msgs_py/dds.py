"""The suite's Fast DDS profile: large shared-memory segments for camera frames.

Fast DDS's default shared-memory segment (0.5 MB) is smaller than one camera frame, so
frames fall back to fragmented UDP and best-effort ones are mostly lost. Every node of the
suite (and the ``fish`` tools that join the graph) therefore loads
``fish_msgs_py/data/fastdds_profile.xml`` before rclpy starts, unless the user has set a
profile of their own. Other programs on the graph (``ros2 topic echo``, RViz) can load the
same file: ``export FASTRTPS_DEFAULT_PROFILES_FILE=$(python -m fish_msgs_py.dds)``.
"""

import os
import sys
from pathlib import Path

PROFILE = Path(__file__).resolve().parent / 'data' / 'fastdds_profile.xml'
_VARIABLES = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE')


def use_suite_profile(environ=None):
    """Point Fast DDS at the suite's profile unless a profile or another rmw is chosen.

    Returns:
        The profile path in use, or None when the user's own settings were kept.
    """
    env = os.environ if environ is None else environ
    if any(env.get(v) for v in _VARIABLES):
        return None
    if env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    for v in _VARIABLES:
        env[v] = str(PROFILE)
    return str(PROFILE)


if __name__ == '__main__':
    print(PROFILE)
    sys.exit(0)
