"""QoS profiles of the contract (imports rclpy; nodes only)."""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

from fish_msgs_py import contract

COMMAND = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)
SENSOR = qos_profile_sensor_data
TARGETS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)
RELIABLE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)
DEFAULT = QoSProfile(depth=10)

_BY_KIND = {
    contract.QOS_COMMAND: COMMAND,
    contract.QOS_LATCHED: LATCHED,
    contract.QOS_SENSOR: SENSOR,
    contract.QOS_TARGETS: TARGETS,
    contract.QOS_RELIABLE: RELIABLE,
    contract.QOS_DEFAULT: DEFAULT,
}


def for_topic(topic):
    """The QoS profile of a contract topic (a key of :data:`contract.TOPICS`)."""
    try:
        return _BY_KIND[contract.TOPICS[topic][1]]
    except KeyError:
        raise KeyError(
            f'{topic!r} is not a topic of the contract; known: {sorted(contract.TOPICS)}'
        ) from None
