"""Session-wide test setup: a private ROS domain so parallel runs never cross-talk.

The environment is set before anything imports rclpy, and every subprocess a test starts
inherits it.
"""

import os
import random

if 'FISH_TEST_DOMAIN_ID' in os.environ:
    os.environ['ROS_DOMAIN_ID'] = os.environ['FISH_TEST_DOMAIN_ID']
else:
    os.environ['ROS_DOMAIN_ID'] = str(random.Random(os.getpid()).randint(11, 99))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('MPLBACKEND', 'Agg')

from fish_msgs_py.dds import use_suite_profile  # noqa: E402

use_suite_profile(large_data=True)  # the probes publish and subscribe camera frames too
