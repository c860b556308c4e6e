"""The Foxglove bridge's pure parts: schema text, allow-list, gate, subprotocols, parameter
values, the front server against the real foxglove-sdk server (a client that never reads
among them), and the shipped layout (no ROS graph here; the bridge over DDS:
tests/system/test_foxglove.py)."""

import asyncio
import json
import os
import socket
import struct
import time

import pytest

from fish_bringup.foxglove_bridge import parameters as pv
from fish_bringup.foxglove_bridge.compat import choose_subprotocol
from fish_bringup.foxglove_bridge.gate import ClientGate, cdr_payload_check
from fish_bringup.foxglove_bridge.policy import ClientPublishPolicy
from fish_bringup.foxglove_bridge.schema import (
    SEPARATOR,
    DefinitionFiles,
    SchemaError,
    message_definition,
    service_definitions,
)
from fish_bringup.orchestrator import CONFIG_DIR
from fish_msgs_py import contract

STRING_C_TURN = b'\x00\x01\x00\x00\x07\x00\x00\x00c_turn\x00'


def _store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


# --- schema -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    'name',
    [
        'nav_msgs/msg/Odometry',
        'sensor_msgs/msg/Image',
        'visualization_msgs/msg/Marker',
        'diagnostic_msgs/msg/DiagnosticArray',
    ],
)
def test_the_schema_text_holds_every_dependency_once_named_without_msg(name):
    text = message_definition(name)
    ours = [line for line in text.splitlines() if line.startswith('MSG: ')]
    theirs_text, _ = _store().generate_msgdef(name, ros_version=2)
    theirs = [line for line in theirs_text.splitlines() if line.startswith('MSG: ')]
    assert sorted(ours) == sorted(theirs) and len(set(ours)) == len(ours)
    assert all(line.count('/') == 1 for line in ours)  # pkg/Type, never pkg/msg/Type
    assert text.count(SEPARATOR) == len(ours)


def test_each_part_of_the_schema_text_has_the_fields_rosbags_knows():
    from rosbags.typesys import get_types_from_msg

    store = _store()
    text = message_definition('nav_msgs/msg/Odometry')
    parts = text.split(SEPARATOR + '\n')
    names = ['nav_msgs/msg/Odometry'] + [
        p.splitlines()[0][len('MSG: ') :].replace('/', '/msg/') for p in parts[1:]
    ]
    for name, part in zip(names, parts, strict=True):
        body = part if name == names[0] else part.split('\n', 1)[1]
        fields = get_types_from_msg(body, name)[name][1]
        assert [f[0] for f in fields] == [f[0] for f in store.fielddefs[name][1]], name


def test_the_schema_text_is_the_shipped_msg_file_with_its_comments():
    text = message_definition('nav_msgs/msg/Odometry')
    assert text.startswith('# This represents an estimate of a position and velocity')


def test_a_type_without_a_definition_says_where_it_looked(tmp_path):
    read = DefinitionFiles([tmp_path], fallback=None)
    with pytest.raises(
        SchemaError,
        match=r'no share/fish_ghost/msg/Ghost.msg under .*'
        r'AMENT_PREFIX_PATH',
    ):
        message_definition('fish_ghost/msg/Ghost', read)


def test_a_local_dependency_is_of_the_same_package(tmp_path):
    (tmp_path / 'share/pkg/msg').mkdir(parents=True)
    (tmp_path / 'share/pkg/msg/A.msg').write_text('B[] items  # local\nint32 X=3\n')
    (tmp_path / 'share/pkg/msg/B.msg').write_text('string<=8 name\n')
    text = message_definition('pkg/A', DefinitionFiles([tmp_path], fallback=None))
    assert text == f'B[] items  # local\nint32 X=3\n{SEPARATOR}\nMSG: pkg/B\nstring<=8 name\n'


def test_a_service_schema_is_split_into_request_and_response():
    request, response = service_definitions('std_srvs/srv/Trigger')
    assert request.strip() == ''
    assert 'bool success' in response and 'string message' in response


# --- who may publish ----------------------------------------------------------------------


def test_a_client_may_publish_the_fish_commands_only():
    policy = ClientPublishPolicy()
    assert policy.check('/fish/gait_command', 'cdr', 'std_msgs/msg/String') is None
    assert policy.check('/fish/estop', 'cdr', 'std_msgs/Bool') is None
    reason = policy.check('/fish/joint_targets', 'cdr', 'sensor_msgs/msg/JointState')
    assert reason.startswith(
        'client publish to /fish/joint_targets refused: a client may '
        'publish only /fish/estop, /fish/gait_command'
    )
    assert 'wrong' not in (policy.check('/fish/estop', 'cdr', 'std_msgs/msg/String') or 'x')
    assert 'the topic is std_msgs/msg/Bool' in policy.check(
        '/fish/estop', 'cdr', 'std_msgs/msg/String'
    )
    assert "encoding 'json'" in policy.check('/fish/gait_command', 'json', 'std_msgs/String')


def test_the_pilot_topics_are_open_while_the_pilot_runs_and_extra_topics_by_parameter():
    running = [False]
    policy = ClientPublishPolicy(
        extra_topics=['/cmd'],
        pilot_present=lambda: running[0],
        graph_type=lambda t: 'std_msgs/msg/Float64',
    )
    assert '(the pilot is not running)' in policy.check(
        '/fish/pilot/goal', 'cdr', 'geometry_msgs/msg/PoseStamped'
    )
    running[0] = True
    assert policy.check('/fish/pilot/goal', 'cdr', 'geometry_msgs/msg/PoseStamped') is None
    assert policy.check('/fish/pilot/command', 'cdr', 'std_msgs/msg/String') is None
    # Foxglove's Teleop panel publishes a Twist on the topic it is given
    assert policy.check('/fish/cmd_vel', 'cdr', 'geometry_msgs/msg/Twist') is None
    assert 'the topic is geometry_msgs/msg/Twist' in policy.check(
        '/fish/cmd_vel', 'cdr', 'geometry_msgs/msg/TwistStamped'
    )
    assert policy.check('/cmd', 'cdr', 'std_msgs/msg/Float64') is None
    assert 'the topic is std_msgs/msg/Float64' in policy.check('/cmd', 'cdr', 'std_msgs/String')


# --- the gate ------------------------------------------------------------------------------


def _advertise(*channels):
    return json.dumps(
        {
            'op': 'advertise',
            'channels': [
                {'id': cid, 'topic': topic, 'encoding': 'cdr', 'schemaName': schema}
                for cid, topic, schema in channels
            ],
        }
    )


def _data(cid, payload):
    return b'\x01' + struct.pack('<I', cid) + payload


def test_the_gate_refuses_a_forbidden_channel_and_passes_the_allowed_one():
    gate = ClientGate(ClientPublishPolicy(), cdr_payload_check)
    forward, replies = gate.from_client(
        _advertise(
            (1, '/fish/gait_command', 'std_msgs/msg/String'),
            (2, '/fish/joint_targets', 'sensor_msgs/msg/JointState'),
        )
    )
    assert [c['id'] for c in json.loads(forward)['channels']] == [1]
    assert json.loads(replies[0])['level'] == 2
    assert 'refused' in json.loads(replies[0])['message']
    assert gate.from_client(_data(1, STRING_C_TURN)) == (_data(1, STRING_C_TURN), [])
    forward, replies = gate.from_client(_data(2, b'\x00\x01\x00\x00'))
    assert forward is None and 'did not advertise or was refused' in replies[0]


def test_the_gate_drops_a_message_that_does_not_decode_for_its_schema():
    gate = ClientGate(ClientPublishPolicy(), cdr_payload_check)
    gate.from_client(_advertise((1, '/fish/estop', 'std_msgs/msg/Bool')))
    gate.from_client(_advertise((3, '/fish/gait_command', 'std_msgs/msg/String')))
    for payload in (b'', b'\x07\x07\x07\x07\x01', b'\x00\x01\x00\x00\xff\xff\xff\x00ab'):
        forward, replies = gate.from_client(_data(3, payload))
        assert forward is None
        assert 'does not decode as std_msgs/msg/String' in json.loads(replies[0])['message']
    assert gate.from_client(_data(1, b'\x00\x01\x00\x00\x01'))[0] is not None
    assert gate.refused == 3 and gate.forwarded_messages == 1


def test_the_gate_passes_what_the_sdk_answers_itself():
    gate = ClientGate(ClientPublishPolicy(), cdr_payload_check)
    for frame in ('not json', '[1]', b'\x07junk', b'\x01\x00'):
        assert gate.from_client(frame) == (frame, [])


# --- subprotocols and parameters ----------------------------------------------------------


def test_the_legacy_subprotocol_is_served_and_the_newest_preferred():
    assert choose_subprotocol(['foxglove.websocket.v1']) == 'foxglove.websocket.v1'
    assert choose_subprotocol(['foxglove.websocket.v1', 'foxglove.sdk.v1']) == ('foxglove.sdk.v1')
    assert choose_subprotocol(['foxglove.sdk.v1', 'foxglove.sdk.v1.1']) == 'foxglove.sdk.v1.1'
    assert choose_subprotocol(['mqtt']) is None and choose_subprotocol([]) is None


def test_parameter_values_keep_their_ros_types():
    assert pv.from_plain(2, 'float64') == (pv.DOUBLE, 2.0)
    assert pv.from_plain(2) == (pv.INTEGER, 2)
    assert pv.from_plain(True) == (pv.BOOL, True)
    assert pv.from_plain([1, 2.5]) == (pv.DOUBLE_ARRAY, [1.0, 2.5])
    assert pv.from_plain(['a']) == (pv.STRING_ARRAY, ['a'])
    with pytest.raises(pv.ParameterValueError, match='/fish/cpg.x: a ROS parameter is'):
        pv.from_plain({'a': 1}, name='/fish/cpg.x')
    assert pv.to_plain(pv.DOUBLE, 1) == (1.0, 'float64')
    assert pv.split_name('/fish/cpg.qos_overrides./x.depth') == (
        '/fish/cpg',
        'qos_overrides./x.depth',
    )
    with pytest.raises(pv.ParameterValueError):
        pv.split_name('frequency')


# --- the front server against the real SDK server -----------------------------------------

foxglove = pytest.importorskip('foxglove', reason='the foxglove extra is not installed')
websockets = pytest.importorskip('websockets', reason='the foxglove extra is not installed')


#: The SDK's per-client backlog in these tests, messages.
BACKLOG = 8


@pytest.fixture
def sdk_and_front():
    from foxglove import Schema
    from foxglove.websocket import Capability

    from fish_bringup.foxglove_bridge.compat import FrontServer

    ctx = foxglove.Context()
    sdk = foxglove.start_server(
        port=0,
        context=ctx,
        capabilities=[Capability.ClientPublish],
        supported_encodings=['cdr'],
        message_backlog_size=BACKLOG,
    )
    channel = foxglove.Channel(
        '/fish/odom',
        message_encoding='cdr',
        context=ctx,
        schema=Schema(name='std_msgs/msg/String', encoding='ros2msg', data=b'string data'),
    )
    front = FrontServer(
        sdk.port,
        port=0,
        gate_factory=lambda: ClientGate(ClientPublishPolicy(), cdr_payload_check),
    )
    front.start()
    yield sdk, front, channel
    front.stop()
    sdk.stop()


def _raw_handshake(port, protocol):
    sock = socket.create_connection(('127.0.0.1', port), timeout=10)
    sock.sendall(
        (
            'GET / HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: '
            'Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n'
            f'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {protocol}\r\n\r\n'
        ).encode()
    )
    head = b''
    while b'\r\n\r\n' not in head:
        head += sock.recv(1)
    return sock, head.decode()


def _masked_text(text):
    data, mask = text.encode(), os.urandom(4)
    assert len(data) < 126
    return (
        bytes([0x81, 0x80 | len(data)]) + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data))
    )


def test_the_front_server_serves_the_legacy_subprotocol_and_refuses_others(sdk_and_front):
    _, front, _ = sdk_and_front
    sock, head = _raw_handshake(front.port, 'foxglove.websocket.v1')
    assert head.startswith('HTTP/1.1 101') and 'foxglove.websocket.v1' in head
    sock.close()
    sock, head = _raw_handshake(front.port, 'foxglove.websocket.v0')
    assert head.startswith('HTTP/1.1 400')
    sock.close()


def test_a_client_that_never_reads_costs_bounded_memory_and_another_gets_every_frame(
    sdk_and_front,
):
    """A reader gets every frame, in order, in lockstep, beside a client that never reads:
    200 frames of 60 kB, then 300 of 500 kB (150 MB); this process's memory grows by far
    less than that (the SDK's backlog of 8 drops the stuck client's oldest, the relay holds
    a few), and once the stuck client reads it gets the newest frame last, in order, and
    fewer than were published."""
    _, front, channel = sdk_and_front
    stuck, head = _raw_handshake(front.port, 'foxglove.websocket.v1')
    assert head.startswith('HTTP/1.1 101')
    stuck.sendall(
        _masked_text(
            json.dumps(
                {'op': 'subscribe', 'subscriptions': [{'id': 1, 'channelId': channel.id()}]}
            )
        )
    )

    async def reader():
        async with websockets.connect(
            f'ws://127.0.0.1:{front.port}', max_size=None, subprotocols=['foxglove.sdk.v1']
        ) as ws:
            while True:
                msg = json.loads(await ws.recv())
                if msg['op'] == 'advertise':
                    break
            await ws.send(
                json.dumps(
                    {'op': 'subscribe', 'subscriptions': [{'id': 5, 'channelId': channel.id()}]}
                )
            )
            deadline = time.monotonic() + 30
            while len(front.snapshot()) < 2 or not all(c['sent'] >= 2 for c in front.snapshot()):
                assert time.monotonic() < deadline
                await asyncio.sleep(0.05)
            # warm-up frames until one reaches the reader: its subscription is in effect at
            # the SDK (the stuck client's was sent before it connected)
            warm, deadline = 0xFFFFFFFF, time.monotonic() + 30
            while True:
                channel.log(struct.pack('<I', warm) + b'w')
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.5)
                except asyncio.TimeoutError:
                    assert time.monotonic() < deadline, 'no warm-up frame reached the reader'
                    continue
                if (
                    isinstance(frame, bytes)
                    and frame[0] == 1
                    and struct.unpack_from('<I', frame, 13)[0] == warm
                ):
                    break

            async def lockstep(indices, size):  # only the stuck client lags
                got = []
                for i in indices:
                    channel.log(struct.pack('<I', i) + b'z' * size)
                    while not got or got[-1] != i:
                        frame = await asyncio.wait_for(ws.recv(), 30)
                        if isinstance(frame, bytes) and frame[0] == 1:
                            index = struct.unpack_from('<I', frame, 13)[0]
                            if index != warm:  # a late warm-up frame
                                got.append(index)
                return got

            got = await lockstep(range(n), 60000)
            before = _rss_bytes()
            late = await lockstep(range(first, first + m), 500_000)
            return got, late, _rss_bytes() - before

    n, m, first = 200, 300, 1_000_000
    got, late, grown = asyncio.run(reader())
    assert got == list(range(n))  # every one, in order, for the client that reads
    assert late == list(range(first, first + m))
    # queued whole, the 150 MB would be in this process; bounded: 8 in the SDK's backlog, 4
    # read ahead by the relay and 1 being sent, 6.5 MB (the rest is in the kernel's
    # localhost socket buffers, not this process's), and allocator slack
    assert grown < 50e6, f'{grown / 1e6:.0f} MB more with a stuck client'

    stuck.settimeout(60)
    late = []
    with stuck.makefile('rb') as f:
        while not late or late[-1] != first + m - 1:
            opcode, payload = _server_frame(f)
            assert opcode != 0x8, f'closed before the newest frame: {late[-3:]}, {payload}'
            if opcode == 0x2 and payload[0] == 1:
                index = struct.unpack_from('<I', payload, 13)[0]
                if first <= index < first + m:  # not a warm-up frame
                    late.append(index)
    assert late == sorted(set(late)) and len(late) < m  # the oldest dropped, in order
    stuck.close()


def _rss_bytes():
    with open('/proc/self/status') as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith('VmRSS:'))


def _server_frame(f):
    """(opcode, payload) of the next unmasked WebSocket frame (RFC 6455 5.2) from ``f``."""
    head = f.read(2)
    n = head[1] & 0x7F
    if n == 126:
        n = struct.unpack('>H', f.read(2))[0]
    elif n == 127:
        n = struct.unpack('>Q', f.read(8))[0]
    return head[0] & 0x0F, f.read(n)


# --- the layout ---------------------------------------------------------------------------


def _leaves(node):
    if isinstance(node, str):
        return [node]
    return _leaves(node['first']) + _leaves(node['second'])


def test_the_shipped_layout_shows_the_fish_and_publishes_only_what_a_client_may():
    layout = json.loads((CONFIG_DIR / 'foxglove_layout.json').read_text())
    leaves = _leaves(layout['layout'])
    assert sorted(leaves) == sorted(layout['configById'])
    kinds = {leaf.split('!')[0] for leaf in leaves}
    assert {'Image', 'Plot', 'DiagnosticSummary', 'Publish', 'Parameters', '3D'} <= kinds
    text = json.dumps(layout)
    topics = {'/fish/' + t for t in contract.TOPICS} | {
        contract.TOPIC_IMAGE,
        contract.TOPIC_DIAGNOSTICS,
    }
    import re

    used = set(re.findall(r'"(/[a-z_/]+)[.\[]', text)) | set(
        re.findall(r'"topicName": "([^"]+)"', text)
    )
    assert used <= topics, used - topics
    policy = ClientPublishPolicy()
    buttons = [c for k, c in layout['configById'].items() if k.startswith('Publish!')]
    assert {json.loads(b['value'])['data'] for b in buttons} >= {
        'cruising_straight',
        'cruising_turn',
        'c_turn',
        'small_radius_turn',
        's_turn',
        True,
        False,
    }
    for b in buttons:
        assert policy.check(b['topicName'], 'cdr', b['datatype']) is None


# --- fish up --foxglove -------------------------------------------------------------------


class _Started(Exception):
    pass


@pytest.mark.parametrize(
    'args, wanted',
    [
        (['--foxglove'], ['-p', 'port:=8765', '-p', 'host:=127.0.0.1']),
        (['--foxglove', '9000', '--network'], ['-p', 'port:=9000', '-p', 'host:=0.0.0.0']),
    ],
)
def test_fish_up_foxglove_starts_the_bridge_on_its_port_local_unless_network(
    monkeypatch, args, wanted
):
    from fish_bringup import orchestrator
    from fish_bringup.cli import main as fish_main

    seen = {}

    def fake(specs, *a, **k):
        seen['specs'] = specs
        raise _Started

    monkeypatch.setattr(orchestrator, 'Orchestrator', fake)
    monkeypatch.setattr(orchestrator.os, 'environ', dict(os.environ))  # up_main updates it
    with pytest.raises(_Started):
        fish_main(['up', *args, '--duration', '1'])
    bridge = [s for s in seen['specs'] if s.name == 'foxglove']
    assert len(bridge) == 1 and bridge[0].ros_args == wanted


def test_fish_up_refuses_a_foxglove_port_out_of_range(capsys):
    from fish_bringup.cli import main as fish_main

    assert fish_main(['up', '--foxglove', '70000']) == 2
    assert '--foxglove takes a TCP port 0..65535, received 70000' in capsys.readouterr().err


def test_fish_foxglove_without_the_sdk_says_which_distribution_to_install(monkeypatch, capsys):
    import sys

    from fish_bringup import foxglove_bridge

    monkeypatch.delitem(sys.modules, 'fish_bringup.foxglove_bridge.node', raising=False)
    monkeypatch.setitem(sys.modules, 'foxglove', None)  # as if foxglove-sdk were not installed
    assert foxglove_bridge.main(['fish-foxglove', '--help']) == 1
    err = capsys.readouterr().err
    assert 'needs the Python module foxglove' in err
    assert 'pip install foxglove-sdk websockets' in err
