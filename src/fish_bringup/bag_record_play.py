"""`fish bag record | play | info`: rosbag2 bags through rosbags, from raw subscriptions.

The recorder subscribes every topic it is asked for with ``raw=True`` and writes the bytes
as they came off the wire (``serialize_message`` can add trailing bytes and padding that
rosbags refuses), with the QoS the publishers offer recorded per topic; it finds new topics
every half second. The bag is rosbag2 version 9, MCAP (Jazzy's default) or sqlite3, and
is closed properly on SIGINT and SIGTERM. ``--split-seconds`` splits it as rosbag2 does
(``NAME_0.mcap``, ``NAME_1.mcap``, ... in one bag, :mod:`fish_msgs_py.split_bag`), with
``metadata.yaml`` rewritten as each file closes: a hard kill then loses at most the file
being written (and one still closing), and ``ros2 bag info/play`` take the whole bag. A
file is closed and listed by the split writer's own thread, so a split never holds up the
callbacks that write the messages, at the first file as at the thousandth.

The player republishes the recorded bytes with the recorded timing (scaled by ``--rate``),
with each topic's recorded QoS, optionally ``/clock`` and in a loop.
"""

import sys
import time
from pathlib import Path

from fish_bringup.errors import BringupError
from fish_msgs_py import bags
from fish_msgs_py.bags import BagLayoutError, bag_parts, storage_files

#: Topics left out of ``--all`` (every node has them; they swamp a bag).
EXCLUDED = ('/rosout', '/parameter_events')
STORAGES = ('mcap', 'sqlite3')


#: Exit code of `fish bag record` when a write failed (a full disk): not worth restarting.
EXIT_WRITE_FAILED = 4


class BagError(BringupError, RuntimeError):
    """A bag that cannot be written or read (the message says why and what to do)."""


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


# --- recording ----------------------------------------------------------------------------


class Recorder:
    """Records topics of the graph that ``node`` sees into a bag (see the module doc).

    The bag is written by :class:`fish_msgs_py.split_bag.SplitWriter` in rosbag2's layout:
    one storage file ``NAME_0.mcap`` unsplit, and ``NAME_0.mcap``, ``NAME_1.mcap``, ...
    with ``--split-seconds``, each listed in ``metadata.yaml`` as it closes (on the split
    writer's thread: the split timer only hands the file over).

    Args:
        node: an rclpy node (its executor must spin for messages to arrive).
        path: the bag directory; must not exist.
        topics: topics to record (None: every topic but :data:`EXCLUDED`).
        storage: ``'mcap'`` or ``'sqlite3'``.
        split_seconds: > 0 to close a storage file of the bag every that many seconds.
        log: a function taking one line.
    """

    def __init__(
        self, node, path, topics=None, storage='mcap', split_seconds=0.0, log=print, exclude=()
    ):
        from fish_msgs_py.errors import FishMsgsError
        from fish_msgs_py.split_bag import SplitWriter

        self.path = Path(path)
        try:  # checks the storage and that the bag is new
            self.writer = SplitWriter(self.path, storage=storage)
        except (FishMsgsError, FileExistsError) as exc:
            raise BagError(str(exc)) from None
        self.node = node
        self.topics = None if topics is None else {self._absolute(t) for t in topics}
        self.exclude = {self._absolute(t) for t in exclude}
        self.split_seconds = float(split_seconds)
        self.log = log
        self.typestore = _typestore()
        self.subscribed = {}  # topic -> (msgtype, [rosbags Qos])
        self.counts = {}
        self.skipped = {}
        self.connections = {}  # topic -> the split writer's handle
        self.bytes = 0
        self.failed = None  # the OSError that stopped the recording (a full disk)
        self.failed_file = None
        self.writer.open()
        self.scan()
        self._scan_timer = node.create_timer(0.5, self.scan)
        self._split_timer = (
            node.create_timer(self.split_seconds, self._split) if self.split_seconds > 0 else None
        )

    @property
    def files_closed(self):
        """Storage files closed and listed in the bag's metadata.yaml."""
        return self.writer.files_closed

    @property
    def current_file(self):
        return self.writer.current_file

    def _absolute(self, topic):
        return topic if topic.startswith('/') else '/' + topic

    def _split(self):
        if self.failed:
            return
        name = self.writer.current_file.name
        try:
            closed = self.writer.split()
        except OSError as exc:
            self._fail(exc)
            return
        if closed:
            self.log(f'bag file {name} closing ({sum(self.counts.values())} messages so far)')

    def wanted(self, topic):
        if topic in self.exclude:
            return False
        if self.topics is not None:
            return topic in self.topics
        return topic not in EXCLUDED

    def scan(self):
        """Subscribe topics that appeared since the last scan."""
        from fish_msgs_py.qos import message_class, subscription_qos, to_bag_qos

        if self.failed:
            return
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscribed or topic in self.skipped or not self.wanted(topic):
                continue
            msgtype = types[0]
            try:
                cls = message_class(msgtype)
                self.typestore.types[msgtype]  # noqa: B018 - rosbags must know the type too
            except (ImportError, AttributeError, KeyError, ValueError) as exc:
                self.skipped[topic] = f'{msgtype}: {exc}'
                self.log(f'not recording {topic}: type {msgtype} unknown here ({exc})')
                continue
            offered = [i.qos_profile for i in self.node.get_publishers_info_by_topic(topic)]
            if not offered:
                continue  # only subscribers so far: wait for a publisher's QoS
            qos = [to_bag_qos(p) for p in offered]
            self.subscribed[topic] = (msgtype, qos)
            self.counts[topic] = 0
            self.connections[topic] = self.writer.add_connection(
                topic, msgtype, typestore=self.typestore, offered_qos_profiles=qos
            )
            self.node.create_subscription(
                cls, topic, self._callback(topic), subscription_qos(offered), raw=True
            )
            self.log(f'recording {topic} [{msgtype}]')

    def _callback(self, topic):
        def on_message(data):
            if self.failed:
                return
            try:
                self.writer.write(
                    self.connections[topic], self.node.get_clock().now().nanoseconds, data
                )
            except OSError as exc:
                self._fail(exc)
                return
            self.counts[topic] += 1
            self.bytes += len(data)

        return on_message

    def _fail(self, exc):
        """A write failed: stop recording. The file being written cannot be closed and is
        given up; metadata.yaml (rewritten atomically) still lists every file closed."""
        self.failed = exc
        self.failed_file = self.writer.error_file or self.writer.current_file
        self.writer.abort()
        self.log(f'recording stopped: writing {self.failed_file} failed: {exc.strerror or exc}')

    def close(self):
        if self.failed:
            return
        try:
            self.writer.close()
        except OSError as exc:
            self._fail(exc)


# --- playing ------------------------------------------------------------------------------


def open_reader(path):
    try:
        return bags.open_reader(path)
    except BagLayoutError as exc:
        raise BagError(str(exc)) from None


def bag_info(path):
    """A dict describing a bag: storage files, storage, duration, per topic type and count
    (``parts``: the bags read, more than 1 only for the old ``part_NNNN`` layout)."""
    reader = open_reader(path)
    try:
        topics = {}
        for c in reader.connections:
            t = topics.setdefault(c.topic, {'type': c.msgtype, 'count': 0, 'qos': []})
            t['count'] += c.msgcount
            ext = getattr(c, 'ext', None)
            for q in getattr(ext, 'offered_qos_profiles', None) or []:
                t['qos'].append(f'{q.reliability.name.lower()}/{q.durability.name.lower()}')
        start, end = reader.start_time, reader.end_time
        parts = bag_parts(path)
        files = storage_files(path)
        storages = sorted({p.suffix.lstrip('.') for p in files})
        size = sum(p.stat().st_size for p in files)
        return {
            'path': str(path),
            'parts': len(parts),
            'files': len(files),
            'storage': storages,
            'start_s': start * 1e-9,
            'end_s': end * 1e-9,
            'duration_s': max(end - start, 0) * 1e-9,
            'messages': sum(t['count'] for t in topics.values()),
            'size_bytes': size,
            'topics': topics,
        }
    finally:
        reader.close()


class Player:
    """Republishes a bag's recorded bytes with the recorded timing.

    Args:
        node: an rclpy node used for the publishers.
        path: a bag or a directory of parts.
        rate: playback speed factor (2.0 plays twice as fast).
        topics: topics to play (None: all).
        clock: publish /clock (rosgraph_msgs/Clock) at ``clock_rate`` Hz with the bag time.
    """

    def __init__(
        self, node, path, rate=1.0, topics=None, clock=False, clock_rate=100.0, log=print
    ):
        from fish_msgs_py.qos import from_bag_qos, message_class

        if not rate > 0:
            raise BagError(f'--rate must be > 0, received {rate}')
        self.node, self.path, self.rate, self.log = node, path, float(rate), log
        self.reader = open_reader(path)
        self.connections = [
            c for c in self.reader.connections if topics is None or c.topic in set(topics)
        ]
        if not self.connections:
            have = sorted({c.topic for c in self.reader.connections})
            raise BagError(
                f'{path}: none of the topics {topics} is in the bag; it has {", ".join(have)}'
            )
        self.publishers = {}
        for c in self.connections:
            if c.topic in self.publishers:
                continue
            ext = getattr(c, 'ext', None)
            qos = from_bag_qos(getattr(ext, 'offered_qos_profiles', None) or [])
            self.publishers[c.topic] = node.create_publisher(
                message_class(c.msgtype), c.topic, qos
            )
        self.clock_pub = None
        if clock:
            from fish_msgs_py import contract, qos

            self.clock_pub = qos.publisher(node, contract.TOPIC_CLOCK)
            self.clock_period = 1.0 / clock_rate
        self.published = 0

    def wait_for_subscribers(self, timeout, settle=0.3):
        """Wait until every topic has a subscriber (or ``timeout`` s); return the missing.

        ``settle`` s more once they have: discovery completes on the subscriber's side a
        little after the publisher's, and a sample sent before that can be missed.
        """
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            missing = [t for t, p in self.publishers.items() if p.get_subscription_count() == 0]
            if not missing:
                time.sleep(settle)
                return []
            time.sleep(0.02)
        return [t for t, p in self.publishers.items() if p.get_subscription_count() == 0]

    def play_once(self, stop=lambda: False):
        """Play the bag once; returns the number of messages published."""
        from rosgraph_msgs.msg import Clock

        from fish_msgs_py.convert import time_msg

        start_bag = stamp_ns = None
        start_wall = time.monotonic()
        next_clock = start_wall
        count = 0
        for conn, stamp_ns, raw in self.reader.messages(connections=self.connections):
            if stop():
                break
            if start_bag is None:
                start_bag = stamp_ns
            due = start_wall + (stamp_ns - start_bag) * 1e-9 / self.rate
            while True:
                now = time.monotonic()
                if self.clock_pub is not None and now >= next_clock:
                    # the bag's time now, never past the message still to come: a player
                    # the machine runs late holds its clock there rather than run ahead of
                    # its messages
                    bag_now = min(
                        start_bag * 1e-9 + (now - start_wall) * self.rate, stamp_ns * 1e-9
                    )
                    self.clock_pub.publish(Clock(clock=time_msg(bag_now)))
                    next_clock += self.clock_period
                wake = min(due, next_clock) if self.clock_pub is not None else due
                if now >= due:
                    break
                time.sleep(max(0.0, min(wake - now, 0.05)))
            self.publishers[conn.topic].publish(bytes(raw))
            count += 1
        if self.clock_pub is not None and stamp_ns is not None:
            # the end of the bag: its last message's time
            self.clock_pub.publish(Clock(clock=time_msg(stamp_ns * 1e-9)))
        self.published += count
        return count

    def close(self):
        self.reader.close()


# --- the command line ---------------------------------------------------------------------


def record_main(args):
    from fish_msgs_py.runner import command_node

    with command_node('fish_bag_recorder') as (node, stop):
        return _record(args, node, stop)


def _drain(node, recorder, quiet_s=0.2, limit_s=1.0):
    """On Ctrl-C, write what had already reached the recorder's queues: spin until nothing
    more came for ``quiet_s`` (at most ``limit_s``), so a stop loses no delivered message."""
    import rclpy

    deadline = time.monotonic() + limit_s
    seen, quiet_since = -1, time.monotonic()
    while rclpy.ok() and time.monotonic() < deadline and not recorder.failed:
        rclpy.spin_once(node, timeout_sec=0.02)
        total = sum(recorder.counts.values())
        if total != seen:
            seen, quiet_since = total, time.monotonic()
        elif time.monotonic() - quiet_since >= quiet_s:
            return


def _record(args, node, stop):
    import rclpy
    from rclpy.executors import ExternalShutdownException

    recorder = None
    try:
        recorder = Recorder(
            node,
            args.directory,
            topics=None if args.all else args.topics,
            storage=args.storage,
            split_seconds=args.split_seconds,
            exclude=args.exclude or (),
        )
        print(
            f'recording into {args.directory} ({args.storage}'
            + (f', files of {args.split_seconds:g} s' if args.split_seconds > 0 else '')
            + '); Ctrl-C stops and closes the bag',
            flush=True,
        )
        last = time.monotonic()
        while rclpy.ok() and not stop.is_set() and not recorder.failed:
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() - last >= 5.0:
                last = time.monotonic()
                print(
                    f'  {sum(recorder.counts.values())} messages, '
                    f'{recorder.bytes / 1e6:.1f} MB, {len(recorder.counts)} topics',
                    flush=True,
                )
        if stop.is_set() and not recorder.failed:
            _drain(node, recorder)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagError as exc:
        print(f'fish bag record: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:  # the first part could not even be created
        print(
            f'fish bag record: cannot write {args.directory}: {exc.strerror or exc}',
            file=sys.stderr,
        )
        return EXIT_WRITE_FAILED
    finally:
        if recorder is not None:
            recorder.close()
            total = sum(recorder.counts.values())
            print(
                f'bag closed: {args.directory}, {total} messages on {len(recorder.counts)} '
                f'topics, {recorder.bytes / 1e6:.1f} MB',
                flush=True,
            )
    if recorder is not None and recorder.failed:
        exc = recorder.failed
        print(
            f'fish bag record: recording stopped: {exc.strerror or exc} '
            f'({recorder.failed_file}); '
            + (
                f'the bag holds the {recorder.files_closed} complete files before it'
                if recorder.split_seconds > 0
                else 'the bag is incomplete (record with '
                '--split-seconds to keep the files before a failure)'
            ),
            file=sys.stderr,
            flush=True,
        )
        return EXIT_WRITE_FAILED
    return 0


def play_main(args):
    from fish_msgs_py.runner import command_node

    with command_node('fish_bag_player') as (node, stop):
        return _play(args, node, stop)


def _play(args, node, stop):
    import rclpy
    from rclpy.executors import ExternalShutdownException

    player = None
    try:
        player = Player(node, args.directory, rate=args.rate, topics=args.topics, clock=args.clock)
        missing = player.wait_for_subscribers(args.wait)
        if missing:
            print(f'no subscriber yet on {", ".join(missing)}: playing anyway', flush=True)
        while rclpy.ok() and not stop.is_set():
            n = player.play_once(stop=stop.is_set)
            print(f'played {n} messages from {args.directory}', flush=True)
            if not args.loop:
                break
        time.sleep(0.2)  # let the last messages leave before the node goes
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagError as exc:
        print(f'fish bag play: {exc}', file=sys.stderr)
        return 2
    finally:
        if player is not None:
            player.close()
    return 0


def info_main(args):
    try:
        info = bag_info(args.directory)
    except BagError as exc:
        print(f'fish bag info: {exc}', file=sys.stderr)
        return 2
    if args.json:
        import json

        print(json.dumps(info, indent=2))
        return 0
    print(
        f'bag:      {info["path"]} ({info["files"]} file{"s" if info["files"] != 1 else ""},'
        f' {", ".join(info["storage"]) or "?"}, {info["size_bytes"] / 1e6:.1f} MB)'
    )
    print(f'duration: {info["duration_s"]:.3f} s ({info["messages"]} messages)')
    width = max((len(t) for t in info['topics']), default=5)
    for topic, t in sorted(info['topics'].items()):
        qos = ', '.join(sorted(set(t['qos']))) or '-'
        print(f'  {topic:<{width}}  {t["count"]:>7}  {t["type"]}  ({qos})')
    return 0
