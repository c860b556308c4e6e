"""rosbag2's own split layout, written with rosbags (no rclpy).

rosbag2 splits a recording into one bag directory ``NAME/`` holding several storage files
``NAME_0.mcap``, ``NAME_1.mcap``, ... and one ``metadata.yaml`` (version 9) that lists them
(``relative_file_paths``, and ``files`` with each one's start, duration and message count),
so ``ros2 bag info/play NAME`` take the whole recording. rosbags writes one storage file per
bag, so :class:`SplitWriter` has a rosbags ``Writer`` write each file into a staging
directory ``NAME/.writing/NAME_i/`` (rosbags names the file after its directory), and when
the file closes moves it to ``NAME/NAME_i.mcap`` and rewrites ``NAME/metadata.yaml``
atomically (a temporary file, then ``os.replace``) with the closed file merged in.

A split costs the same at the first file and at the thousandth, and never holds up the
thread that writes the messages: :meth:`SplitWriter.split` only hands the full file to a
writer thread and takes the next one, which that thread opened ahead in
``NAME/.writing/.next/``; that thread closes the full file, moves it and lists it.
Each closed file's entry of ``metadata.yaml`` is computed and dumped once
(:class:`BagMetadata`); a rewrite dumps only the bag's totals and topics and joins the
files' cached text.

A process killed at any moment (SIGKILL) therefore leaves a bag that opens with every
file listed whose close had completed (:attr:`SplitWriter.files_closed`); only the files
still being written or closed are lost (they stay under ``.writing/``). rosbag2 itself
writes ``metadata.yaml`` only at the end and needs ``ros2 bag reindex`` after a crash.
Nothing is fsync'ed: the guarantee is against a killed process, not a lost power supply.
"""

import logging
import os
import queue
import shutil
import threading
from pathlib import Path

import yaml

from fish_msgs_py.errors import FishMsgsError

log = logging.getLogger(__name__)

#: The staging directory, inside the bag, of the storage file being written.
STAGING = '.writing'
#: Inside STAGING: the next file, opened ahead, until it is written (no reader looks there).
AHEAD = '.next'
METADATA = 'metadata.yaml'
VERSION = 9
#: rosbags' start of an empty bag (no message): the largest int64.
EMPTY_START = 2**63 - 1
#: rosbag2's order of the keys of a topic and of a file entry.
TOPIC_KEYS = (
    'name',
    'type',
    'serialization_format',
    'offered_qos_profiles',
    'type_description_hash',
)
FILE_KEYS = ('path', 'starting_time', 'duration', 'message_count')
#: rosbag2's order of the keys of an offered QoS profile (qos.cpp, convert<rclcpp::QoS>).
QOS_KEYS = (
    'history',
    'depth',
    'reliability',
    'durability',
    'deadline',
    'lifespan',
    'liveliness',
    'liveliness_lease_duration',
    'avoid_ros_namespace_conventions',
)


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
    return {
        k: (
            {'sec': profile[k]['sec'], 'nsec': profile[k]['nsec']}
            if isinstance(profile[k], dict) and set(profile[k]) == {'sec', 'nsec'}
            else profile[k]
        )
        for k in keys
    }


def _topic_metadata(topic):
    out = {k: topic[k] for k in TOPIC_KEYS if k in topic}
    out['offered_qos_profiles'] = qos_list(topic.get('offered_qos_profiles'))
    return out


def _topic_key(topic):
    return tuple(
        yaml.safe_dump(topic[k], sort_keys=True)
        if k == 'offered_qos_profiles'
        else topic.get(k, '')
        for k in TOPIC_KEYS
    )


def _dump(information):
    return yaml.safe_dump(
        {'rosbag2_bagfile_information': information}, sort_keys=False, default_flow_style=False
    )


def _item_text(key, item):
    """The YAML text of one item of the list ``key`` of ``metadata.yaml``, as
    ``yaml.safe_dump`` writes it inside the whole document (same indentation and line
    breaks), so that the document can be joined from the items' cached text."""
    text = _dump({key: [item]})
    head = f'rosbag2_bagfile_information:\n  {key}:\n'
    if not text.startswith(head):
        raise FishMsgsError(
            f'metadata.yaml: the {key} item {item!r} dumps as {text!r}, not '
            f'under {head!r}: PyYAML changed its layout; report it'
        )
    return text[len(head) :]


class BagMetadata:
    """rosbag2's version 9 metadata of a bag made of storage files, one file at a time.

    :meth:`add` merges one closed file's metadata: its entry of ``files`` and
    ``relative_file_paths`` is computed and dumped once, and its topics' counts added to
    the bag's. The work of :meth:`add` and of :meth:`text` therefore does not grow with the
    files already merged (but for joining their cached text).

    Args:
        storage: ``'mcap'`` or ``'sqlite3'`` (the ``storage_identifier`` of an empty bag).
    """

    def __init__(self, storage):
        self.storage = storage
        self.first = None
        self.files = []
        self.topics = {}
        self.start = EMPTY_START
        self.end = None
        self.message_count = 0
        self._paths_text = []
        self._files_text = []

    def add(self, meta):
        """Merge the ``rosbag2_bagfile_information`` of one closed storage file, as rosbags
        writes it for a one-file bag (its ``files`` names the file)."""
        if self.first is None:
            self.first = meta
        for f in meta['files']:
            entry = {k: f[k] for k in FILE_KEYS}
            self.files.append(entry)
            self.message_count += entry['message_count']
            if entry['message_count'] > 0:
                start = entry['starting_time']['nanoseconds_since_epoch']
                end = start + entry['duration']['nanoseconds']
                self.start = min(self.start, start)
                self.end = end if self.end is None else max(self.end, end)
            self._paths_text.append(_item_text('relative_file_paths', entry['path']))
            self._files_text.append(_item_text('files', entry))
        for entry in meta['topics_with_message_count']:
            topic = _topic_metadata(entry['topic_metadata'])
            key = _topic_key(topic)
            if key in self.topics:
                self.topics[key]['message_count'] += entry['message_count']
            else:
                self.topics[key] = {
                    'topic_metadata': topic,
                    'message_count': entry['message_count'],
                }

    def information(self, files=True):
        """The merged ``rosbag2_bagfile_information`` mapping, keys in rosbag2's order: the
        bag's start (earliest file start), duration (to the latest file end) and message
        count; per topic (name, type, format, QoS, hash) the summed count; every file in
        ``relative_file_paths`` and ``files`` (empty lists with ``files=False``).
        ``offered_qos_profiles`` is a YAML sequence, as rosbag2 writes it for version 9
        (see :func:`qos_list`)."""
        first = self.first or {}
        end = self.start if self.end is None else self.end
        return {
            'version': VERSION,
            'storage_identifier': first.get('storage_identifier', self.storage),
            'duration': {'nanoseconds': end - self.start},
            'starting_time': {'nanoseconds_since_epoch': self.start},
            'message_count': self.message_count,
            'topics_with_message_count': [
                {'topic_metadata': dict(t['topic_metadata']), 'message_count': t['message_count']}
                for t in self.topics.values()
            ],
            'compression_format': first.get('compression_format', ''),
            'compression_mode': first.get('compression_mode', ''),
            'relative_file_paths': [f['path'] for f in self.files] if files else [],
            'files': [dict(f) for f in self.files] if files else [],
            'custom_data': first.get('custom_data'),
            'ros_distro': first.get('ros_distro', 'rosbags'),
        }

    def text(self):
        """``metadata.yaml``'s text: what ``yaml.safe_dump`` writes for
        :meth:`information`, with the files' entries joined from their cached text."""
        text = _dump(self.information(files=False))
        if not self.files:
            return text
        for key, items in (('relative_file_paths', self._paths_text), ('files', self._files_text)):
            text = text.replace(f'\n  {key}: []\n', f'\n  {key}:\n' + ''.join(items), 1)
        return text


def merge_metadata(file_metadata, storage):
    """rosbag2's version 9 metadata of a bag made of storage files, merged from each file's.

    Args:
        file_metadata: the ``rosbag2_bagfile_information`` of each closed storage file, in
            order, as rosbags writes it for a one-file bag (its ``files`` names the file).
        storage: ``'mcap'`` or ``'sqlite3'`` (the ``storage_identifier`` of an empty bag).

    Returns:
        :meth:`BagMetadata.information` of those files.
    """
    merged = BagMetadata(storage)
    for meta in file_metadata:
        merged.add(meta)
    return merged.information()


def write_metadata(bag, information):
    """Write ``bag/metadata.yaml`` atomically: a reader sees the old file or the new one.

    Args:
        bag: the bag directory.
        information: the ``rosbag2_bagfile_information`` mapping, or the file's whole text
            (:meth:`BagMetadata.text`).
    """
    path = Path(bag) / METADATA
    tmp = path.with_name(METADATA + '.tmp')
    text = information if isinstance(information, str) else _dump(information)
    try:
        tmp.write_text(text, 'utf8')
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


class _Topic:
    """A topic of every file: its ``add_connection`` arguments, with the message definition
    and hash of its first connection (rosbags generates them from the typestore, which
    costs a millisecond or more a topic, at every file)."""

    __slots__ = ('topic', 'msgtype', 'kwargs')

    def __init__(self, topic, msgtype, kwargs, connection):
        self.topic, self.msgtype = topic, msgtype
        self.kwargs = {k: v for k, v in kwargs.items() if k not in ('msgdef', 'rihs01')}
        self.kwargs.update(msgdef=connection.msgdef.data, rihs01=connection.digest)


class SplitWriter:
    """Writes a rosbag2 bag in rosbag2's split layout, one rosbags ``Writer`` per file.

    Use like rosbags' ``Writer``: :meth:`open`, :meth:`add_connection` (a topic stays in
    every later file too), :meth:`write`; :meth:`split` hands the file being written to the
    writer thread and starts the next; :meth:`close` closes the last one and waits for the
    writer thread. ``metadata.yaml`` is written at :meth:`open` (no file yet) and, by the
    writer thread, after every file that closes. The writer thread also opens the next file
    ahead (MCAP; with its topics' connections), so that :meth:`split` only swaps it in. An
    error of the writer thread (a full disk) is raised by the next :meth:`write`,
    :meth:`split`, :meth:`flush` or :meth:`close`. Use from one thread.

    Args:
        path: the bag directory; must not exist.
        storage: ``'mcap'`` (Jazzy's default) or ``'sqlite3'``.
    """

    def __init__(self, path, storage='mcap'):
        if storage not in ('mcap', 'sqlite3'):
            raise FishMsgsError(f'storage must be one of mcap, sqlite3, received {storage!r}')
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(
                f'{self.path} exists already: rosbag2 bags are never '
                'overwritten; give a new directory'
            )
        self.storage = storage
        self.topics = []
        self.metadata = BagMetadata(storage)  # the closed files', written by the thread
        self.index = 0
        self.writer = None
        self.connections = []
        self.file_messages = 0
        self.error = None  # the writer thread's first exception
        self.error_file = None  # the final path of the file it failed on
        self._queue = queue.Queue()
        self._thread = None
        self._ready = threading.Condition()  # guards the next file opened ahead:
        self._spare = None  # (index, rosbags Writer, its connections) opened ahead
        self._preparing = None  # the index being opened ahead by the writer thread
        self._claimed = 0  # the highest index opened by the caller (never opened ahead)
        self._pending = 0  # files handed over, not listed yet
        self._listed = 0  # files listed in metadata.yaml (written by the writer thread only)

    @property
    def current_file(self):
        """The final path of the storage file being written (listed once it closes)."""
        return self.path / file_name(self.path, self.index, self.storage)

    @property
    def files_closed(self):
        """Storage files closed and listed in ``metadata.yaml`` (by the writer thread): counted
        once the metadata naming them is written, not when they join the entries in memory."""
        return self._listed

    @property
    def files_pending(self):
        """Storage files handed to the writer thread and not listed yet."""
        with self._ready:
            return self._pending

    def open(self):
        self.path.mkdir(parents=True)
        write_metadata(self.path, self.metadata.text())
        self._thread = threading.Thread(
            target=self._work, name=f'bag writer {self.path.name}', daemon=True
        )
        self._thread.start()
        self._open_file()
        self._prepare(self.index + 1)

    def _staging(self, index):
        return self.path / STAGING / Path(file_name(self.path, index, self.storage)).stem

    def _ahead(self, index):
        return self.path / STAGING / AHEAD / Path(file_name(self.path, index, self.storage)).stem

    def _new_writer(self, index, topics, ahead=False):
        """A rosbags ``Writer`` of file ``index``, open, with a connection per topic (in
        :data:`AHEAD` when ``ahead``)."""
        from rosbags.rosbag2 import StoragePlugin, Writer

        staging = self._ahead(index) if ahead else self._staging(index)
        staging.parent.mkdir(parents=True, exist_ok=True)
        plugin = StoragePlugin.MCAP if self.storage == 'mcap' else StoragePlugin.SQLITE3
        writer = Writer(staging, version=VERSION, storage_plugin=plugin)
        writer.open()
        return writer, [writer.add_connection(t.topic, t.msgtype, **t.kwargs) for t in topics]

    def _open_file(self):
        """Open file ``self.index``: the one opened ahead if there is one (its topics
        completed), else a new one here."""
        with self._ready:
            while self._preparing == self.index:  # being opened ahead: nearly there
                self._ready.wait()
            spare, self._spare = self._spare, None
            self._claimed = max(self._claimed, self.index)
        if spare is not None and spare[0] != self.index:
            _abort(spare[1], self._ahead(spare[0]))
            spare = None
        if spare is not None:
            try:  # where the file being written is, for the readers to name after a kill
                _move_writer(spare[1], self._staging(self.index))
            except OSError as exc:
                log.debug('taking %s: %s', self._ahead(self.index), exc)
                _abort(spare[1], self._ahead(self.index))
                spare = None
        if spare is None:
            self.writer, self.connections = self._new_writer(self.index, self.topics)
        else:
            _, self.writer, self.connections = spare
            self.connections += [
                self.writer.add_connection(t.topic, t.msgtype, **t.kwargs)
                for t in self.topics[len(self.connections) :]
            ]
        self.file_messages = 0

    def _prepare(self, index):
        """Have the writer thread open file ``index`` ahead (MCAP only: Python's sqlite3
        refuses a connection used from two threads)."""
        if self.storage == 'mcap':
            self._queue.put(('prepare', index, len(self.topics)))

    def _raise(self):
        if self.error is not None:
            raise self.error

    def add_connection(self, topic, msgtype, **kwargs):
        """Add a topic (arguments as rosbags' ``Writer.add_connection``); returns its handle
        for :meth:`write`, valid in every file."""
        connection = self.writer.add_connection(topic, msgtype, **kwargs)
        self.topics.append(_Topic(topic, msgtype, kwargs, connection))
        self.connections.append(connection)
        return len(self.topics) - 1

    def write(self, handle, timestamp, data):
        """Write one serialised message (``timestamp`` in ns) to the file being written."""
        if self.error is not None:
            raise self.error
        self.writer.write(self.connections[handle], timestamp, data)
        self.file_messages += 1

    def _hand_off(self):
        """The file being written to the writer thread, to close and list. An sqlite3 file
        is closed here first: Python's sqlite3 refuses a connection used from two threads
        (MCAP, the default, closes on the writer thread)."""
        writer, self.writer = self.writer, None
        if self.storage == 'sqlite3':
            try:
                writer.close()
            except BaseException:
                _abort(writer, self._staging(self.index))
                raise
        with self._ready:
            self._pending += 1
        self._queue.put(('list', writer, self.index))
        self.index += 1

    def _work(self):
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                if item[0] == 'prepare':
                    self._open_ahead(*item[1:])
                    continue
                _, writer, index = item
                if self.error is None:
                    try:
                        self._list(writer, index)
                    except BaseException as exc:  # noqa: BLE001 - raised on the caller's side
                        self.error_file = self.path / file_name(self.path, index, self.storage)
                        self.error = exc
                        _abort(writer, self._staging(index))
                else:  # an earlier file failed: the recording stops, its later files go
                    _abort(writer, self._staging(index))
                with self._ready:
                    self._pending -= 1
            finally:
                self._queue.task_done()

    def _open_ahead(self, index, topics):
        """Open file ``index`` with the first ``topics`` topics, for :meth:`_open_file`
        to take (on the writer thread; skipped when the caller opened it already)."""
        with self._ready:
            if self.error is not None or self._claimed >= index or self._spare is not None:
                return
            self._preparing = index
        spare = None
        try:
            writer, connections = self._new_writer(index, self.topics[:topics], ahead=True)
            spare = (index, writer, connections)
        except Exception as exc:  # noqa: BLE001 - the caller opens it and meets the error
            log.debug('opening %s ahead: %s', self._ahead(index), exc)
            shutil.rmtree(self._ahead(index), ignore_errors=True)
        finally:
            with self._ready:
                self._spare, self._preparing = spare, None
                self._ready.notify_all()

    def _list(self, writer, index):
        """Close a full file, move it into the bag and list it (on the writer thread)."""
        if self.storage != 'sqlite3':
            writer.close()
        staging = Path(writer.path)
        meta = yaml.safe_load((staging / METADATA).read_text())['rosbag2_bagfile_information']
        name = file_name(self.path, index, self.storage)
        os.replace(staging / meta['relative_file_paths'][0], self.path / name)
        meta['relative_file_paths'] = [name]
        for f in meta['files']:
            f['path'] = name
        self.metadata.add(meta)
        write_metadata(self.path, self.metadata.text())
        self._listed += 1  # only the writer thread counts; readers see a whole int
        shutil.rmtree(staging, ignore_errors=True)

    def flush(self):
        """Wait until every file handed to the writer thread is listed (or failed)."""
        if self._thread is not None:
            self._queue.join()
        self._raise()

    def _stop(self):
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None
        spare, self._spare = self._spare, None
        if spare is not None:  # opened ahead, never written
            _abort(spare[1], self._ahead(spare[0]))

    def split(self):
        """Hand the file being written to the writer thread (which closes and lists it) and
        open the next; returns at once. A file without a message is kept open instead
        (rosbag2 writes no empty file either). Returns whether a file was handed over."""
        self._raise()
        if self.file_messages == 0:
            return False
        self._hand_off()
        self._open_file()
        self._prepare(self.index + 1)
        return True

    def close(self):
        """Close the last file and list it (an empty last file is dropped when the bag has
        others, and listed when it is the only one, as an empty rosbag2 bag); wait for the
        writer thread to list every file."""
        if self.writer is None:
            self._stop()
            return
        if self.file_messages == 0 and self.index > 0:
            self.abort()
            self._raise()
            return
        self._hand_off()
        self.flush_and_stop()
        self._remove_staging()

    def flush_and_stop(self):
        """:meth:`flush`, then end the writer thread."""
        try:
            self.flush()
        finally:
            self._stop()

    def abort(self):
        """Give up the file being written (a write failed); the files handed over before
        are still closed and listed (unless the writer thread failed), then the writer
        thread ends."""
        writer, self.writer = self.writer, None
        if writer is not None:
            _abort(writer, self._staging(self.index))
        if self._thread is not None:
            self._queue.join()
            self._stop()
        self._remove_staging()

    def _remove_staging(self):
        for path in (self.path / STAGING / AHEAD, self.path / STAGING):
            try:
                path.rmdir()
            except OSError:
                pass


def _move_writer(writer, staging):
    """Move an open rosbags ``Writer``'s directory to ``staging`` (its open file goes along;
    rosbags keeps the paths it writes to at close in ``path`` and ``metapath``)."""
    old = Path(writer.path)
    os.replace(old, staging)
    writer.path, writer.metapath = staging, staging / METADATA
    storage_path = getattr(writer.storage, 'path', None)
    if storage_path is not None:
        writer.storage.path = staging / Path(storage_path).relative_to(old)


def _abort(writer, staging):
    try:
        writer.abort()
    except Exception as exc:  # noqa: BLE001 - a full disk: the file cannot close
        log.debug('aborting %s: %s', writer.path, exc)
    # also when its close failed half way: nothing of it is listed, and it takes space
    shutil.rmtree(staging, ignore_errors=True)
