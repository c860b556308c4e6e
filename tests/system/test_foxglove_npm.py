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
        out = subprocess.run(
            ['npm', 'install', '--no-audit', '--no-fund'],
            cwd=CLIENT,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert out.returncode == 0, f'npm install failed:\n{out.stdout}\n{out.stderr}'
    return CLIENT / 'client.js'


def _run(script, port, deadline, out, *args):
    """The client, its JSON lines into the file ``out`` (stderr next to it).

    A file, not a pipe: node writes to a pipe asynchronously, so lines that a pipe nobody
    reads cannot take yet would wait in the client, and its exit would lose them (the first
    64 KiB, a pipe's capacity, was all that came through)."""
    with open(out, 'wb') as stdout, open(out.with_suffix('.err'), 'wb') as stderr:
        return subprocess.Popen(
            ['node', str(script), f'ws://127.0.0.1:{port}', str(deadline), *args],
            stdout=stdout,
            stderr=stderr,
        )


def test_the_npm_client_decodes_odom_as_ros_sees_it_and_its_c_turn_changes_the_gait(
    npm_client, launch, probe, tmp_path
):
    port = free_port()
    launch('sim')
    launch('cpg')
    launch('foxglove', ['-p', f'port:={port}', '-p', 'discovery_period:=0.2'])
    odom = probe.subscribe(Odometry, '/fish/odom', qos.RELIABLE)
    gait = probe.subscribe(String, '/fish/gait', qos.LATCHED)
    probe.spin_until(lambda: odom and gait, 180.0, 'the sim and the cpg up')
    wait_for_server(port)
    out = tmp_path / 'npm_client.jsonl'
    # the client stops once it has 100 odometry messages and the cpg's c_turn gait, or at
    # its deadline (a generous one: nothing here is timed)
    proc = _run(
        npm_client,
        port,
        120,
        out,
        '--publish',
        'c_turn',
        '--count',
        '/fish/odom',
        '100',
        '--until',
        '/fish/gait',
        'motion_class: c_turn',
        '/fish/odom',
        '/fish/gait',
    )
    probe.spin_until(lambda: proc.poll() is not None, 240.0, 'the npm client to finish')
    assert proc.returncode == 0, out.with_suffix('.err').read_text()
    events = [json.loads(line) for line in out.read_text().splitlines() if line.startswith('{')]
    assert events[0] == {'event': 'open', 'subprotocol': 'foxglove.websocket.v1'}
    assert not [e for e in events if e['event'] in ('error', 'status')], events[:5]
    assert events[-1] == {'event': 'done', 'reason': 'conditions'}, (
        'the npm client did not get 100 odometry messages and the c_turn gait by its '
        f'deadline: {[e for e in events if e["event"] != "message"]}'
    )
    odoms = [
        e['message'] for e in events if e['event'] == 'message' and e['topic'] == '/fish/odom'
    ]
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
            q.x,
            q.y,
        )
        assert m['child_frame_id'] == theirs.child_frame_id
    assert matched >= 50
    published = [i for i, e in enumerate(events) if e['event'] == 'published']
    assert published
    gaits = [
        (i, yaml.safe_load(e['message']['data'])['motion_class'])
        for i, e in enumerate(events)
        if e['event'] == 'message' and e['topic'] == '/fish/gait'
    ]
    assert gaits[0][1] == 'cruising_straight'  # the latched gait, sent as it subscribed
    probe.spin_until(
        lambda: yaml.safe_load(gait[-1].data)['motion_class'] == 'c_turn',
        30.0,
        "the npm client's c_turn applied by the cpg",
    )
    # the cpg's c_turn gait comes back to the client that published the command, after it
    # published it, and the latched gait came once
    assert 'c_turn' in [c for i, c in gaits if i > published[0]], gaits
    assert [c for _, c in gaits].count('cruising_straight') == 1, gaits
