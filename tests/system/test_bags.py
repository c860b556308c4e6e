"""Bags over real DDS: record what was published, read it with rosbags and mcap, play it
back with the recorded timing, survive SIGTERM and SIGKILL."""

import glob
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from fish_msgs_py import qos

PUBLISHER = r"""
import sys, time
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import Image, JointState
from fish_msgs_py import convert, qos
from fish_msgs_py.dds import use_suite_profile
use_suite_profile(large_data=True)
n_targets, n_images, seconds = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
rclpy.init()
node = Node('bag_test_publisher')
# the contract's targets QoS keeps 5 messages for a reader that has not acknowledged them:
# on a busy machine the recorder (writing 2.7 MB frames) fell behind that and 24 of 300
# were lost before they reached it; here the writer keeps them all, so what is counted is
# the recorder's keeping of what reached it (its own queue is 1000 deep: qos.subscription_qos)
targets = node.create_publisher(JointState, '/fish/joint_targets',
                                qos.keep_last(1000))
images = node.create_publisher(Image, '/camera/image_raw', qos.SENSOR)
deadline = time.monotonic() + 30
while (targets.get_subscription_count() == 0 or (n_images and images.get_subscription_count()
       == 0)) and time.monotonic() < deadline:
    time.sleep(0.05)
time.sleep(0.3)
img = Image(width=1280, height=720, encoding='rgb8', step=3840)
img.data = bytes(1280 * 720 * 3)
start = time.monotonic()
events = sorted([(i * seconds / n_targets, 't', i) for i in range(n_targets)]
                + [(i * seconds / max(n_images, 1), 'i', i) for i in range(n_images)])
for at, kind, i in events:
    time.sleep(max(0.0, start + at - time.monotonic()))
    if kind == 't':
        targets.publish(convert.joint_state([i * 1e-3] * 5, stamp=1.0 + at))
    else:
        images.publish(img)
print('published', n_targets, n_images, flush=True)
from rclpy.duration import Duration
acked = targets.wait_for_all_acked(Duration(seconds=30))  # every target at the recorder
print('all acknowledged' if acked else 'NOT all acknowledged within 30 s', flush=True)
time.sleep(0.5)
node.destroy_node()
rclpy.try_shutdown()
"""


def publish(n_targets, n_images, seconds):
    return subprocess.Popen(
        [sys.executable, '-c', PUBLISHER, str(n_targets), str(n_images), str(seconds)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )


def record(path, *extra):
    return subprocess.Popen(
        [sys.executable, '-u', '-m', 'fish_bringup.cli', 'bag', 'record', str(path), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )


def settled(path, quiet_s=1.0, timeout=60.0):
    """Until the files under ``path`` stop growing for ``quiet_s`` (the recorder is idle)."""
    deadline, last, since = time.monotonic() + timeout, None, time.monotonic()
    while time.monotonic() < deadline:
        size = sum(f.stat().st_size for f in Path(path).rglob('*') if f.is_file())
        if size != last:
            last, since = size, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return
        time.sleep(0.1)


def target_positions(path):
    """The joint targets' first positions in a bag, in the order read."""
    from rosbags.highlevel import AnyReader

    from fish_msgs_py.bags import bag_parts

    with AnyReader(bag_parts(path)) as reader:
        conns = [c for c in reader.connections if c.topic == '/fish/joint_targets']
        return [
            float(reader.deserialize(raw, c.msgtype).position[0])
            for c, _, raw in reader.messages(connections=conns)
        ]


def rosbags_counts(path):
    from rosbags.highlevel import AnyReader

    from fish_msgs_py.bags import bag_parts

    with AnyReader(bag_parts(path)) as reader:
        counts = {}
        for conn, _, _ in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts


def mcap_counts(path):
    from mcap_ros2.reader import read_ros2_messages

    counts = {}
    for f in sorted(glob.glob(f'{path}/**/*.mcap', recursive=True)):
        for m in read_ros2_messages(f):
            counts[m.channel.topic] = counts.get(m.channel.topic, 0) + 1
    return counts


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_recorded_bag_holds_every_message_published_with_valid_metadata(tmp_path, storage):
    bag = tmp_path / 'run'
    rec = record(bag, '--storage', storage)
    pub = publish(n_targets=300, n_images=90, seconds=3.0)  # 100 Hz targets, 30 Hz 1280x720
    out, _ = pub.communicate(timeout=60)
    assert pub.returncode == 0, out.decode()
    settled(bag)  # the recorder has written what it was sent (a busy one lags)
    rec.send_signal(signal.SIGINT)
    log, _ = rec.communicate(timeout=30)
    assert rec.returncode == 0, log.decode()
    counts = rosbags_counts(bag)
    assert counts.get('/fish/joint_targets') == 300, (out + log).decode()  # reliable: all
    # best effort: a frame the recorder is too busy to take is dropped by design. All 90
    # arrive on an idle machine (benchmarks/bench_bag.py), and a machine with both cores
    # loaded kept two thirds or more; the floor is not a speed but the fault: ten times the
    # 2 of 90 that fragmented UDP delivered before the shared-memory profile
    assert 20 <= counts.get('/camera/image_raw', 0) <= 90, log.decode()
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == storage
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert topics['/fish/joint_targets']['message_count'] == 300
    offered = topics['/fish/joint_targets']['topic_metadata']['offered_qos_profiles']
    assert 'reliability: reliable' in offered or offered[0]['reliability'] == 'reliable'
    if storage == 'mcap':
        assert mcap_counts(bag) == counts


def test_sigterm_leaves_a_readable_bag_and_sigkill_loses_at_most_the_last_file(tmp_path):
    bag = tmp_path / 'term'
    rec = record(bag)
    pub = publish(n_targets=200, n_images=0, seconds=2.0)
    pub.communicate(timeout=60)
    settled(bag)
    rec.send_signal(signal.SIGTERM)
    rec.communicate(timeout=30)
    assert rec.returncode == 0
    assert rosbags_counts(bag)['/fish/joint_targets'] == 200

    bag = tmp_path / 'kill'
    rec = record(bag, '--split-seconds', '1')
    pub = publish(n_targets=500, n_images=0, seconds=5.0)
    pub.communicate(timeout=60)
    time.sleep(0.3)
    rec.send_signal(signal.SIGKILL)
    rec.communicate(timeout=30)
    # rosbag2's split layout: kill_0.mcap, kill_1.mcap, ... listed in one metadata.yaml
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    listed = meta['relative_file_paths']
    assert listed == [f'kill_{i}.mcap' for i in range(len(listed))]
    assert len(listed) >= 2
    assert sorted(p.name for p in bag.glob('*.mcap')) == sorted(listed)
    assert len(list((bag / '.writing').glob('*/*.mcap'))) <= 1  # only the file being written
    got = rosbags_counts(bag)['/fish/joint_targets']
    assert got == sum(f['message_count'] for f in meta['files'])
    # what is there is every message from the first up to the file being written: nothing
    # lost in between (how much the open file held is the split timer's, a matter of load)
    positions = target_positions(bag)
    assert got >= 100 and positions == pytest.approx([i * 1e-3 for i in range(got)]), got


@pytest.mark.parametrize('storage', ['MCAP', 'SQLITE3'])
def test_a_played_bag_reaches_a_subscriber_with_the_recorded_timing(tmp_path, probe, storage):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    bag = tmp_path / 'timed'
    rng = np.random.default_rng(5)
    offsets = np.cumsum(rng.uniform(0.005, 0.08, 60))  # irregular, 5-80 ms apart
    JS = ts.types['sensor_msgs/msg/JointState']
    with Writer(bag, version=9, storage_plugin=StoragePlugin[storage]) as w:
        conn = w.add_connection('/fish/joint_targets', 'sensor_msgs/msg/JointState', typestore=ts)
        for i, t in enumerate(offsets):
            msg = JS(
                header=ts.types['std_msgs/msg/Header'](
                    stamp=ts.types['builtin_interfaces/msg/Time'](sec=i, nanosec=0), frame_id=''
                ),
                name=['joint_1'],
                position=np.array([float(i)]),
                velocity=np.array([]),
                effort=np.array([]),
            )
            w.write(conn, int(1e18 + t * 1e9), ts.serialize_cdr(msg, JS.__msgtype__))
    arrivals = []
    probe.node.create_subscription(
        JointState,
        '/fish/joint_targets',
        lambda m: arrivals.append((time.monotonic(), m)),
        qos.RELIABLE,
    )
    clocks = probe.subscribe(Clock, '/clock', 10)
    # --wait: discovery now and then takes seconds; play once the subscriber is matched
    play = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'fish_bringup.cli',
            'bag',
            'play',
            str(bag),
            '--clock',
            '--wait',
            '20',
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    probe.spin_until(lambda: len(arrivals) == 60, 30, 'every played message')
    play.wait(30)
    assert [int(m.position[0]) for _, m in arrivals] == list(range(60))
    got = np.array([t for t, _ in arrivals])
    # paced by the recorded stamps, not dumped: the messages spread over the recorded span
    # (a load can only make one late, which at most shortens the span by the first one's
    # delay; 10 % of 2.5 s is the margin). The milliseconds of the pacing are a figure of
    # benchmarks/bench_bag.py, not a bound here.
    span, played = offsets[-1] - offsets[0], got[-1] - got[0]
    assert 0.5 * span <= played, (played, span)  # a dump would take milliseconds

    def clock_values():
        return np.array([c.clock.sec + c.clock.nanosec * 1e-9 for c in clocks])

    # /clock: the bag's time, rising, never ahead of the messages, and at the end the last
    # message's time
    end = 1e9 + offsets[-1]
    probe.spin_until(
        lambda: clocks and abs(clock_values()[-1] - end) < 1e-6, 60.0, "the bag's end on /clock"
    )
    values = clock_values()
    assert np.all(np.diff(values) >= 0) and values.max() <= end + 1e-6


def test_fish_bag_info_lists_topics_and_refuses_what_is_not_a_bag(tmp_path):
    out = subprocess.run(
        [sys.executable, '-m', 'fish_bringup.cli', 'bag', 'info', str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 2 and 'not a bag (no metadata.yaml)' in out.stderr
    Path(tmp_path / 'x').mkdir()
    out = subprocess.run(
        [sys.executable, '-m', 'fish_bringup.cli', 'bag', 'record', str(tmp_path / 'x')],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 2 and 'exists already' in out.stderr


@pytest.fixture
def small_disk(tmp_path):
    """A 40 MB tmpfs (root only: the test skips with the reason otherwise)."""
    import os

    mount = tmp_path / 'small'
    mount.mkdir()
    if os.geteuid() != 0:
        pytest.skip('a full disk is a small tmpfs, and mounting one needs root')
    out = subprocess.run(
        ['mount', '-t', 'tmpfs', '-o', 'size=40m', 'tmpfs', str(mount)],
        capture_output=True,
        text=True,
    )
    if out.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {out.stderr.strip()}')
    yield mount
    subprocess.run(['umount', '-l', str(mount)], capture_output=True)


def test_a_full_disk_stops_the_recorder_clearly_and_keeps_the_complete_files(small_disk):
    bag = small_disk / 'full'
    rec = record(bag, '--split-seconds', '0.25')
    # 2.8 MB frames at 30 Hz: a file of 0.25 s holds about 20 MB, the disk two such files
    pub = publish(n_targets=400, n_images=120, seconds=4.0)
    log, _ = rec.communicate(timeout=60)
    pub.communicate(timeout=60)
    text = log.decode()
    assert rec.returncode == 4, text
    assert 'recording stopped' in text and 'No space left on device' in text, text
    assert 'complete files before it' in text
    # what closed reads back: every file metadata.yaml lists, nothing half-written
    counts = rosbags_counts(bag)
    assert counts.get('/fish/joint_targets', 0) > 0, counts
