"""The recorder's bookkeeping on a stand-in node (no rclpy.init, no DDS): topics found,
wire bytes written, split on its timer into rosbag2's split layout, a failed write. The
recorder over real DDS is tests/system/test_bags.py."""

from types import SimpleNamespace

import pytest
import yaml
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from fish_bringup.bag_record_play import Recorder

TS = get_typestore(Stores.ROS2_JAZZY)
STRING = 'std_msgs/msg/String'


class StandInNode:
    """What the recorder asks of its node: the graph, subscriptions, timers and a clock."""

    def __init__(self, topics):
        self.topics = topics  # {topic: (msgtype, [offered QoSProfile])}
        self.subscriptions, self.timers = {}, []
        self.now_ns = 1_700_000_000_000_000_000

    def get_topic_names_and_types(self):
        return [(t, [msgtype]) for t, (msgtype, _) in self.topics.items()]

    def get_publishers_info_by_topic(self, topic):
        return [SimpleNamespace(qos_profile=p) for p in self.topics[topic][1]]

    def create_subscription(self, cls, topic, callback, qos, raw=False):
        assert raw, 'the recorder takes the wire bytes'
        self.subscriptions[topic] = callback

    def create_timer(self, period, callback):
        self.timers.append((period, callback))

    def get_clock(self):
        return SimpleNamespace(now=lambda: SimpleNamespace(nanoseconds=self.now_ns))

    def deliver(self, topic, text):
        self.now_ns += 10_000_000
        self.subscriptions[topic](TS.serialize_cdr(TS.types[STRING](data=text), STRING))


def latched():
    return QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def split_timer(node):
    (callback,) = [cb for period, cb in node.timers if period == 1.0]
    return callback


def test_the_recorder_splits_on_its_timer_into_files_listed_in_one_metadata(tmp_path):
    node = StandInNode(
        {'/fish/gait': (STRING, [latched()]), '/rosout': (STRING, [QoSProfile(depth=10)])}
    )
    bag = tmp_path / 'run'
    recorder = Recorder(node, bag, split_seconds=1.0, log=lambda line: None)
    assert set(node.subscriptions) == {'/fish/gait'}  # /rosout is left out by default
    sent = []
    for n in (3, 4):
        for _ in range(n):
            sent.append(f'gait {len(sent)}')
            node.deliver('/fish/gait', sent[-1])
        split_timer(node)()
    node.topics['/fish/pilot/state'] = (STRING, [QoSProfile(depth=10)])
    recorder.scan()  # a topic that appeared later: from the next file on
    node.deliver('/fish/pilot/state', 'idle')
    split_timer(node)()
    split_timer(node)()  # nothing since: no empty file
    recorder.close()
    assert recorder.files_closed == 3
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['relative_file_paths'] == ['run_0.mcap', 'run_1.mcap', 'run_2.mcap']
    assert [f['message_count'] for f in meta['files']] == [3, 4, 1]
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        got = [
            TS.deserialize_cdr(raw, c.msgtype).data
            for c, _, raw in reader.messages()
            if c.topic == '/fish/gait'
        ]
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert counts == {'/fish/gait': 7, '/fish/pilot/state': 1}
    assert got == sent
    assert qos['/fish/gait'][0].durability.name == 'TRANSIENT_LOCAL'


def test_a_failed_write_stops_the_recorder_and_keeps_the_closed_files(tmp_path, monkeypatch):
    node = StandInNode({'/fish/gait': (STRING, [latched()])})
    bag = tmp_path / 'full'
    lines = []
    recorder = Recorder(node, bag, split_seconds=1.0, log=lines.append)
    for i in range(5):
        node.deliver('/fish/gait', str(i))
    split_timer(node)()
    node.deliver('/fish/gait', '5')

    def full(*_args):
        raise OSError(28, 'No space left on device')

    monkeypatch.setattr(recorder.writer.writer, 'write', full)
    node.deliver('/fish/gait', '6')
    assert recorder.failed is not None and recorder.failed_file.name == 'full_1.mcap'
    assert any('No space left on device' in line for line in lines)
    node.deliver('/fish/gait', '7')  # ignored once stopped
    split_timer(node)()
    recorder.close()
    assert recorder.counts['/fish/gait'] == 6 and recorder.files_closed == 1
    with Reader(bag) as reader:
        assert reader.message_count == 5


def test_the_recorder_never_overwrites_a_bag(tmp_path):
    from fish_bringup.bag_record_play import BagError

    with pytest.raises(BagError, match='exists already'):
        Recorder(StandInNode({}), tmp_path)


def test_the_split_timer_returns_while_the_metadata_write_waits(tmp_path, monkeypatch):
    """The callbacks go on writing while the writer thread's metadata write is held up: the
    split timer hands the file over and returns."""
    import threading

    from fish_msgs_py import split_bag

    node = StandInNode({'/fish/gait': (STRING, [latched()])})
    bag = tmp_path / 'run'
    recorder = Recorder(node, bag, split_seconds=1.0, log=lambda line: None)
    release, order, write = threading.Event(), [], split_bag.write_metadata
    reached = threading.Event()

    def blocked(path, information):
        reached.set()  # the writer thread has the file's entry: only its write waits
        release.wait(timeout=30)  # generous: only a timer that waits for it gets here first
        order.append('listed')
        write(path, information)

    monkeypatch.setattr(split_bag, 'write_metadata', blocked)
    for i in range(4):
        node.deliver('/fish/gait', str(i))
    split_timer(node)()
    for i in range(4, 9):
        node.deliver('/fish/gait', str(i))
    order.append('delivered')
    # the first write (the bag's empty metadata at open) passed before the patch; a file
    # counts as closed once its listing is written, not once the thread has its entry
    assert reached.wait(timeout=60)
    assert recorder.counts['/fish/gait'] == 9 and recorder.files_closed == 0
    release.set()
    recorder.close()
    assert order == ['delivered', 'listed', 'listed']
    assert recorder.failed is None and recorder.files_closed == 2
    with Reader(bag) as reader:
        assert [f['message_count'] for f in reader.storage.files] == [4, 5]
