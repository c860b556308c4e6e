"""rosbag2's own split layout, written with rosbags (no rclpy).

rosbag2 splits a recording into one bag directory ``NAME/`` holding several storage files
``NAME_0.mcap``, ``NAME_1.mcap``, ... and one ``metadata.yaml`` (version 9) that lists them
(``relative_file_paths``, and ``files`` with each one's start, duration and message count),
so ``ros2 bag info/play NAME`` take the whole recording. rosbags writes one storage file per
bag, so :class:`SplitWriter` has a rosbags ``Writer`` write each file into a staging
directory ``NAME/.writing/NAME_i/`` (rosbags names the file after its directory), and when
the file closes moves it to ``NAME/NAME_i.mcap`` and rewrites ``NAME/metadata.yaml``
atomically (a temporary file, then ``os.replace``) with every closed file merged in.

A process killed at any moment (SIGKILL) therefore leaves a bag that opens with every
closed file listed; only the file being written is lost (it stays under ``.writing/``).
rosbag2 itself writes ``metadata.yaml`` only at the end and needs ``ros2 bag reindex``
after a crash. Nothing is fsync'ed: the guarantee is against a killed process, not a lost
power supply.
"""

import logging
import os
import shutil
from pathlib import Path

import yaml

from fish_msgs_py.errors import FishMsgsError

log = logging.getLogger(__name__)

#: The staging directory, inside the bag, of the storage file being written.
STAGING = '.writing'
METADATA = 'metadata.yaml'
VERSION = 9
#: rosbags' start of an empty bag (no message): the largest int64.
EMPTY_START = 2**63 - 1
#: rosbag2's order of the keys of a topic and of a file entry.
TOPIC_KEYS = ('name', 'type', 'serialization_format', 'offered_qos_profiles',
              'type_description_hash')
FILE_KEYS = ('path', 'starting_time', 'duration', 'message_count')
#: rosbag2's order of the keys of an offered QoS profile (qos.cpp, convert<rclcpp::QoS>).
QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
            'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


def file_name(bag, index, storage):
    """``NAME_index.mcap`` (or ``.db3``): rosbag2's name of a split bag's storage file."""
    return f'{Path(bag).name}_{index}.{"mcap" if storage == "mcap" else "db3"}'


def qos_list(profiles):
    """``offered_qos_profiles`` as rosbag2 (version 9, Jazzy) writes it into
    ``metadata.yaml``: a YAML sequence of mappings (``history: keep_last``, ``depth``, ...;
    rosbag2_storage's ``convert<std::vector<rclcpp::QoS>>::encode``, whose ``decode`` refuses
    anything but a sequence). A string of them (version 8 and older, and an MCAP channel's
    metadata) is parsed into that list."""
    if isinstance(profiles, str):
        profiles = yaml.safe_load(profiles) if profiles.strip() else []
    return [_ordered(p) for p in profiles or []]


def _ordered(profile):
    keys = [k for k in QOS_KEYS if k in profile] + [k for k in profile if k not in QOS_KEYS]
    return {k: ({'sec': profile[k]['sec'], 'nsec': profile[k]['nsec']}
                if isinstance(profile[k], dict) and set(profile[k]) == {'sec', 'nsec'}
                else profile[k]) for k in keys}


def _topic_metadata(topic):
    out = {k: topic[k] for k in TOPIC_KEYS if k in topic}
    out['offered_qos_profiles'] = qos_list(topic.get('offered_qos_profiles'))
    return out


def _topic_key(topic):
    return tuple(yaml.safe_dump(topic[k], sort_keys=True) if k == 'offered_qos_profiles'
                 else topic.get(k, '') for k in TOPIC_KEYS)


def merge_metadata(file_metadata, storage):
    """rosbag2's version 9 metadata of a bag made of storage files, merged from each file's.

    Args:
        file_metadata: the ``rosbag2_bagfile_information`` of each closed storage file, in
            order, as rosbags writes it for a one-file bag (its ``files`` names the file).
        storage: ``'mcap'`` or ``'sqlite3'`` (the ``storage_identifier`` of an empty bag).

    Returns:
        The merged ``rosbag2_bagfile_information`` mapping, keys in rosbag2's order: the
        bag's start (earliest file start), duration (to the latest file end) and message
        count; per topic (name, type, format, QoS, hash) the summed count; every file in
        ``relative_file_paths`` and ``files``. ``offered_qos_profiles`` is a YAML
        sequence, as rosbag2 writes it for version 9 (see :func:`qos_list`).
    """
    files, topics = [], {}
    for meta in file_metadata:
        files.extend({k: f[k] for k in FILE_KEYS} for f in meta['files'])
        for entry in meta['topics_with_message_count']:
            topic = _topic_metadata(entry['topic_metadata'])
            key = _topic_key(topic)
            if key in topics:
                topics[key]['message_count'] += entry['message_count']
            else:
                topics[key] = {'topic_metadata': topic, 'message_count': entry['message_count']}
    spans = [(f['starting_time']['nanoseconds_since_epoch'],
              f['starting_time']['nanoseconds_since_epoch'] + f['duration']['nanoseconds'])
             for f in files if f['message_count'] > 0]
    start = min((s for s, _ in spans), default=EMPTY_START)
    duration = max((e for _, e in spans), default=start) - start
    first = file_metadata[0] if file_metadata else {}
    return {
        'version': VERSION,
        'storage_identifier': first.get('storage_identifier', storage),
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f['message_count'] for f in files),
        'topics_with_message_count': list(topics.values()),
        'compression_format': first.get('compression_format', ''),
        'compression_mode': first.get('compression_mode', ''),
        'relative_file_paths': [f['path'] for f in files],
        'files': files,
        'custom_data': first.get('custom_data'),
        'ros_distro': first.get('ros_distro', 'rosbags'),
    }


def write_metadata(bag, information):
    """Write ``bag/metadata.yaml`` atomically: a reader sees the old file or the new one."""
    path = Path(bag) / METADATA
    tmp = path.with_name(METADATA + '.tmp')
    try:
        tmp.write_text(yaml.safe_dump({'rosbag2_bagfile_information': information},
                                      sort_keys=False, default_flow_style=False), 'utf8')
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


class _Topic:
    __slots__ = ('topic', 'msgtype', 'kwargs')

    def __init__(self, topic, msgtype, kwargs):
        self.topic, self.msgtype, self.kwargs = topic, msgtype, kwargs


class SplitWriter:
    """Writes a rosbag2 bag in rosbag2's split layout, one rosbags ``Writer`` per file.

    Use like rosbags' ``Writer``: :meth:`open`, :meth:`add_connection` (a topic stays in
    every later file too), :meth:`write`; :meth:`split` closes the file being written and
    starts the next; :meth:`close` closes the last one. ``metadata.yaml`` is written at
    :meth:`open` (no file yet) and after every file that closes.

    Args:
        path: the bag directory; must not exist.
        storage: ``'mcap'`` (Jazzy's default) or ``'sqlite3'``.
    """

    def __init__(self, path, storage='mcap'):
        if storage not in ('mcap', 'sqlite3'):
            raise FishMsgsError(f'storage must be mcap or sqlite3, received {storage!r}')
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f'{self.path} exists already: rosbag2 bags are never '
                                  'overwritten; give a new directory')
        self.storage = storage
        self.topics = []
        self.closed = []  # each closed file's rosbags metadata (rosbag2_bagfile_information)
        self.index = 0
        self.writer = None
        self.connections = []
        self.file_messages = 0

    @property
    def current_file(self):
        """The final path of the storage file being written (listed once it closes)."""
        return self.path / file_name(self.path, self.index, self.storage)

    @property
    def files_closed(self):
        return len(self.closed)

    def open(self):
        self.path.mkdir(parents=True)
        write_metadata(self.path, merge_metadata([], self.storage))
        self._open_file()

    def _staging(self, index):
        return self.path / STAGING / Path(file_name(self.path, index, self.storage)).stem

    def _open_file(self):
        from rosbags.rosbag2 import StoragePlugin, Writer

        staging = self._staging(self.index)
        staging.parent.mkdir(exist_ok=True)
        plugin = StoragePlugin.MCAP if self.storage == 'mcap' else StoragePlugin.SQLITE3
        writer = Writer(staging, version=VERSION, storage_plugin=plugin)
        writer.open()
        self.writer = writer
        self.connections = [writer.add_connection(t.topic, t.msgtype, **t.kwargs)
                            for t in self.topics]
        self.file_messages = 0

    def add_connection(self, topic, msgtype, **kwargs):
        """Add a topic (arguments as rosbags' ``Writer.add_connection``); returns its handle
        for :meth:`write`, valid in every file."""
        connection = self.writer.add_connection(topic, msgtype, **kwargs)
        self.topics.append(_Topic(topic, msgtype, kwargs))
        self.connections.append(connection)
        return len(self.topics) - 1

    def write(self, handle, timestamp, data):
        """Write one serialised message (``timestamp`` in ns) to the file being written."""
        self.writer.write(self.connections[handle], timestamp, data)
        self.file_messages += 1

    def _close_file(self):
        writer, self.writer = self.writer, None
        writer.close()
        staging = Path(writer.path)
        meta = yaml.safe_load((staging / METADATA).read_text())['rosbag2_bagfile_information']
        name = file_name(self.path, self.index, self.storage)
        os.replace(staging / meta['relative_file_paths'][0], self.path / name)
        meta['relative_file_paths'] = [name]
        for f in meta['files']:
            f['path'] = name
        self.closed.append(meta)
        write_metadata(self.path, merge_metadata(self.closed, self.storage))
        shutil.rmtree(staging, ignore_errors=True)
        self.index += 1

    def split(self):
        """Close the file being written (listing it) and open the next. A file without a
        message is kept open instead (rosbag2 writes no empty file either). Returns whether
        a file closed."""
        if self.file_messages == 0:
            return False
        self._close_file()
        self._open_file()
        return True

    def close(self):
        """Close the last file and list it (an empty last file is dropped when the bag has
        others, and listed when it is the only one, as an empty rosbag2 bag)."""
        if self.writer is None:
            return
        if self.file_messages == 0 and self.closed:
            self.abort()
            return
        self._close_file()
        self._remove_staging()

    def abort(self):
        """Give up the file being written (a write failed): the closed files stay listed."""
        writer, self.writer = self.writer, None
        if writer is not None:
            try:
                writer.abort()
            except Exception as exc:  # noqa: BLE001 - a full disk: the file cannot close
                log.debug('aborting %s: %s', writer.path, exc)
        # also when its close failed half way: nothing of it is listed, and it takes space
        shutil.rmtree(self._staging(self.index), ignore_errors=True)
        self._remove_staging()

    def _remove_staging(self):
        try:
            (self.path / STAGING).rmdir()
        except OSError:
            pass
