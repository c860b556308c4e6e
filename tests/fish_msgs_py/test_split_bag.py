"""rosbag2's split layout (fish_msgs_py.split_bag), read back with rosbags' own readers, and
the readers of the suite on it, on the old part_NNNN layout and on a damaged one."""

import logging
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from fish_msgs_py import split_bag
from fish_msgs_py.bags import BagLayoutError, bag_parts, open_reader, part_path, storage_files
from fish_msgs_py.split_bag import SplitWriter

TS = get_typestore(Stores.ROS2_JAZZY)
STRING = 'std_msgs/msg/String'
FOREVER = QosTime(sec=9223372036, nsec=854775807)
RELIABLE = Qos(
    history=QosHistory.KEEP_LAST,
    depth=10,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.TRANSIENT_LOCAL,
    deadline=FOREVER,
    lifespan=FOREVER,
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=FOREVER,
    avoid_ros_namespace_conventions=False,
)

# A metadata.yaml as rosbag2 (Jazzy) writes it for a bag split in two MCAP files: the layout
# of rosbag2_storage's yaml.hpp (BagMetadata, TopicMetadata, TopicInformation,
# FileInformation) and qos.cpp (rclcpp::QoS) on rosbag2's jazzy branch, for version 9. It was
# transcribed, not produced here (no rosbag2 on PyPI). Version 9 writes offered_qos_profiles
# as a YAML sequence with the policies' names; up to version 8 it was one YAML string with
# the policies' numbers (as in rosbag2's own test bag
# rosbag2_tests/resources/mcap/bag_with_topics_and_service_events, version 8), and Jazzy's
# decoder of version 9 refuses a string there.
ROSBAG2_JAZZY_SPLIT = """\
rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1999000000
  starting_time:
    nanoseconds_since_epoch: 1718000000000000000
  message_count: 20
  topics_with_message_count:
    - topic_metadata:
        name: /chatter
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 7
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: STRING_HASH
      message_count: 20
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - rosbag2_2024_06_10-06_13_20_0.mcap
    - rosbag2_2024_06_10-06_13_20_1.mcap
  files:
    - path: rosbag2_2024_06_10-06_13_20_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1718000000000000000
      duration:
        nanoseconds: 999000000
      message_count: 10
    - path: rosbag2_2024_06_10-06_13_20_1.mcap
      starting_time:
        nanoseconds_since_epoch: 1718000001000000000
      duration:
        nanoseconds: 999000000
      message_count: 10
  custom_data: ~
  ros_distro: jazzy
""".replace(
    'STRING_HASH', 'RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18'
)


def message(text):
    return TS.serialize_cdr(TS.types[STRING](data=text), STRING)


def write_split(path, plan, storage='mcap'):
    """Write a split bag: ``plan`` is one {topic: count} per file. Returns what was written:
    [(topic, stamp ns, text)] in order."""
    writer = SplitWriter(path, storage=storage)
    writer.open()
    handles, written, stamp = {}, [], 1_700_000_000_000_000_000
    for i, counts in enumerate(plan):
        if i:
            assert writer.split()
        for topic, count in counts.items():
            if topic not in handles:
                handles[topic] = writer.add_connection(
                    topic, STRING, typestore=TS, offered_qos_profiles=[RELIABLE]
                )
            for _ in range(count):
                stamp += 10_000_000
                text = f'{topic} {len(written)}'
                writer.write(handles[topic], stamp, message(text))
                written.append((topic, stamp, text))
    writer.close()
    return written


def read_all(paths):
    with AnyReader(paths, default_typestore=TS) as reader:
        return [
            (c.topic, t, reader.deserialize(raw, c.msgtype).data)
            for c, t, raw in reader.messages()
        ]


PLAN = [{'/a': 5, '/b': 2}, {'/a': 3}, {'/a': 4, '/c': 6}]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_rosbags_reader_opens_a_split_bag_as_one_bag_with_the_counts_written(tmp_path, storage):
    bag = tmp_path / 'run'
    written = write_split(bag, PLAN, storage)
    ext = 'mcap' if storage == 'mcap' else 'db3'
    assert sorted(p.name for p in bag.iterdir()) == sorted(
        ['metadata.yaml', f'run_0.{ext}', f'run_1.{ext}', f'run_2.{ext}']
    )
    with Reader(bag) as reader:  # rosbags' rosbag2 reader, not the suite's
        assert reader.message_count == len(written) == 20
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {'/a': 12, '/b': 2, '/c': 6}
        assert [f['message_count'] for f in reader.storage.files] == [7, 3, 10]
        assert reader.start_time == written[0][1]
        assert reader.end_time == written[-1][1] + 1  # rosbags' end is exclusive
        got = [
            (c.topic, t, TS.deserialize_cdr(raw, c.msgtype).data)
            for c, t, raw in reader.messages()
        ]
    assert got == written
    assert read_all([bag]) == written


def test_the_metadata_lists_each_file_with_its_start_duration_and_count(tmp_path):
    bag = tmp_path / 'run'
    written = write_split(bag, PLAN)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['relative_file_paths'] == ['run_0.mcap', 'run_1.mcap', 'run_2.mcap']
    bounds = [0, 7, 10, 20]
    for i, f in enumerate(meta['files']):
        stamps = [t for _, t, _ in written[bounds[i] : bounds[i + 1]]]
        assert f['path'] == f'run_{i}.mcap'
        assert f['message_count'] == len(stamps)
        assert f['starting_time']['nanoseconds_since_epoch'] == stamps[0]
        assert f['duration']['nanoseconds'] == stamps[-1] - stamps[0]
    assert meta['starting_time']['nanoseconds_since_epoch'] == written[0][1]
    assert meta['duration']['nanoseconds'] == written[-1][1] - written[0][1]
    assert meta['message_count'] == 20
    assert not (bag / split_bag.STAGING).exists()


def key_paths(node, prefix=''):
    """Every key path of a YAML tree (list items merged under '[]')."""
    out = set()
    if isinstance(node, dict):
        for k, v in node.items():
            out.add(f'{prefix}/{k}')
            out |= key_paths(v, f'{prefix}/{k}')
    elif isinstance(node, list):
        for v in node:
            out |= key_paths(v, f'{prefix}[]')
    return out


def test_the_metadata_has_every_field_rosbag2_writes_for_version_9(tmp_path):
    reference = yaml.safe_load(ROSBAG2_JAZZY_SPLIT)
    bag = tmp_path / 'run'
    write_split(bag, PLAN)
    ours = yaml.safe_load((bag / 'metadata.yaml').read_text())
    assert key_paths(reference) <= key_paths(ours), key_paths(reference) - key_paths(ours)
    info, ref = ours['rosbag2_bagfile_information'], reference['rosbag2_bagfile_information']
    assert list(info) == list(ref)  # rosbag2's order of the keys too
    assert list(info['files'][0]) == list(ref['files'][0])
    topic = info['topics_with_message_count'][0]['topic_metadata']
    assert list(topic) == list(ref['topics_with_message_count'][0]['topic_metadata'])
    for key in ('version', 'storage_identifier', 'compression_format', 'compression_mode'):
        assert info[key] == ref[key], key
    # the QoS is a YAML sequence as rosbag2's version 9, holding what was offered, its keys
    # in rosbag2's order
    offered, ref_qos = (
        topic['offered_qos_profiles'],
        ref['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles'],
    )
    assert isinstance(offered, list) and len(offered) == 1
    assert list(offered[0]) == list(ref_qos[0])
    assert list(offered[0]['deadline']) == ['sec', 'nsec']
    assert (
        offered[0]['history'],
        offered[0]['reliability'],
        offered[0]['durability'],
        offered[0]['liveliness'],
    ) == ('keep_last', 'reliable', 'transient_local', 'automatic')
    # rosbags reads rosbag2's own file as it reads ours (the reference is a valid layout)
    ref_bag = tmp_path / 'ref'
    ref_bag.mkdir()
    (ref_bag / 'metadata.yaml').write_text(ROSBAG2_JAZZY_SPLIT)
    with pytest.raises(ReaderError, match='missing'):  # its storage files are not here
        Reader(ref_bag).open()


def test_one_file_gives_the_metadata_rosbags_writes_for_a_bag_of_one_file(tmp_path):
    """The merged metadata is a superset of rosbags' own: one file merges to the same."""
    qos = [RELIABLE]
    with Writer(tmp_path / 'plain', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection('/a', STRING, typestore=TS, offered_qos_profiles=qos)
        for i in range(4):
            w.write(c, 1000 + i, message(str(i)))
    writer = SplitWriter(tmp_path / 'split')
    writer.open()
    h = writer.add_connection('/a', STRING, typestore=TS, offered_qos_profiles=qos)
    for i in range(4):
        writer.write(h, 1000 + i, message(str(i)))
    writer.close()
    plain = yaml.safe_load((tmp_path / 'plain' / 'metadata.yaml').read_text())
    split = yaml.safe_load((tmp_path / 'split' / 'metadata.yaml').read_text())
    plain, split = plain['rosbag2_bagfile_information'], split['rosbag2_bagfile_information']
    assert set(plain) == set(split)
    for info in (plain, split):
        for entry in info['topics_with_message_count']:
            m = entry['topic_metadata']
            assert isinstance(m['offered_qos_profiles'], list)  # rosbags' v9 and ours
    assert split['relative_file_paths'] == ['split_0.mcap']
    assert split['files'][0]['path'] == 'split_0.mcap'
    for info in (plain, split):
        info.pop('relative_file_paths')
        info['files'][0].pop('path')
    assert split == plain


def test_metadata_is_rewritten_as_each_file_closes_and_never_lists_the_open_one(tmp_path):
    bag = tmp_path / 'run'
    writer = SplitWriter(bag)
    writer.open()
    listed = Reader(bag)
    listed.open()
    assert listed.message_count == 0 and listed.storage.files == []  # empty from the start
    listed.close()
    h = writer.add_connection('/a', STRING, typestore=TS)
    total = 0
    for n in (3, 5, 2):
        for _ in range(n):
            writer.write(h, 10**9 + total, message('x'))
            total += 1
        closed_before = total - n
        with Reader(bag) as reader:
            assert reader.message_count == closed_before
        assert writer.current_file.name not in (bag / 'metadata.yaml').read_text()
        writer.split()
        writer.flush()  # the writer thread has listed it
        with Reader(bag) as reader:
            assert reader.message_count == total
    assert writer.split() is False  # nothing written into the open file: it stays open
    writer.close()  # an empty last file is dropped, not listed
    with Reader(bag) as reader:
        assert [f['message_count'] for f in reader.storage.files] == [3, 5, 2]
    assert not (bag / split_bag.STAGING).exists()


def test_an_empty_split_bag_closes_as_an_empty_bag_that_reads(tmp_path):
    bag = tmp_path / 'empty'
    writer = SplitWriter(bag)
    writer.open()
    writer.add_connection('/a', STRING, typestore=TS)
    writer.close()
    with Reader(bag) as reader:
        assert reader.message_count == 0
        assert [c.topic for c in reader.connections] == ['/a']


def test_the_split_writer_never_overwrites_a_bag(tmp_path):
    with pytest.raises(FileExistsError, match='exists already'):
        SplitWriter(tmp_path)
    with pytest.raises(ValueError, match="storage must be one of mcap, sqlite3, received 'bag'"):
        SplitWriter(tmp_path / 'x', storage='bag')


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_bag_listing_a_missing_file_opens_with_the_others_and_names_it(
    tmp_path, caplog, storage
):
    bag = tmp_path / 'run'
    written = write_split(bag, PLAN, storage)
    ext = 'mcap' if storage == 'mcap' else 'db3'
    (bag / f'run_1.{ext}').unlink()  # the 3 messages of /a in the second file
    with caplog.at_level(logging.WARNING, logger='fish_msgs_py.bags'):
        reader = open_reader(bag)
    try:
        counts = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        assert counts == {'/a': 9, '/b': 2, '/c': 6}
        got = [
            (c.topic, t, reader.deserialize(raw, c.msgtype).data)
            for c, t, raw in reader.messages()
        ]
    finally:
        reader.close()
    assert got == written[:7] + written[10:]
    assert f'run_1.{ext}' in caplog.text and 'not there' in caplog.text
    assert [p.name for p in storage_files(bag)] == [f'run_0.{ext}', f'run_2.{ext}']
    for name in ('run_0', 'run_2'):
        (bag / f'{name}.{ext}').unlink()
    with pytest.raises(BagLayoutError, match='none of the storage files'):
        bag_parts(bag)


def test_fish_bag_info_reads_a_split_bag_and_warns_of_a_missing_file(tmp_path):
    bag = tmp_path / 'run'
    write_split(bag, PLAN)
    out = subprocess.run(
        [sys.executable, '-m', 'fish_bringup.cli', 'bag', 'info', str(bag), '--json'],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    info = yaml.safe_load(out.stdout)
    assert info['files'] == 3 and info['messages'] == 20 and info['storage'] == ['mcap']
    assert {t: v['count'] for t, v in info['topics'].items()} == {'/a': 12, '/b': 2, '/c': 6}
    (bag / 'run_2.mcap').unlink()
    out = subprocess.run(
        [sys.executable, '-m', 'fish_bringup.cli', 'bag', 'info', str(bag), '--json'],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert 'run_2.mcap' in out.stderr and 'not there' in out.stderr
    assert yaml.safe_load(out.stdout)['messages'] == 10


def test_the_old_layout_of_part_directories_still_reads(tmp_path):
    root = tmp_path / 'old'
    root.mkdir()
    written = []
    for i, n in enumerate((4, 6)):
        with Writer(part_path(root, i), version=9, storage_plugin=StoragePlugin.MCAP) as w:
            c = w.add_connection('/a', STRING, typestore=TS)
            for _ in range(n):
                t = 10**9 + len(written)
                w.write(c, t, message(str(len(written))))
                written.append(('/a', t, str(len(written))))
    (root / 'part_0002').mkdir()  # killed before it closed: no metadata.yaml
    assert bag_parts(root) == [part_path(root, 0), part_path(root, 1)]
    assert [p.name for p in storage_files(root)] == ['part_0000.mcap', 'part_0001.mcap']
    reader = open_reader(root)
    try:
        assert sum(c.msgcount for c in reader.connections) == 10
        got = [
            (c.topic, t, reader.deserialize(raw, c.msgtype).data)
            for c, t, raw in reader.messages()
        ]
    finally:
        reader.close()
    assert got == written


# --- SIGKILL ----------------------------------------------------------------------------

KILLED_WRITER = r"""
import sys, time
from rosbags.typesys import Stores, get_typestore
from fish_msgs_py.split_bag import SplitWriter
ts = get_typestore(Stores.ROS2_JAZZY)
S = ts.types['std_msgs/msg/String']
writer = SplitWriter(sys.argv[1], storage=sys.argv[2])
writer.open()
h = writer.add_connection('/seq', 'std_msgs/msg/String', typestore=ts)
n, in_file, file_start = 0, 0, time.monotonic()
splits, said = [], 0  # messages written before each split; files said to be closed
while n < 100000:  # 200 Hz, a file a second, until killed (at most ~8 min)
    if time.monotonic() - file_start >= 1.0:
        writer.split()
        splits.append(n)
        in_file, file_start = 0, time.monotonic()
    while said < writer.files_closed:  # listed by the writer thread
        said += 1
        print('closed', said, splits[said - 1], flush=True)
    writer.write(h, 10**18 + n * 5_000_000, ts.serialize_cdr(S(data=str(n)), S.__msgtype__))
    n += 1
    in_file += 1
    if in_file == 20 and writer.files_closed >= 3:
        print('writing', writer.files_closed, n, flush=True)
    time.sleep(0.005)
"""


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkill_with_one_second_files_loses_at_most_the_file_being_written(
    tmp_path, caplog, storage
):
    bag = tmp_path / 'killed'
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(
            [str(Path(split_bag.__file__).parents[1]), os.environ.get('PYTHONPATH', '')]
        ),
    )
    child = subprocess.Popen(
        [sys.executable, '-c', KILLED_WRITER, str(bag), storage],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    closed = {}  # files closed -> messages written before the split
    last = None
    try:
        for line in child.stdout:  # the child writes for minutes unless killed
            kind, files, n = line.split()
            if kind == 'closed':
                closed[int(files)] = int(n)
            elif kind == 'writing':  # 20 messages into file 4 (or later): kill it there
                written_at_kill = int(n)
                child.send_signal(signal.SIGKILL)
                break
    finally:
        child.kill()
        rest, _ = child.communicate(timeout=60)
    assert child.returncode == -signal.SIGKILL
    for line in rest.splitlines():  # a file may have closed between the line and the kill
        kind, files, n = line.split()
        if kind == 'closed':
            closed[int(files)] = int(n)
            last = 'closed'
    assert len(closed) >= 3
    with caplog.at_level(logging.WARNING, logger='fish_msgs_py.bags'):
        got = read_all(bag_parts(bag))
    seq = [int(text) for _, _, text in got]
    listed = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    # every closed file is listed and reads whole: the messages before its split, in order
    assert len(listed['files']) == max(closed)
    assert seq == list(range(closed[max(closed)]))
    assert [f['message_count'] for f in listed['files']] == [
        closed[i] - closed.get(i - 1, 0) for i in sorted(closed)
    ]
    # what is lost is the file being written (not empty when no file closed after the
    # child said so), left in the staging directory and named by the readers
    if last is None:
        assert written_at_kill > len(seq)
    assert 'was being written' in caplog.text


def test_a_failure_while_a_file_closes_keeps_the_files_closed_before_listed(tmp_path, monkeypatch):
    bag = tmp_path / 'full'
    writer = SplitWriter(bag)
    writer.open()
    h = writer.add_connection('/a', STRING, typestore=TS)
    for i in range(5):
        writer.write(h, 10**9 + i, message(str(i)))
    writer.split()
    writer.flush()
    for i in range(5, 8):
        writer.write(h, 10**9 + i, message(str(i)))

    def full(*_args, **_kwargs):
        raise OSError(28, 'No space left on device')

    monkeypatch.setattr(Path, 'write_text', full)  # every metadata write: rosbags' and ours
    assert writer.split()  # handed to the writer thread, whose close fails
    with pytest.raises(OSError, match='No space left'):
        writer.flush()
    with pytest.raises(OSError, match='No space left'):  # and the next message is refused
        writer.write(h, 10**9 + 8, message('8'))
    monkeypatch.undo()
    writer.abort()
    assert not (bag / split_bag.STAGING).exists()
    with Reader(bag) as reader:
        assert reader.message_count == 5
        assert [
            int(TS.deserialize_cdr(raw, c.msgtype).data) for c, _, raw in reader.messages()
        ] == list(range(5))


def test_a_metadata_rewrite_that_fails_leaves_the_previous_file_whole(tmp_path, monkeypatch):
    split_bag.write_metadata(tmp_path, split_bag.merge_metadata([], 'mcap'))
    before = (tmp_path / 'metadata.yaml').read_text()

    def full(*_args):
        raise OSError(28, 'No space left on device')

    monkeypatch.setattr(split_bag.os, 'replace', full)
    info = split_bag.merge_metadata([], 'mcap')
    info['message_count'] = 99
    with pytest.raises(OSError, match='No space left'):
        split_bag.write_metadata(tmp_path, info)
    assert (tmp_path / 'metadata.yaml').read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ['metadata.yaml']  # no .tmp left


# --- a split at hour scale: constant work, off the writing thread --------------------------


def _file_entries(node):
    """How many ``files`` entries (a mapping with a path and a message count) ``node``
    holds."""
    if isinstance(node, dict):
        own = int('path' in node and 'message_count' in node)
        return own + sum(_file_entries(v) for v in node.values())
    if isinstance(node, list):
        return sum(_file_entries(v) for v in node)
    return 0


def test_a_split_merges_and_dumps_only_the_file_it_closes(tmp_path, monkeypatch):
    """The work of a split does not grow with the files closed before it: per split, the
    topics of one file are normalised and one file entry is dumped, at file 1 as at 40."""
    work = {'topics': 0, 'entries': 0}
    topic_metadata, safe_dump = split_bag._topic_metadata, split_bag.yaml.safe_dump

    def counted_topic(topic):
        work['topics'] += 1
        return topic_metadata(topic)

    def counted_dump(data, *args, **kwargs):
        work['entries'] += _file_entries(data)
        return safe_dump(data, *args, **kwargs)

    monkeypatch.setattr(split_bag, '_topic_metadata', counted_topic)
    monkeypatch.setattr(split_bag.yaml, 'safe_dump', counted_dump)
    writer = SplitWriter(tmp_path / 'run')
    writer.open()
    handles = [
        writer.add_connection(t, STRING, typestore=TS, offered_qos_profiles=[RELIABLE])
        for t in ('/a', '/b', '/c')
    ]
    per_split = []
    for k in range(40):
        for h in handles:
            writer.write(h, 10**9 + k, message(str(k)))
        before = dict(work)
        assert writer.split()
        writer.flush()
        per_split.append((work['topics'] - before['topics'], work['entries'] - before['entries']))
    writer.close()
    assert per_split == [(3, 1)] * 40
    with Reader(tmp_path / 'run') as reader:
        assert len(reader.storage.files) == 40 and reader.message_count == 120


def test_the_metadata_text_joined_from_cached_entries_is_what_yaml_dumps(tmp_path):
    """metadata.yaml as written equals yaml.safe_dump of the whole mapping, byte for byte,
    also for names that YAML quotes or folds."""
    bag = tmp_path / ('a bag name with spaces that is long enough to fold ' * 2).strip()
    write_split(bag, PLAN + [{'/a': 1, '/d: x': 2}])
    text = (bag / 'metadata.yaml').read_text()
    info = yaml.safe_load(text)['rosbag2_bagfile_information']
    assert len(info['files']) == 4
    assert text == yaml.safe_dump(
        {'rosbag2_bagfile_information': info}, sort_keys=False, default_flow_style=False
    )


def _blocked_metadata_writes(monkeypatch, order):
    """Metadata writes of the writer thread that wait for the returned event."""
    import threading

    release, write = threading.Event(), split_bag.write_metadata

    def blocked(bag, information):
        release.wait(timeout=30)  # generous: only a split that waits for it gets here first
        order.append('metadata written')
        write(bag, information)

    monkeypatch.setattr(split_bag, 'write_metadata', blocked)
    return release


def test_messages_are_written_while_the_metadata_write_waits(tmp_path, monkeypatch):
    bag = tmp_path / 'run'
    writer = SplitWriter(bag)
    writer.open()
    h = writer.add_connection('/a', STRING, typestore=TS)
    order = []
    release = _blocked_metadata_writes(monkeypatch, order)
    for i in range(3):
        writer.write(h, 10**9 + i, message(str(i)))
    assert writer.split()
    for i in range(3, 10):
        writer.write(h, 10**9 + i, message(str(i)))
    order.append('messages written')
    assert writer.files_closed == 0 and writer.files_pending == 1
    release.set()
    writer.flush()
    assert order == ['messages written', 'metadata written']
    assert writer.files_closed == 1 and writer.files_pending == 0
    writer.close()
    with Reader(bag) as reader:
        assert [f['message_count'] for f in reader.storage.files] == [3, 7]
        assert [
            int(TS.deserialize_cdr(raw, c.msgtype).data) for c, _, raw in reader.messages()
        ] == list(range(10))


def test_a_writer_killed_with_a_file_still_closing_keeps_the_listed_files_readable(
    tmp_path, monkeypatch
):
    """Never closed (as a killed process): the files listed before read whole, the file
    whose listing was under way is not in metadata.yaml, nor is the one being written."""
    bag = tmp_path / 'run'
    writer = SplitWriter(bag)
    writer.open()
    h = writer.add_connection('/a', STRING, typestore=TS)
    for n in (4, 6):
        for _ in range(n):
            writer.write(h, 10**9 + writer.file_messages, message('x'))
        writer.split()
    writer.flush()
    order = []
    release = _blocked_metadata_writes(monkeypatch, order)
    for i in range(5):
        writer.write(h, 2 * 10**9 + i, message(str(i)))
    writer.split()  # its listing waits for the release
    writer.write(h, 3 * 10**9, message('open'))
    with Reader(bag) as reader:  # what a kill now leaves
        assert [f['path'] for f in reader.storage.files] == ['run_0.mcap', 'run_1.mcap']
        assert reader.message_count == 10 == sum(1 for _ in reader.messages())
    # the readers name the file being written (and the one closing, until it is moved); the
    # next one, opened ahead, is out of their sight
    staged = {p.name for p in (bag / split_bag.STAGING).glob('*/*.mcap')}
    assert staged - {'run_2.mcap'} == {'run_3.mcap'}
    assert storage_files(bag) == [bag / 'run_0.mcap', bag / 'run_1.mcap']
    release.set()
    writer.abort()  # the test's own tidying: the pending file is listed, the open one given up
    with Reader(bag) as reader:
        assert [f['message_count'] for f in reader.storage.files] == [4, 6, 5]


def test_opening_a_split_bag_parses_each_qos_text_once(tmp_path, monkeypatch):
    """rosbags parses the QoS YAML of every channel of every MCAP file; the suite's reader
    has the same text parsed once (a 360-file bag spent 6 s of 7 there)."""
    from ruamel.yaml import YAML

    bag = tmp_path / 'run'
    write_split(bag, [{'/a': 2, '/b': 1}] * 20)  # 40 channels, one QoS text
    loads, load = [], YAML.load

    def counted(self, stream):
        if isinstance(stream, str) and 'history' in stream and 'rosbag2' not in stream:
            loads.append(stream)
        return load(self, stream)

    monkeypatch.setattr(YAML, 'load', counted)
    reader = open_reader(bag)
    try:
        assert sum(c.msgcount for c in reader.connections) == 60
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    finally:
        reader.close()
    assert len(loads) <= 1  # none when an earlier test of this process parsed it
    assert qos['/a'][0].reliability.name == 'RELIABLE' and qos['/a'] == qos['/b']
