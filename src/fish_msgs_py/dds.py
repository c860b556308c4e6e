"""The suite's Fast DDS profiles: shared memory only for the participants that carry frames.

Fast DDS's default shared-memory segment (0.5 MB) is smaller than one camera frame, so frames
fall back to fragmented UDP, where best-effort ones are mostly lost (measured: about half at
640 x 480 and 30 Hz even on loopback with 4 MB socket buffers). The participants that carry
frames (the tracker, the sim's virtual camera, the recorder and the bag player) therefore load
``data/fastdds_profile.xml``: 32 MB shared-memory segments, and UDPv4.

Every other participant (the cpg, the sim's control loop, the servo driver, the ``fish``
command-line tools) has **no shared memory at all**: ``data/fastdds_control.xml`` (UDPv4),
or for runs kept on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)
``data/fastdds_control_localhost.xml`` (UDPv4 on 127.0.0.1, initial peer 127.0.0.1) with the
range set to SUBNET, because under LOCALHOST rmw_fastrtps adds its own shared-memory transport
to any profile's. Why (issue 10): Fast DDS 2.14 opens a peer's shared-memory port on the
first send to it (the first ACKNACK to a writer that just joined), and that opening can sleep
333 ms in the port's healthy check (``healthy_check_timeout_ms / 3``) while it holds the
participant's send lock: every ``publish()`` of a 50 Hz loop froze for about 330 ms in one
join of a participant in three. A participant without shared memory never opens such a port,
and no participant opens one for a joiner without it (``fish gait``, ``fish estop``).

A profile is chosen once per process, before rclpy starts, unless the user has set one of
their own (``FASTDDS_DEFAULT_PROFILES_FILE`` / ``FASTRTPS_DEFAULT_PROFILES_FILE``: kept as it
is; note that Fast DDS then ignores ``FASTDDS_BUILTIN_TRANSPORTS``, which only applies without
an XML profile). A choice made by the suite is marked (``FISH_DDS_AUTO``), so a suite program
started by another one chooses again for its own role. Other programs on the graph
(``ros2 topic echo``, RViz) that want the frames load the large-data profile:
``export FASTRTPS_DEFAULT_PROFILES_FILE=$(python -m fish_msgs_py.dds)``.
"""

import os
import sys
from pathlib import Path

from fish_msgs_py.resources import data_dir

# share/fish_msgs_py/data in a colcon workspace, fish_msgs_py/data in a pip install
DATA = data_dir('fish_msgs_py', __file__, 'data')
PROFILE = DATA / 'fastdds_profile.xml'  # large data: camera frames over 32 MB shared memory
CONTROL_PROFILE = DATA / 'fastdds_control.xml'  # no frames: UDPv4 only
CONTROL_LOCALHOST_PROFILE = DATA / 'fastdds_control_localhost.xml'  # the same, on 127.0.0.1
UDP_PROFILE = DATA / 'fastdds_udp.xml'  # FISH_DDS_UDP_ONLY=1: UDPv4, 4 MB buffers, for all
_VARIABLES = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE')
_RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
_LOCALHOST_ONLY = 'ROS_LOCALHOST_ONLY'
#: Set when the suite chose the profile: the pid of the process it was chosen for (a child
#: process of the suite chooses again).
AUTO = 'FISH_DDS_AUTO'
#: The discovery range the suite replaced (LOCALHOST), restored for a child's own choice.
_SAVED_RANGE = 'FISH_DDS_RANGE'
#: ``1`` or ``0`` forces the large-data profile on or off for a process.
LARGE_DATA = 'FISH_DDS_LARGE_DATA'
#: ``1``: every participant UDP only with large buffers (hosts that share one /dev/shm).
UDP_ONLY = 'FISH_DDS_UDP_ONLY'
#: The socket buffer the frame profiles ask for, bytes.
UDP_BUFFER_BYTES = 4 * 1024 * 1024


def use_suite_profile(environ=None, large_data=False):
    """Point Fast DDS at the suite's profile for this participant's role.

    Args:
        environ: the environment to change (default ``os.environ``).
        large_data: True for a participant that publishes or subscribes camera frames
            (``sensor_msgs/Image``): the shared-memory profile; False: a profile without
            shared memory. ``FISH_DDS_LARGE_DATA=1|0`` in the environment overrides it.

    Returns:
        The profile path in use, or None when the user's own settings were kept (a profile
        of their own, or another rmw).
    """
    env = os.environ if environ is None else environ
    mine = str(os.getpid())
    if env.get(AUTO) == mine and environ is None:  # chosen in this process already
        return env.get(_VARIABLES[0])
    clear_suite_choice(env)  # one made for another process: choose again for this role
    if any(env.get(v) for v in _VARIABLES):
        return None
    if env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    if env.get(LARGE_DATA) in ('0', '1'):
        large_data = env[LARGE_DATA] == '1'
    localhost = env.get(_RANGE) == 'LOCALHOST' or env.get(_LOCALHOST_ONLY) == '1'
    if env.get(UDP_ONLY) == '1':
        path = UDP_PROFILE
    elif large_data:
        path = PROFILE
    elif localhost:
        path = CONTROL_LOCALHOST_PROFILE
    else:
        path = CONTROL_PROFILE
    if localhost and path != PROFILE:
        # rmw adds its own shared memory under LOCALHOST (and ROS_LOCALHOST_ONLY=1 overrides
        # any range): go SUBNET, the profile itself keeps to 127.0.0.1 (or, UDP_PROFILE, to
        # the hosts it is for); the originals are saved for a child's own choice
        env[_SAVED_RANGE] = f'{env.get(_RANGE, "")},{env.get(_LOCALHOST_ONLY, "")}'
        env[_RANGE] = 'SUBNET'
        if _LOCALHOST_ONLY in env:
            env[_LOCALHOST_ONLY] = '0'
    for v in _VARIABLES:
        env[v] = str(path)
    env[AUTO] = mine if environ is None else 'parent'
    return str(path)


def clear_suite_choice(env):
    """Undo a choice the suite made in ``env`` (for another process): its profile variables
    and the discovery settings it replaced. A profile of the user's own is left as it is."""
    if env.get(AUTO):
        ours = {str(p) for p in (PROFILE, CONTROL_PROFILE, CONTROL_LOCALHOST_PROFILE, UDP_PROFILE)}
        for v in _VARIABLES:
            if env.get(v) in ours:
                env.pop(v)
        if _SAVED_RANGE in env:
            saved = (env.pop(_SAVED_RANGE).split(',') + ['', ''])[:2]
            for name, value in zip((_RANGE, _LOCALHOST_ONLY), saved, strict=True):
                if value:
                    env[name] = value
                else:
                    env.pop(name, None)
        env.pop(AUTO, None)
    return env


def socket_buffer_limits():
    """(rmem_max, wmem_max) of this host in bytes, or None where they cannot be read."""
    out = []
    for name in ('rmem_max', 'wmem_max'):
        try:
            out.append(int(Path(f'/proc/sys/net/core/{name}').read_text()))
        except (OSError, ValueError):
            return None
    return tuple(out)


def describe(environ=None):
    """One line: which profile this process uses and why (for logs)."""
    env = os.environ if environ is None else environ
    path = env.get(_VARIABLES[0]) or env.get(_VARIABLES[1])
    if not path:
        return 'Fast DDS defaults'
    role = {
        str(PROFILE): 'camera frames: shared memory',
        str(CONTROL_PROFILE): 'control: UDP',
        str(CONTROL_LOCALHOST_PROFILE): 'control: UDP on 127.0.0.1',
        str(UDP_PROFILE): 'UDP only, large buffers',
    }.get(path)
    return f'{Path(path).name} ({role})' if role else f'{path} (your own profile)'


if __name__ == '__main__':
    print(CONTROL_PROFILE if '--control' in sys.argv[1:] else PROFILE)
    sys.exit(0)
