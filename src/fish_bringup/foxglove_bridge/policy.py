"""What a Foxglove client may publish into the ROS graph (the allow-list).

By default only the fish's commands: ``gait_command`` and ``estop`` of the namespace, and the
pilot's topics (``pilot/goal``, ``pilot/waypoints``, ``pilot/command`` and ``cmd_vel``, a
``geometry_msgs/Twist`` as Foxglove's Teleop panel publishes it) while a pilot is in the
graph. The ``client_publish_topics`` parameter of the node adds topics (their type is
the one the graph has for them). Every other topic is refused with the reason.
"""

from fish_msgs_py import contract

#: Topics of the namespace a client may always publish.
ALWAYS = (contract.TOPIC_GAIT_COMMAND, contract.TOPIC_ESTOP)
#: Topics of the namespace a client may publish while the pilot is in the graph.
PILOT = (
    contract.TOPIC_PILOT_GOAL,
    contract.TOPIC_PILOT_WAYPOINTS,
    contract.TOPIC_PILOT_COMMAND,
    contract.TOPIC_CMD_VEL,
)
#: The message encoding of every channel of the bridge.
ENCODING = 'cdr'


def canonical_type(name):
    """``pkg/msg/Type`` for ``pkg/msg/Type`` or ``pkg/Type`` ('' when it is neither)."""
    parts = (name or '').strip().split('/')
    if len(parts) == 2 and all(parts):
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3 and all(parts) and parts[1] == 'msg':
        return '/'.join(parts)
    return ''


class ClientPublishPolicy:
    """Decides whether a client channel (topic, encoding, schema name) may be published.

    Args:
        namespace: the fish's namespace (``/fish``).
        extra_topics: more topics a client may publish (absolute names).
        pilot_present: a function telling whether the pilot is in the graph now.
        graph_type: ``topic -> pkg/msg/Type`` the graph has for a topic, or None.
    """

    def __init__(
        self, namespace=contract.NAMESPACE, extra_topics=(), pilot_present=None, graph_type=None
    ):
        ns = namespace.rstrip('/')
        self.fixed = {f'{ns}/{t}': contract.TOPICS[t][0] for t in ALWAYS}
        self.pilot = {f'{ns}/{t}': contract.TOPICS[t][0] for t in PILOT}
        self.extra = [t for t in extra_topics if t]
        self._pilot_present = pilot_present or (lambda: False)
        self._graph_type = graph_type or (lambda topic: None)

    def allowed_topics(self):
        """{topic: type or None (whatever the graph has)} a client may publish now."""
        out = dict(self.fixed)
        if self._pilot_present():
            out.update(self.pilot)
        for topic in self.extra:
            out.setdefault(topic, self._graph_type(topic))
        return out

    def check(self, topic, encoding, schema_name):
        """None when the channel may be published, else the reason it may not."""
        allowed = self.allowed_topics()
        if topic not in allowed:
            why = ' (the pilot is not running)' if topic in self.pilot else ''
            return (
                f'client publish to {topic} refused{why}: a client may publish only '
                f'{", ".join(sorted(allowed))} (the fish-foxglove parameter '
                'client_publish_topics adds topics)'
            )
        if encoding != ENCODING:
            return (
                f'client publish to {topic} refused: encoding {encoding!r}, the bridge '
                f'takes {ENCODING!r} (ROS 2 CDR) only'
            )
        wanted = allowed[topic]
        given = canonical_type(schema_name)
        if wanted is not None and given != wanted:
            return (
                f'client publish to {topic} refused: schema {schema_name!r}, the topic is {wanted}'
            )
        if not given:
            return (
                f'client publish to {topic} refused: schema name {schema_name!r} is not a '
                'ROS message type (pkg/msg/Type)'
            )
        return None
