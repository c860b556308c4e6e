"""A Foxglove WebSocket protocol client written from the published spec
(https://github.com/foxglove/ws-protocol/blob/main/docs/spec.md), over the `websockets`
package: none of the bridge's code is used to read what the bridge sends."""

import json
import socket
import struct
import threading
import time

from websockets.sync.client import connect

LEGACY = 'foxglove.websocket.v1'


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def wait_for_server(port, timeout=90.0):
    """Until the bridge accepts TCP connections on ``port`` (it starts after rclpy)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            socket.create_connection(('127.0.0.1', port), timeout=1).close()
            return
        except OSError:
            time.sleep(0.2)
    raise AssertionError(f'nothing listens on port {port} after {timeout} s')


class SpecClient:
    """Connects, reads every frame on a thread of its own and keeps what it read.

    Attributes:
        channels: topic -> the server's channel (the Advertise entry).
        messages: topic -> [(log time ns, payload bytes)] of Message Data.
        statuses: the Status messages (dicts). parameters: request id -> [parameter dicts].
    """

    def __init__(self, port, subprotocol=LEGACY):
        self._connection = connect(
            f'ws://127.0.0.1:{port}', subprotocols=[subprotocol], max_size=None, open_timeout=30
        )
        self.ws = self._connection.__enter__()
        self.subprotocol = self.ws.subprotocol
        self.server_info = None
        self.channels = {}
        self.services = {}
        self.messages = {}
        self.statuses = []
        self.parameters = {}
        self.service_responses = []
        self._subs = {}
        self._ids = iter(range(1, 1 << 30))
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()
        self.wait_for(lambda: self.server_info is not None, 30.0, 'the Server Info')

    def _read(self):
        try:
            for frame in self.ws:
                if isinstance(frame, str):
                    self._text(json.loads(frame))
                elif frame[0] == 1:  # Message Data: sub id u32, log time u64, payload
                    sub_id, log_time = struct.unpack_from('<IQ', frame, 1)
                    topic = self._subs.get(sub_id)
                    self.messages.setdefault(topic, []).append((log_time, bytes(frame[13:])))
                elif frame[0] == 3:  # Service Call Response: service, call, encoding len
                    service_id, call_id, n = struct.unpack_from('<III', frame, 1)
                    self.service_responses.append((service_id, call_id, bytes(frame[13 + n :])))
        except Exception:  # the connection closed
            pass

    def _text(self, msg):
        op = msg.get('op')
        if op == 'serverInfo':
            self.server_info = msg
        elif op == 'advertise':
            for ch in msg['channels']:
                self.channels[ch['topic']] = ch
        elif op == 'unadvertise':
            for cid in msg['channelIds']:
                self.channels = {t: c for t, c in self.channels.items() if c['id'] != cid}
        elif op == 'status':
            self.statuses.append(msg)
        elif op == 'parameterValues':
            self.parameters.setdefault(msg.get('id'), []).extend(msg['parameters'])
        elif op == 'advertiseServices':
            for s in msg['services']:
                self.services[s['name']] = s

    def wait_for(self, predicate, timeout=60.0, what='condition'):
        timeout = max(timeout, 60.0)  # for a hang, never a speed (see conftest.MIN_DEADLINE_S)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.02)
        raise AssertionError(
            f'client: timed out after {timeout} s waiting for {what}; '
            f'statuses {self.statuses[-5:]}'
        )

    def subscribe(self, topic, timeout=30.0):
        self.wait_for(lambda: topic in self.channels, timeout, f'{topic} advertised')
        sub_id = next(self._ids)
        self._subs[sub_id] = topic
        self.send(
            {
                'op': 'subscribe',
                'subscriptions': [{'id': sub_id, 'channelId': self.channels[topic]['id']}],
            }
        )
        return sub_id

    def advertise(self, topic, schema_name, channel_id=None):
        cid = channel_id or next(self._ids)
        self.send(
            {
                'op': 'advertise',
                'channels': [
                    {'id': cid, 'topic': topic, 'encoding': 'cdr', 'schemaName': schema_name}
                ],
            }
        )
        return cid

    def publish(self, channel_id, payload):
        self.ws.send(b'\x01' + struct.pack('<I', channel_id) + payload)

    def send(self, msg):
        self.ws.send(msg if isinstance(msg, (str, bytes)) else json.dumps(msg))

    def call_service(self, name, payload, call_id=1):
        service_id = self.services[name]['id']
        self.ws.send(b'\x02' + struct.pack('<III', service_id, call_id, 3) + b'cdr' + payload)

    def close(self):
        self.ws.close()


def cdr_string(text):
    """A std_msgs/msg/String as CDR (little endian, with its 4-byte header)."""
    data = text.encode() + b'\0'
    return b'\x00\x01\x00\x00' + struct.pack('<I', len(data)) + data
