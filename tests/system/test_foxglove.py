"""fish-foxglove over real DDS, read by a client of the protocol written from its spec
(foxglove_client.py) and by the npm @foxglove/ws-protocol client (test_foxglove_npm.py)."""

import statistics
import time

import pytest
import yaml

pytest.importorskip('foxglove', reason='the bridge needs the foxglove extra')
pytest.importorskip('websockets', reason='the bridge needs the foxglove extra')

from foxglove_client import (  # noqa: E402
    LEGACY,
    SpecClient,
    cdr_string,
    free_port,
    wait_for_server,
)
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from fish_msgs_py import convert, qos  # noqa: E402

STORE = get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture
def bridge(launch, request):
    """fish-foxglove on a free port (with the test's extra ``--ros-args`` items, if it
    parametrizes this fixture); returns a function connecting a new client."""
    port = free_port()
    extra = list(getattr(request, 'param', ()))
    proc = launch('foxglove', ['-p', f'port:={port}', '-p', 'discovery_period:=0.2', *extra])
    wait_for_server(port)
    clients = []

    def client(subprotocol=LEGACY):
        c = SpecClient(port, subprotocol)
        clients.append(c)
        return c

    client.port, client.pid = port, proc.pid
    yield client
    for c in clients:
        c.close()


def _rss_bytes(pid):
    with open(f'/proc/{pid}/status') as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith('VmRSS:'))


def _stamp(msg):
    return (msg.header.stamp.sec, msg.header.stamp.nanosec)


def test_a_subscribed_odom_arrives_and_decodes_to_what_a_ros_subscriber_sees(
    launch, probe, bridge
):
    launch('sim')
    client = bridge()
    assert client.subprotocol == LEGACY  # what @foxglove/ws-protocol and Lichtblick offer
    assert {'clientPublish', 'parameters', 'services'} <= set(client.server_info['capabilities'])
    odom = probe.subscribe(Odometry, '/fish/odom', qos.RELIABLE)
    probe.spin_until(lambda: odom, 180.0, 'the sim up')  # it compiles its kernels first
    client.subscribe('/fish/odom')
    channel = client.channels['/fish/odom']
    assert (channel['encoding'], channel['schemaName'], channel['schemaEncoding']) == (
        'cdr',
        'nav_msgs/msg/Odometry',
        'ros2msg',
    )
    assert 'MSG: geometry_msgs/TwistWithCovariance' in channel['schema']
    assert 'MSG: geometry_msgs/msg/' not in channel['schema']
    probe.spin_until(
        lambda: len(client.messages.get('/fish/odom', ())) >= 50 and len(odom) >= 50,
        60.0,
        '50 odometry messages on both sides',
    )
    ros = {_stamp(m): m for m in odom}
    matched = 0
    for _, payload in client.messages['/fish/odom']:
        m = STORE.deserialize_cdr(payload, 'nav_msgs/msg/Odometry')
        theirs = ros.get((m.header.stamp.sec, m.header.stamp.nanosec))
        if theirs is None:
            continue
        matched += 1
        p, q = m.pose.pose.position, theirs.pose.pose.position
        assert (p.x, p.y, p.z) == (q.x, q.y, q.z)
        assert m.twist.twist.angular.z == theirs.twist.twist.angular.z
        assert (m.header.frame_id, m.child_frame_id) == (
            theirs.header.frame_id,
            theirs.child_frame_id,
        )
    assert matched >= 40
    stamps = [
        STORE.deserialize_cdr(p, 'nav_msgs/msg/Odometry').header.stamp
        for _, p in client.messages['/fish/odom']
    ]
    ns = [s.sec * 10**9 + s.nanosec for s in stamps]
    assert ns == sorted(ns)  # in order


def test_a_client_published_c_turn_changes_the_gait_and_a_late_client_gets_the_gait(
    launch, probe, bridge
):
    launch('cpg')
    gait = probe.subscribe(String, '/fish/gait', qos.LATCHED)
    probe.spin_until(lambda: gait, 120.0, 'the latched gait')
    watcher = bridge()
    watcher.subscribe('/fish/gait')  # a transient-local topic: its last message comes at once
    watcher.wait_for(lambda: watcher.messages.get('/fish/gait'), 30.0, 'the last gait')
    first = STORE.deserialize_cdr(watcher.messages['/fish/gait'][0][1], 'std_msgs/msg/String')
    assert yaml.safe_load(first.data)['motion_class'] == 'cruising_straight'
    commands = probe.subscribe(String, '/fish/gait_command', qos.COMMAND)
    pilot = bridge()
    cid = pilot.advertise('/fish/gait_command', 'std_msgs/msg/String')
    probe.spin_until(
        lambda: any(
            i.node_name == 'foxglove'
            for i in probe.node.get_publishers_info_by_topic('/fish/gait_command')
        ),
        30.0,
        'the bridge publishing gait_command',
    )
    # the cpg and the probe must have matched the bridge's publisher (volatile QoS): wait
    # for the match, not a fixed time (1 s alone missed it with both cores busy)
    sub = [s for s in probe.node.subscriptions if s.topic_name == '/fish/gait_command'][0]
    probe.spin_until(
        lambda: sub.get_publisher_count() >= 1,
        60.0,
        "the probe matched to the bridge's gait_command publisher",
    )
    # the cpg's match is not to be seen from here: the command (idempotent) goes again every
    # 2 s until the gait changes. Both, not the gait alone: one spin runs one callback, and
    # the probe's gait callback (created first) can run before its gait_command one when
    # both are ready (a loaded run stopped there and saw no command yet)
    deadline = time.monotonic() + 60.0
    while not (commands and any(yaml.safe_load(m.data)['motion_class'] == 'c_turn' for m in gait)):
        assert time.monotonic() < deadline, 'no c_turn command and gait in 60 s'
        pilot.publish(cid, cdr_string('c_turn'))
        probe.spin_for(2.0)
    assert commands and all(m.data == 'c_turn' for m in commands)
    watcher.wait_for(
        lambda: any(
            'motion_class: c_turn' in STORE.deserialize_cdr(p, 'std_msgs/msg/String').data
            for _, p in watcher.messages['/fish/gait']
        ),
        30.0,
        'the c_turn gait at the client',
    )
    assert pilot.statuses == []


def test_a_client_twist_on_cmd_vel_as_the_teleop_panel_sends_it_reaches_the_pilot(
    launch, probe, bridge
):
    launch('pilot', ['-p', 'pose_source:=odom'])
    states = probe.subscribe(String, '/fish/pilot/state', qos.LATCHED)
    twists = probe.subscribe(Twist, '/fish/cmd_vel', qos.LATEST)
    probe.spin_until(lambda: states, 120.0, 'the pilot state')
    panel = bridge()
    panel.wait_for(lambda: '/fish/pilot/state' in panel.channels, 60.0, 'the pilot seen')
    # the cmd_vel channel opens once the bridge's discovery has the pilot's node too: a
    # refusal before that is retried (its status cleared), the deadline only stops a hang
    deadline = time.monotonic() + 60.0
    while True:
        cid = panel.advertise('/fish/cmd_vel', 'geometry_msgs/msg/Twist')
        time.sleep(1.0)
        if not panel.statuses:
            break
        assert time.monotonic() < deadline, f'cmd_vel never opened: {panel.statuses}'
        panel.statuses.clear()
    msg = STORE.types['geometry_msgs/msg/Twist'](
        linear=STORE.types['geometry_msgs/msg/Vector3'](x=0.12, y=0.0, z=0.0),
        angular=STORE.types['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.05),
    )
    payload = bytes(STORE.serialize_cdr(msg, 'geometry_msgs/msg/Twist'))
    deadline = time.monotonic() + 60.0
    # best effort, like the panel's stream: sent every 0.1 s until the pilot takes it
    while not any(yaml.safe_load(m.data)['mode'] == 'velocity' for m in states):
        assert time.monotonic() < deadline, 'the pilot never switched to velocity in 60 s'
        panel.publish(cid, payload)
        probe.spin_for(0.1)
    state = [yaml.safe_load(m.data) for m in states if 'velocity' in m.data][-1]
    assert state['velocity']['commanded'] == [0.12, 0.05]
    assert state['switch'] == 'cmd_vel took over from idle'
    assert twists and (twists[-1].linear.x, twists[-1].angular.z) == (0.12, 0.05)
    assert panel.statuses == []


def test_a_parameter_set_from_the_client_is_applied_or_refused_with_the_nodes_reason(
    launch, probe, bridge
):
    launch('cpg')
    client = bridge()
    client.wait_for(lambda: '/fish/gait' in client.channels, 120.0, 'the cpg in the graph')
    # every answer is the graph as the bridge sees it then: the cpg's parameter services
    # are discovered after its topics (seconds, on a busy machine), so ask until they are in
    asked = []

    def names():
        return {p['name'] for p in client.parameters.get(asked[-1], ())} if asked else set()

    def ask():
        if asked and asked[-1] not in client.parameters:
            return False  # the last request is still being answered
        if {'/fish/cpg.frequency', '/fish/cpg.B'} <= names():
            return True
        asked.append(f'all{len(asked)}')
        client.send({'op': 'getParameters', 'parameterNames': [], 'id': asked[-1]})
        return False

    client.wait_for(ask, 120.0, "the cpg's parameters")
    assert {'/fish/cpg.frequency', '/fish/cpg.B', '/fish/foxglove.port'} <= names()
    client.send(
        {
            'op': 'setParameters',
            'id': 'ok',
            'parameters': [{'name': '/fish/cpg.frequency', 'value': 2}],
        }
    )
    client.wait_for(lambda: 'ok' in client.parameters, 30.0, 'the set answered')
    assert client.parameters['ok'] == [
        {'name': '/fish/cpg.frequency', 'type': 'float64', 'value': 2.0}
    ]
    gait = probe.subscribe(String, '/fish/gait', qos.LATCHED)
    probe.spin_until(
        lambda: gait and yaml.safe_load(gait[-1].data)['frequency'] == 2.0,
        30.0,
        'the cpg running at 2 Hz',
    )
    client.send(
        {
            'op': 'setParameters',
            'id': 'bad',
            'parameters': [{'name': '/fish/cpg.frequency', 'value': 50.0}],
        }
    )
    client.wait_for(lambda: 'bad' in client.parameters, 30.0, 'the refusal answered')
    assert client.parameters['bad'][0]['value'] == 2.0  # unchanged
    assert any(
        '/fish/cpg.frequency not set' in s['message'] and s['level'] == 2 for s in client.statuses
    )
    client.send(
        {
            'op': 'setParameters',
            'id': 'ro',
            'parameters': [{'name': '/fish/cpg.control_rate', 'value': 10.0}],
        }
    )
    client.wait_for(lambda: 'ro' in client.parameters, 30.0, 'the read-only refusal')
    assert any(
        'control_rate' in s['message'] and 'read-only' in s['message'] for s in client.statuses
    ), client.statuses


def test_bad_input_gets_status_errors_reaches_no_topic_and_others_are_still_served(
    launch, probe, bridge
):
    launch('cpg')
    targets = probe.subscribe(JointState, '/fish/joint_targets', qos.TARGETS)
    commands = probe.subscribe(String, '/fish/gait_command', qos.COMMAND)
    probe.spin_until(lambda: targets, 120.0, 'the cpg up')
    bad = bridge()
    bad.wait_for(lambda: '/fish/joint_targets' in bad.channels, 30.0, 'the cpg in the graph')
    bad.send('{"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 99999}]}')
    bad.send('this is not JSON')
    bad.send(b'\x55\x00\x01')
    bad.advertise('/fish/joint_targets', 'sensor_msgs/msg/JointState', channel_id=7)
    bad.publish(7, b'\x00\x01\x00\x00' + b'\0' * 40)
    cid = bad.advertise('/fish/gait_command', 'std_msgs/msg/String', channel_id=8)
    bad.publish(cid, b'\x00\x01\x00\x00\xff\xff\xff\x7fc_turn')  # a string length past the end
    bad.publish(cid, b'garbage')
    bad.wait_for(lambda: len(bad.statuses) >= 7, 30.0, 'seven status errors')
    text = [s['message'] for s in bad.statuses]
    assert all(s['level'] == 2 for s in bad.statuses)
    assert any('99999' in t for t in text)
    assert any('client publish to /fish/joint_targets refused' in t for t in text)
    assert any('did not advertise or was refused' in t for t in text)
    assert sum('does not decode as std_msgs/msg/String' in t for t in text) == 2
    probe.spin_for(1.0)
    assert commands == []
    assert all(
        i.node_name != 'foxglove'
        for i in probe.node.get_publishers_info_by_topic('/fish/joint_targets')
    )
    assert targets  # the cpg's own, still coming
    good = bridge()
    good.subscribe('/fish/joint_targets')
    good.wait_for(
        lambda: len(good.messages.get('/fish/joint_targets', ())) > 10,
        30.0,
        'joint targets for a well-behaved client',
    )


@pytest.mark.parametrize('bridge', [['-p', 'client_buffer_frames:=16']], indirect=True)
def test_a_client_that_never_reads_does_not_slow_the_cpg(launch, probe, bridge):
    """The cpg's 50 Hz, on its stamps, with a client that reads the camera (30 Hz 640 x 480),
    one that reads the joint targets, and then also one that subscribes both and never
    reads: the bridge drops what that client does not take (its memory grows by far less
    than the 150 camera frames published meanwhile), and goes on relaying the joint targets
    to the client that reads (at least half), the cpg's stamps 20 ms apart. Counted, not
    timed: the cpg's rate on the wall clock is a benchmark's figure (the note's), not a
    bound a shared machine can hold."""
    import json
    import socket

    launch('sim')
    launch(
        'sim_camera',
        ['-p', 'camera_rate:=30.0', '-p', 'camera_width:=640', '-p', 'camera_height:=480'],
    )
    launch('cpg')
    targets = probe.subscribe(JointState, '/fish/joint_targets', qos.TARGETS)
    images = probe.subscribe(Image, '/camera/image_raw', qos.SENSOR)
    probe.spin_until(lambda: targets and images, 180.0, 'the cpg and the camera up')
    viewer = bridge()  # reads the camera: the bridge relays every frame to it
    viewer.subscribe('/camera/image_raw', 60.0)
    viewer.wait_for(
        lambda: len(viewer.messages.get('/camera/image_raw', ())) > 10,
        60.0,
        'camera frames at the client that reads',
    )
    reading = bridge()  # reads the joint targets: small frames, none need be dropped
    reading.subscribe('/fish/joint_targets', 60.0)
    image_id = reading.channels['/camera/image_raw']['id']
    targets_id = reading.channels['/fish/joint_targets']['id']
    published = len(images)
    stuck = socket.create_connection(('127.0.0.1', bridge.port))
    stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stuck.sendall(
        b'GET / HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: '
        b'Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n'
        b'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.websocket.v1'
        b'\r\n\r\n'
    )
    data = json.dumps(
        {
            'op': 'subscribe',
            'subscriptions': [
                {'id': 1, 'channelId': image_id},
                {'id': 2, 'channelId': targets_id},
            ],
        }
    ).encode()
    stuck.sendall(bytes([0x81, 0xFE]) + len(data).to_bytes(2, 'big') + b'\0\0\0\0' + data)
    # the stuck client's backlog (16 in the SDK, a few frames in the relay) fills within
    # its first 20 frames; from then on, 150 camera frames (138 MB) published
    probe.spin_until(
        lambda: len(images) >= published + 20, 60.0, 'camera frames after the stuck client'
    )
    before, start = _rss_bytes(bridge.pid), len(images)
    probe.spin_until(lambda: len(images) >= start + 150, 120.0, '150 more camera frames')
    grown = _rss_bytes(bridge.pid) - before
    # queued, they would be 138 MB in the bridge; bounded: 21 frames (19 MB) held for it,
    # the rest in the kernel's localhost socket buffers, and allocator slack
    assert grown < 60e6, f'the bridge grew by {grown / 1e6:.0f} MB with a stuck client'
    # 300 joint targets (6 s at 50 Hz) published while the stuck client is connected
    start = len(targets)
    probe.spin_until(lambda: len(targets) >= start + 300, 120.0, '300 more joint targets')
    during = [convert.time_seconds(m.header.stamp) for m in targets[start : start + 300]]
    gaps = [b - a for a, b in zip(during, during[1:], strict=False)]
    assert statistics.median(gaps) == pytest.approx(0.02, abs=0.005)

    seen, decoded = set(), [0]

    def relayed():
        frames = reading.messages.get('/fish/joint_targets', [])
        for _, p in frames[decoded[0] :]:
            s = STORE.deserialize_cdr(p, 'sensor_msgs/msg/JointState').header.stamp
            seen.add(s.sec + s.nanosec * 1e-9)
        decoded[0] = len(frames)
        return seen

    # relayed in order: once a later target is at the client, every one of those that
    # will come has come
    reading.wait_for(
        lambda: max(relayed(), default=0.0) >= during[-1],
        60.0,
        'a target as late as the last of those at the client that reads',
    )
    got = relayed()
    missing = [t for t in during if t not in got]
    # the bridge drops rather than queues (its ROS subscription keeps 10, a client's backlog
    # 16 messages here): with both cores busy it lost 5 targets in one 200 ms stall of its own.
    # Had the stuck client stalled the bridge, the reader would get next to none; half is a
    # floor any machine meets (how many a busy one drops is bench_foxglove.py --stuck's)
    assert len(missing) <= 150, f'{len(missing)} of 300 joint targets not relayed: {missing}'
    n = len(viewer.messages['/camera/image_raw'])
    viewer.wait_for(
        lambda: len(viewer.messages['/camera/image_raw']) > n + 30,
        60.0,
        'camera frames still reaching the client that reads',
    )
    stuck.close()
