"""QoS profiles of the contract, and publishers set up from it (imports rclpy; nodes only)."""

import importlib

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

from fish_msgs_py import contract


def keep_last(depth, reliable=True, latched=False):
    """A keep-last profile: reliable or best effort, transient local or volatile."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


COMMAND = keep_last(10)
LATCHED = keep_last(1, latched=True)
SENSOR = qos_profile_sensor_data
TARGETS = keep_last(5)
RELIABLE = keep_last(10)
DEFAULT = QoSProfile(depth=10)
#: cmd_vel: only the newest command matters, and a best-effort reader matches every writer
#: (teleop_twist_keyboard's reliable one, a joystick's best-effort one)
LATEST = keep_last(1, reliable=False)

_BY_KIND = {
    contract.QOS_COMMAND: COMMAND,
    contract.QOS_LATCHED: LATCHED,
    contract.QOS_SENSOR: SENSOR,
    contract.QOS_TARGETS: TARGETS,
    contract.QOS_RELIABLE: RELIABLE,
    contract.QOS_DEFAULT: DEFAULT,
    contract.QOS_LATEST: LATEST,
}


def for_topic(topic):
    """The QoS profile of a contract topic (a key of :data:`contract.TOPICS`)."""
    try:
        return _BY_KIND[contract.TOPICS[topic][1]]
    except KeyError:
        raise KeyError(
            f'{topic!r} is not a topic of the contract; known: {sorted(contract.TOPICS)}'
        ) from None


def message_class(msgtype):
    """The Python class of ``pkg/msg/Name`` (rosidl_runtime_py is not on PyPI)."""
    pkg, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def publisher(node, topic, name=None):
    """A publisher of a contract topic with the contract's type and QoS.

    Args:
        node: the rclpy node.
        topic: a key of :data:`contract.TOPICS` (relative to the node's namespace).
        name: the name to publish on when it is not ``topic`` (an absolute one).
    """
    profile = for_topic(topic)  # a topic not in the contract: a KeyError naming the known
    return node.create_publisher(
        message_class(contract.TOPICS[topic][0]), topic if name is None else name, profile
    )


def subscription(node, topic, callback, name=None, depth=None):
    """A subscription to a contract topic with the contract's type and QoS (the arguments
    as :func:`publisher`'s); ``depth``: keep only that many messages (the newest), with the
    contract's reliability and durability."""
    profile = for_topic(topic)
    if depth is not None:
        profile = QoSProfile(
            depth=depth, reliability=profile.reliability, durability=profile.durability
        )
    return node.create_subscription(
        message_class(contract.TOPICS[topic][0]),
        topic if name is None else name,
        callback,
        profile,
    )


# --- QoS as rosbag2 records it -------------------------------------------------------------


def to_bag_qos(profile):
    """An rclpy QoSProfile as rosbags' Qos (for metadata.yaml's offered_qos_profiles)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def t(d):
        ns = d.nanoseconds
        return QosTime(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)

    return Qos(
        history=QosHistory[profile.history.name],
        depth=int(profile.depth),
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=t(profile.deadline),
        lifespan=t(profile.lifespan),
        liveliness=QosLiveliness[profile.liveliness.name],
        liveliness_lease_duration=t(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def matching(offers, depth, reliable_when_none):
    """The profile that matches every offer and keeps all it can: reliable if every offer
    is, latched if every offer is (and there is one). ``offers``: (reliable, latched) pairs.
    """
    offers = list(offers)
    reliable = all(r for r, _ in offers) if offers else reliable_when_none
    latched = bool(offers) and all(lt for _, lt in offers)
    return keep_last(depth, reliable=reliable, latched=latched)


def from_bag_qos(qos_list, depth=100):
    """The profile to republish with: reliable/latched if every recorded offer (rosbags
    Qos) was (reliable and volatile, rosbag2's default, when the bag recorded none)."""
    return matching(
        (
            (q.reliability.name == 'RELIABLE', q.durability.name == 'TRANSIENT_LOCAL')
            for q in qos_list
        ),
        depth,
        reliable_when_none=True,
    )


def subscription_qos(offered):
    """What a recorder asks for so it matches every publisher (rclpy profiles offered) and
    drops nothing it can keep.

    Depth: 1000 for a reliable topic, 200 for a best-effort one. A reliable reader holds
    the samples after a gap until the writer repairs it (Fast DDS's heartbeat comes every
    3 s by default, later on a busy machine); with 200 at 100 Hz the gap was given up as lost
    (12 of 300 joint targets, once, with both cores loaded). Best-effort topics carry the
    camera's frames (2.7 MB each at 1280 x 720): 200 of them is already 540 MB.
    """
    offers = [
        (
            p.reliability == ReliabilityPolicy.RELIABLE,
            p.durability == DurabilityPolicy.TRANSIENT_LOCAL,
        )
        for p in offered
    ]
    reliable = bool(offers) and all(r for r, _ in offers)
    return matching(offers, 1000 if reliable else 200, reliable_when_none=False)
