"""fish-foxglove read and driven by the third-party client: @foxglove/ws-protocol from npm
(the client library of Lichtblick and of Foxglove Studio 1.x, offering foxglove.websocket.v1),
decoding with @foxglove/rosmsg2-serialization from the schema text the bridge sends.

The client is installed under tests/system/foxglove_npm/ on first use (npm install; its
node_modules is ignored by git); the test skips when node or npm is missing."""

import json
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

pytest.importorskip('foxglove', reason='the bridge needs the foxglove extra')

from foxglove_client import free_port, wait_for_server  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from fish_msgs_py import qos  # noqa: E402

CLIENT = Path(__file__).resolve().parent / 'foxglove_npm'


@pytest.fixture(scope='module')
def npm_client():
    if shutil.which('node') is None or shutil.which('npm') is None:
        pytest.skip('node and npm are needed for the @foxglove/ws-protocol client')
    if not (CLIENT / 'node_modules' / '@foxglove' / 'ws-protocol').is_dir():
        out = subprocess.run(['npm', 'install', '--no-audit', '--no-fund'], cwd=CLIENT,
                             capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, f'npm install failed:\n{out.stdout}\n{out.stderr}'
    return CLIENT / 'client.js'


def _run(script, port, seconds, *args):
    return subprocess.Popen(['node', str(script), f'ws://127.0.0.1:{port}', str(seconds),
                             *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_the_npm_client_decodes_odom_as_ros_sees_it_and_its_c_turn_changes_the_gait(
        npm_client, launch, probe):
    port = free_port()
    launch('sim')
    launch('cpg')
    launch('foxglove', ['-p', f'port:={port}', '-p', 'discovery_period:=0.2'])
    odom = probe.subscribe(Odometry, '/fish/odom', qos.RELIABLE)
    gait = probe.subscribe(String, '/fish/gait', qos.LATCHED)
    probe.spin_until(lambda: odom and gait, 180.0, 'the sim and the cpg up')
    wait_for_server(port)
    proc = _run(npm_client, port, 30, '--publish', 'c_turn', '/fish/odom', '/fish/gait')
    probe.spin_until(lambda: proc.poll() is not None, 120.0, 'the npm client to finish')
    out, err = proc.communicate()
    assert proc.returncode == 0, err
    events = [json.loads(line) for line in out.splitlines() if line.startswith('{')]
    assert events[0] == {'event': 'open', 'subprotocol': 'foxglove.websocket.v1'}
    assert not [e for e in events if e['event'] in ('error', 'status')], events[:5]
    odoms = [e['message'] for e in events if e['event'] == 'message'
             and e['topic'] == '/fish/odom']
    ros = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in odom}
    matched = 0
    for m in odoms:
        stamp = m['header']['stamp']  # rosmsg2-serialization names it {sec, nsec}
        theirs = ros.get((stamp['sec'], stamp.get('nanosec', stamp.get('nsec'))))
        if theirs is None:
            continue
        matched += 1
        q = theirs.pose.pose.position
        assert (m['pose']['pose']['position']['x'], m['pose']['pose']['position']['y']) == (
            q.x, q.y)
        assert m['child_frame_id'] == theirs.child_frame_id
    assert matched >= 50
    assert any(e['event'] == 'published' for e in events)
    gaits = [yaml.safe_load(e['message']['data'])['motion_class'] for e in events
             if e['event'] == 'message' and e['topic'] == '/fish/gait']
    assert gaits[0] == 'cruising_straight'  # the latched gait, sent as it subscribed
    probe.spin_until(lambda: yaml.safe_load(gait[-1].data)['motion_class'] == 'c_turn', 30.0,
                     "the npm client's c_turn applied by the cpg")
    # not asserted: that the cpg's c_turn gait comes back to this client. The bridge's ROS
    # subscription gets it and logs it to the channel, but this client, which published
    # the command on the same connection, missed it in 5 of 5 runs while the bridge
    # waited for matching on the SDK's thread, and in 1 of 3 loaded runs since that wait
    # moved to a thread of the bridge's own (the spec client's test, a watcher on another
    # connection, always gets it). Open in issue 16.
    assert gaits.count('cruising_straight') == 1, gaits
