"""The checks on one client's frames before they reach the foxglove-sdk server (and ROS):
what the SDK (0.30.3) lacks is a way to refuse a client's channel and to tell that client
alone why.

The SDK answers a malformed frame itself, but it takes every channel a client advertises
(its listener's ``on_client_advertise`` cannot refuse one) and its ``publish_status`` goes
to every client. This gate, one per connection of the front server, sits in front of it:

* a client ``advertise`` of a channel the :class:`~.policy.ClientPublishPolicy` refuses is
  answered with a status error naming the reason and is not passed on (the rest of the
  message is);
* a Client Message Data frame (opcode 1) on a channel the client did not advertise, or was
  refused, is answered with a status error saying so and dropped (the SDK would say only
  "Unknown channel ID");
* a message whose payload does not decode for its channel's schema (``check_payload``) is
  answered with a status error and dropped.

Everything else goes through unchanged. Status levels follow the spec: 0 info, 1 warning,
2 error.
"""

import json
import struct

OP_MESSAGE_DATA = 0x01  # server -> client and client -> server
STATUS_ERROR = 2
STATUS_WARNING = 1


def status(message, level=STATUS_ERROR):
    """The protocol's Status message (JSON text)."""
    return json.dumps({'op': 'status', 'level': level, 'message': message})


class ClientGate:
    """The per-connection filter (see the module doc).

    Args:
        policy: a :class:`~.policy.ClientPublishPolicy`.
        check_payload: ``(topic, schema_name, payload) -> None or the reason it does not
            decode`` (the payload with its 4-byte CDR header).
    """

    def __init__(self, policy, check_payload):
        self.policy = policy
        self.check_payload = check_payload
        self.client_channels = {}  # client channel id -> (topic, schema name)
        self.refused = 0
        self.forwarded_messages = 0

    def from_client(self, frame):
        """``(frame to pass on or None, [replies to the client])``."""
        if isinstance(frame, str):
            return self._text(frame)
        return self._binary(bytes(frame))

    def _text(self, frame):
        try:
            msg = json.loads(frame)
        except ValueError:
            return frame, []  # the SDK says what is wrong with it
        if not isinstance(msg, dict):
            return frame, []
        op = msg.get('op')
        if op == 'advertise' and isinstance(msg.get('channels'), list):
            return self._advertise(msg)
        if op == 'unadvertise' and isinstance(msg.get('channelIds'), list):
            for cid in msg['channelIds']:
                self.client_channels.pop(cid, None)
        return frame, []

    def _advertise(self, msg):
        keep, replies = [], []
        for ch in msg['channels']:
            if not isinstance(ch, dict) or not isinstance(ch.get('id'), int):
                keep.append(ch)  # malformed: the SDK answers it
                continue
            reason = self.policy.check(
                str(ch.get('topic')), ch.get('encoding'), ch.get('schemaName')
            )
            if reason:
                self.refused += 1
                self.client_channels.pop(ch['id'], None)
                replies.append(status(reason))
                continue
            self.client_channels[ch['id']] = (ch['topic'], ch.get('schemaName'))
            keep.append(ch)
        if not keep:
            return None, replies
        return json.dumps({**msg, 'channels': keep}), replies

    def _binary(self, frame):
        if not frame or frame[0] != OP_MESSAGE_DATA:
            return frame, []
        if len(frame) < 5:
            return frame, []  # the SDK answers a short frame
        (cid,) = struct.unpack_from('<I', frame, 1)
        if cid not in self.client_channels:
            self.refused += 1
            return None, [
                status(
                    f'message on client channel {cid}, which this client did not '
                    'advertise or was refused: dropped, nothing published'
                )
            ]
        topic, schema_name = self.client_channels[cid]
        reason = self.check_payload(topic, schema_name, frame[5:])
        if reason:
            self.refused += 1
            return None, [
                status(
                    f'message on {topic} does not decode as {schema_name}: '
                    f'{reason}; dropped, nothing published'
                )
            ]
        self.forwarded_messages += 1
        return frame, []


_STORE = None


def cdr_payload_check(topic, schema_name, payload):
    """None when ``payload`` (with its 4-byte CDR header) decodes as ``schema_name`` (the
    rosbags type store of Jazzy), else the reason it does not."""
    global _STORE
    from rosbags.typesys import Stores, get_typestore

    from fish_bringup.foxglove_bridge.policy import canonical_type

    if _STORE is None:
        _STORE = get_typestore(Stores.ROS2_JAZZY)
    name = canonical_type(schema_name)
    if name not in _STORE.fielddefs:
        return f'{schema_name!r} is not a type the bridge knows'
    if len(payload) < 4 or payload[0] != 0 or payload[1] not in (0, 1):
        return (
            'no CDR encapsulation header (00 01 00 00 little endian, 00 00 00 00 big '
            f'endian), got {bytes(payload[:4]).hex(" ") or "nothing"}'
        )
    try:
        _STORE.deserialize_cdr(bytes(payload), name)
    except Exception as exc:  # rosbags raises several kinds on bad data
        return f'{type(exc).__name__}: {exc}'
    return None
