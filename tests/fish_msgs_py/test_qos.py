"""The recorder's and the player's QoS choices (fish_msgs_py.qos): they match every offer."""

import pytest

pytest.importorskip('rclpy', reason='QoS profiles are rclpy types (the [ros] extra)')

from rclpy.qos import DurabilityPolicy, ReliabilityPolicy  # noqa: E402

from fish_msgs_py import qos  # noqa: E402


def test_a_recorder_of_reliable_publishers_is_reliable_and_keeps_a_repair_window():
    sub = qos.subscription_qos([qos.TARGETS, qos.keep_last(10)])
    assert sub.reliability == ReliabilityPolicy.RELIABLE
    assert sub.durability == DurabilityPolicy.VOLATILE
    assert sub.depth == 1000  # 10 s of 100 Hz targets held while a gap is repaired


def test_one_best_effort_publisher_makes_the_recorder_best_effort_and_shallower():
    sub = qos.subscription_qos([qos.TARGETS, qos.SENSOR])
    assert sub.reliability == ReliabilityPolicy.BEST_EFFORT
    assert sub.depth == 200  # camera frames: 200 x 2.7 MB at most


def test_latched_only_when_every_publisher_is():
    assert qos.subscription_qos([qos.LATCHED]).durability == DurabilityPolicy.TRANSIENT_LOCAL
    mixed = qos.subscription_qos([qos.LATCHED, qos.TARGETS])
    assert mixed.durability == DurabilityPolicy.VOLATILE
    assert qos.subscription_qos([]).reliability == ReliabilityPolicy.BEST_EFFORT
