"""Stamps and planar orientation as numbers (fish_msgs_py.units), without ROS."""

import math
from types import SimpleNamespace as NS

import numpy as np
import pytest

from fish_msgs_py.units import header_seconds, time_seconds, wrap_angle, yaw_of, yaw_quaternion


def test_a_stamp_is_seconds_plus_nanoseconds():
    assert time_seconds(NS(sec=3, nanosec=250_000_000)) == pytest.approx(3.25)
    assert header_seconds(NS(header=NS(stamp=NS(sec=0, nanosec=1)))) == pytest.approx(1e-9)


@pytest.mark.parametrize('yaw', [0.0, 0.3, -2.9, math.pi, 4.0, -6.0])
def test_the_yaw_of_a_rotation_about_z_comes_back_as_it_went_out(yaw):
    x, y, z, w = yaw_quaternion(yaw)
    assert yaw_of(NS(x=x, y=y, z=z, w=w)) == pytest.approx(yaw, abs=1e-12)


def test_the_yaw_of_a_tilted_quaternion_is_its_euler_yaw():
    # 90 deg about z, then a small roll: the yaw stays 90 deg
    roll = 0.1
    q = NS(
        x=math.sin(roll / 2) * math.cos(math.pi / 4),
        y=math.sin(roll / 2) * math.sin(math.pi / 4),
        z=math.cos(roll / 2) * math.sin(math.pi / 4),
        w=math.cos(roll / 2) * math.cos(math.pi / 4),
    )
    assert yaw_of(q) == pytest.approx(math.pi / 2, abs=1e-12)


@pytest.mark.parametrize(
    'angle, wrapped',
    [
        (0.0, 0.0),
        (math.pi / 2, math.pi / 2),
        (3 * math.pi / 2, -math.pi / 2),
        (-3 * math.pi / 2, math.pi / 2),
        (7.0, 7.0 - 2 * math.pi),
        (-7.0, -7.0 + 2 * math.pi),
        (math.pi, math.pi),
        (-math.pi, -math.pi),
    ],
)
def test_an_angle_wraps_to_its_nearest_remainder_of_a_turn(angle, wrapped):
    assert wrap_angle(angle) == pytest.approx(wrapped, abs=1e-12)
    assert wrap_angle(angle) == math.remainder(angle, 2 * math.pi)  # the pilot's old wrap
    array = wrap_angle(np.array([angle, angle]))
    assert array == pytest.approx([wrapped, wrapped], abs=1e-9)
