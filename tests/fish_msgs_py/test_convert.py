"""Converters build and read real common_interfaces messages (no rclpy.init needed)."""

import math

import numpy as np
import pytest

convert = pytest.importorskip('fish_msgs_py.convert', reason='needs the [ros] extra')

from fish_msgs_py import contract  # noqa: E402
from fish_msgs_py.errors import FishMsgsError, GaitCommandError  # noqa: E402
from fish_msgs_py.gait import PRESETS, GaitCommand  # noqa: E402


def test_gait_round_trips_through_std_msgs_string_with_its_motion_class():
    msg = convert.gait_to_string(PRESETS['s_turn'], 's_turn')
    assert 'motion_class: s_turn' in msg.data
    assert convert.string_to_gait(msg) == PRESETS['s_turn']


def test_gait_command_round_trips_through_std_msgs_string():
    command = GaitCommand.parse('{motion: c_turn, frequency: 2}')
    assert convert.string_to_gait_command(convert.gait_command_to_string(command)) == command
    with pytest.raises(GaitCommandError):
        convert.string_to_gait_command(convert.gait_command_to_string('{R: -1}'))


def test_joint_state_round_trips_and_reorders_by_name():
    msg = convert.joint_state([0.1, -0.2, 0.3], velocities=[1, 2, 3], stamp=12.5)
    assert list(msg.name) == ['joint_1', 'joint_2', 'joint_3']
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 500_000_000)
    pos, vel, eff = convert.joint_state_arrays(msg, ['joint_3', 'joint_1'])
    np.testing.assert_allclose(pos, [0.3, 0.1])
    np.testing.assert_allclose(vel, [3, 1])
    assert eff is None


@pytest.mark.parametrize(
    'build, words',
    [
        (lambda: convert.joint_state([0.1], names=['a', 'b']), '2 joint names for 1'),
        (lambda: convert.joint_state_arrays(convert.joint_state([0.1]), ['joint_2']), 'lacks'),
        (lambda: convert.joint_state_arrays(convert.joint_state([float('nan')])), 'non-finite'),
        (lambda: convert.polygon_stamped([[0, 0, 0]]), 'shape'),
        (lambda: convert.labelled_array([1, 2], ['a']), '1 labels for 2'),
        (lambda: convert.time_msg(-1.0), 'stamp'),
    ],
)
def test_malformed_inputs_raise_the_package_error(build, words):
    with pytest.raises(FishMsgsError, match=words):
        build()


def test_polygon_and_marker_carry_the_points_in_fish_head():
    points = np.array([[0.05, 0.0], [-0.1, 0.02], [-0.4, -0.05]])
    poly = convert.polygon_stamped(points, stamp=1.0)
    assert poly.header.frame_id == contract.FRAME_FISH_HEAD
    np.testing.assert_allclose(convert.polygon_points(poly), points, atol=1e-7)
    marker = convert.line_strip_marker(points)
    assert marker.type == marker.LINE_STRIP and marker.scale.x > 0 and marker.color.a == 1
    np.testing.assert_allclose(convert.marker_points(marker), points)


def test_labelled_array_names_each_value():
    msg = convert.labelled_array([1.0, 2.0, 3.0, 4.0], convert.CPG_STATE_LABELS)
    assert msg.layout.dim[0].label == 'b,m,phi,h_tail'
    assert convert.labelled_array_dict(msg) == {'b': 1.0, 'm': 2.0, 'phi': 3.0, 'h_tail': 4.0}


def test_odometry_twist_is_in_the_head_frame():
    # heading 90 deg (+y), moving along tank +y at 0.1 m/s and drifting along -x at 0.02:
    # forward 0.1, leftward +0.02 (tank -x is the head's left when it faces +y)
    msg = convert.odometry((1.0, 2.0, math.pi / 2), (-0.02, 0.1), -0.3, stamp=4.5)
    assert (msg.header.frame_id, msg.child_frame_id) == ('tank', 'fish_head')
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (4, 500_000_000)
    assert (msg.pose.pose.position.x, msg.pose.pose.position.y) == (1.0, 2.0)
    q = msg.pose.pose.orientation
    assert math.isclose(q.z, math.sqrt(0.5)) and math.isclose(q.w, math.sqrt(0.5))
    assert math.isclose(msg.twist.twist.linear.x, 0.1)
    assert math.isclose(msg.twist.twist.linear.y, 0.02)
    assert msg.twist.twist.angular.z == -0.3
