"""FishNode's start-up parameters, in this process on a private rclpy context (no DDS):
a whole number given for a floating-point parameter is taken as that float, a text given
for it is refused with rclpy's type error, and a parameter the node does not declare (a
typo, or another node's) is said and dropped."""

import types

import pytest
import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterType
from rclpy.exceptions import InvalidParameterTypeException

from fish_cpg.node import CpgNode


def make(ros_args, **kwargs):
    context = rclpy.Context()
    rclpy.init(args=['test', '--ros-args', *ros_args], context=context)
    try:
        return CpgNode(context=context, **kwargs), context
    except Exception:
        rclpy.try_shutdown(context=context)
        raise


def test_a_whole_number_for_a_float_parameter_is_that_float():
    node, context = make(['-p', 'frequency:=2', '-p', 'rate:=100'])
    try:
        param = node.get_parameter('frequency')
        assert param.type_ == rclpy.Parameter.Type.DOUBLE and param.value == 2.0
        assert node.get_parameter('rate').value == 100.0
        # the descriptor is the node's own, not the untyped one of the override
        described = node.describe_parameter('frequency')
        assert described.type == ParameterType.PARAMETER_DOUBLE
        assert described.floating_point_range[0].to_value > 2.0
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_text_for_a_float_parameter_is_refused_with_the_type():
    with pytest.raises(InvalidParameterTypeException, match="frequency.*expecting type 'DOUBLE'"):
        make(['-p', 'frequency:=fast'])


def test_an_unknown_parameter_is_said_and_dropped(caplog):
    node, context = make(['-p', 'frequncy:=2.0', '-p', 'frequency:=1.5'])
    try:
        assert node.unknown_parameters() == ['frequncy']
        warned = []
        node.get_logger().warn = warned.append
        node.forget_unknown_parameters()
        assert len(warned) == 1 and "'frequncy'" in warned[0] and '2.0' in warned[0]
        assert not node.has_parameter('frequncy') and node.unknown_parameters() == []
        assert node.get_parameter('frequency').value == 1.5
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_status_is_published_under_the_node_s_name_stamped_now_or_as_given():
    node, context = make([])
    try:
        sent = []
        node.pub_diag = types.SimpleNamespace(publish=sent.append)
        before = node.get_clock().now().nanoseconds
        node.publish_status('gait', 'cpg', 1, 'slow', {'a': 1}, more=())
        after = node.get_clock().now().nanoseconds
        node.publish_status('gait', 'cpg', 0, 'fine', {}, stamp=Time(sec=7, nanosec=5))
        first, second = sent
        (status,) = first.status
        assert (status.name, status.hardware_id, status.message) == (
            '/fish/cpg: gait',
            'cpg',
            'slow',
        )
        assert status.level == 1 and {v.key: v.value for v in status.values}['a'] == '1'
        stamp = first.header.stamp.sec * 1_000_000_000 + first.header.stamp.nanosec
        assert before <= stamp <= after
        assert (second.header.stamp.sec, second.header.stamp.nanosec) == (7, 5)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
