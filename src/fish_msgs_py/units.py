"""Message fields as numbers, without a message package: stamps, planar orientation, angles.

Anything with ``sec`` and ``nanosec`` is a stamp (an rclpy message or one rosbags read);
anything with ``x``, ``y``, ``z``, ``w`` is a quaternion. The pure cores and the offline
tools use these as the nodes do (:mod:`fish_msgs_py.convert` builds the messages).
"""

import math


def time_seconds(stamp):
    """Seconds of a ``builtin_interfaces/Time`` (``sec + nanosec * 1e-9``)."""
    return stamp.sec + stamp.nanosec * 1e-9


def header_seconds(msg):
    """Seconds of a stamped message's ``header.stamp``."""
    return time_seconds(msg.header.stamp)


def yaw_of(q):
    """The yaw of a quaternion (x, y, z, w attributes), rad.

    A rotation about z alone (x = y = 0, as every node of the suite writes) gives
    2 atan2(z, w): the exact inverse of :func:`yaw_quaternion`, so the sim's unwrapped yaw
    comes back as it went out (within +-2 pi). Any other gives the yaw of its z-y-x Euler
    angles, in [-pi, pi].
    """
    if q.x == 0.0 and q.y == 0.0:
        return 2.0 * math.atan2(q.z, q.w)
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def wrap_angle(angle):
    """``angle`` (rad; a number or a numpy array) wrapped to [-pi, pi], the nearest remainder
    of 2 pi (IEEE ``remainder``: an odd multiple of pi keeps its sign, so a heading of pi,
    180 degrees, stays +pi): the suite's one angle wrap (headings, joint angles from the
    camera, turns)."""
    if isinstance(angle, (int, float)):
        return math.remainder(angle, 2.0 * math.pi)
    import numpy as np

    angle = np.asarray(angle, dtype=float)
    # round half to even, as remainder does: the same value for every element
    return angle - 2.0 * math.pi * np.round(angle / (2.0 * math.pi))


def yaw_quaternion(yaw):
    """(x, y, z, w) of a rotation by ``yaw`` rad about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)
