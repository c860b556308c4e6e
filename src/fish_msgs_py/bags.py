"""Reading the suite's bags: where they live on disk, opening them, their messages (no rclpy).

A recording is one rosbag2 bag: a directory with ``metadata.yaml`` (version 9, written by
rosbags) and one storage file, or, split, rosbag2's own split layout: several storage files
``NAME_0.mcap``, ``NAME_1.mcap``, ... listed in one ``metadata.yaml`` that is rewritten as
each file closes (:mod:`fish_msgs_py.split_bag`), so that a hard kill loses at most the file
being written. Recordings of the suite before that are a directory of complete bags
``part_0000``, ``part_0001``, ...; they still read. Every reader of the suite (``fish bag``,
``fish track``, ``fish analyze``, ``fish simulate --from-bag``, the demo) takes any of these,
and opens them here: no other module of the suite opens a bag to read it (writing one is
:mod:`fish_msgs_py.split_bag`'s; recording and playing, ``fish_bringup.bag_record_play``'s).
"""

import contextlib
import logging
from pathlib import Path, PurePath

from fish_msgs_py.errors import FishMsgsError
from fish_msgs_py.split_bag import METADATA, STAGING

log = logging.getLogger(__name__)

PART_PREFIX = 'part_'
STORAGE_SUFFIXES = ('.mcap', '.db3')
_warned = set()


class BagLayoutError(FishMsgsError):
    """A path that is neither a bag nor a directory of bag parts, or one rosbags cannot read."""


def part_path(root, index):
    """The directory of part ``index`` of a recording in the old split layout at ``root``."""
    return Path(root) / f'{PART_PREFIX}{index:04d}'


def _listed(bag):
    """The storage files ``bag/metadata.yaml`` lists, or None when it does not read (rosbags
    then says why)."""
    import yaml

    # libyaml's loader when PyYAML has it: the pure-Python one takes 0.7 s on the
    # metadata.yaml of a 360-file bag
    loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
    try:
        info = yaml.load((bag / METADATA).read_text(), Loader=loader)[
            'rosbag2_bagfile_information'
        ]
        return [bag / PurePath(str(p)).name for p in info['relative_file_paths'] or []]
    except (OSError, yaml.YAMLError, TypeError, KeyError):
        return None


def _warn_once(key, message):
    if key not in _warned:
        _warned.add(key)
        log.warning(message)


def _check_files(bag):
    """The storage files of one bag directory that exist, warning about the rest."""
    listed = _listed(bag)
    if listed is None:
        return None
    missing = [p for p in listed if not p.exists()]
    if missing:
        _warn_once(
            (str(bag.resolve()), 'missing', tuple(missing)),
            f'{bag}: {METADATA} lists {", ".join(p.name for p in missing)} but '
            f'{"it is" if len(missing) == 1 else "they are"} not there: reading the '
            f'{len(listed) - len(missing)} files that are',
        )
    unlisted = sorted(p for p in bag.iterdir() if p.suffix in STORAGE_SUFFIXES and p not in listed)
    if unlisted:
        _warn_once(
            (str(bag.resolve()), 'unlisted', tuple(unlisted)),
            f'{bag}: {", ".join(p.name for p in unlisted)} not listed in {METADATA} '
            '(closed as the recorder was killed?): not read',
        )
    writing = sorted(p for p in (bag / STAGING).glob('*/*') if p.suffix in STORAGE_SUFFIXES)
    if writing:
        _warn_once(
            (str(bag.resolve()), 'writing', tuple(writing)),
            f'{bag}: {", ".join(p.name for p in writing)} was being written when the '
            'recorder stopped and is not part of the bag',
        )
    return [p for p in listed if p.exists()], bool(missing)


def bag_parts(path):
    """What rosbags' ``AnyReader`` opens for a recording, in order.

    ``[path]`` for a bag (one storage file or rosbag2's split layout); when its
    ``metadata.yaml`` lists files that are not there, a warning naming them and the storage
    files that are (rosbags would refuse the whole bag); the bags ``part_NNNN`` of the old
    split layout.

    Raises:
        BagLayoutError: nothing at ``path``, no ``metadata.yaml`` in it or its parts (a part
            still being written, or lost to a hard kill, has none and is skipped), or none of
            the files its metadata lists.
    """
    path = Path(path)
    if not path.exists():
        raise BagLayoutError(f'{path}: no such bag')
    if path.is_file():
        return [path]  # a bare .mcap or .db3
    if (path / METADATA).exists():
        checked = _check_files(path)
        if checked is None or not checked[1]:
            return [path]
        present = checked[0]
        if not present:
            raise BagLayoutError(
                f'{path}: none of the storage files its {METADATA} lists is there'
            )
        return present
    parts = sorted(p for p in path.glob(f'{PART_PREFIX}*') if (p / METADATA).exists())
    if not parts:
        raise BagLayoutError(
            f'{path}: not a bag (no metadata.yaml) and holds no complete parts '
            f'({PART_PREFIX}NNNN/metadata.yaml); was the recorder killed before the first '
            'part closed?'
        )
    return parts


def storage_files(path):
    """The storage files (``.mcap``, ``.db3``) of a recording that are read, in order: one
    per closed file of a split bag, the files of every part of the old layout.

    Raises:
        BagLayoutError: as :func:`bag_parts`.
    """
    out = []
    for item in bag_parts(path):
        if item.is_file():
            out.append(item)
            continue
        checked = _check_files(item)
        if checked is None:  # metadata rosbags will refuse: whatever storage is there
            out.extend(sorted(p for p in item.iterdir() if p.suffix in STORAGE_SUFFIXES))
        else:
            out.extend(checked[0])
    return out


def _parse_each_qos_once():
    """Have rosbags parse each distinct QoS text of MCAP channels once per process.

    rosbags' MCAP reader parses the ``offered_qos_profiles`` YAML of every channel of every
    storage file with ruamel (pure Python, over a millisecond each): a 360-file bag of 12
    topics spent 6 s of its 7 s open there, on the same few texts. The parsed ``Qos`` are
    named tuples; each caller still gets a list of its own.
    """
    from functools import lru_cache

    from rosbags.rosbag2 import storage_mcap

    parse = getattr(storage_mcap, 'parse_qos', None)
    if parse is None or getattr(parse, 'fish_parses_once', False):
        return

    @lru_cache(maxsize=256)
    def parsed(text):
        return tuple(parse(text))

    def parse_qos(dcts):
        return list(parsed(dcts)) if isinstance(dcts, str) else parse(dcts)

    parse_qos.fish_parses_once = True
    storage_mcap.parse_qos = parse_qos


def open_reader(path):
    """An open rosbags ``AnyReader`` over a recording (close it when done).

    Raises:
        BagLayoutError: nothing readable at ``path`` (the message says why).
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    _parse_each_qos_once()
    parts = bag_parts(path)
    try:
        reader = AnyReader(parts, default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except AnyReaderError as exc:
        raise BagLayoutError(f'{path}: not a readable rosbag2 bag ({exc})') from None
    return reader


@contextlib.contextmanager
def opened(path):
    """:func:`open_reader` as a context: the reader is closed on leaving it."""
    reader = open_reader(path)
    try:
        yield reader
    finally:
        reader.close()


def messages(path, topics):
    """(topic, log time s, message) of ``topics`` in a bag, in log-time order, deserialised
    by rosbags (no rclpy).

    Raises:
        BagLayoutError: nothing readable at ``path``, or a message that does not read.
    """
    from rosbags.highlevel import AnyReaderError

    with opened(path) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        try:
            for conn, stamp_ns, raw in reader.messages(connections=conns):
                yield conn.topic, stamp_ns * 1e-9, reader.deserialize(raw, conn.msgtype)
        except AnyReaderError as exc:
            raise BagLayoutError(f'{path}: a message does not read ({exc})') from None


def topics(path):
    """{topic: (type, count)} of a bag, the counts summed over every part of a split one."""
    out = {}
    with opened(path) as reader:
        for c in reader.connections:  # one connection per topic and part
            _, count = out.get(c.topic, (c.msgtype, 0))
            out[c.topic] = (c.msgtype, count + c.msgcount)
    return out


def poses(path, topic):
    """Arrays t, x, y, yaw (s, m, m, rad) of a PoseStamped or Odometry topic of a bag; t is
    the header's stamp, or the log time where the stamp is zero."""
    import numpy as np

    from fish_msgs_py.units import header_seconds, yaw_of

    rows = []
    for _, logged, msg in messages(path, [topic]):
        pose = msg.pose.pose if hasattr(msg.pose, 'pose') else msg.pose
        rows.append(
            (
                header_seconds(msg) or logged,
                pose.position.x,
                pose.position.y,
                yaw_of(pose.orientation),
            )
        )
    a = np.array(rows, dtype=float).reshape(-1, 4)
    return {'t': a[:, 0], 'x': a[:, 1], 'y': a[:, 2], 'yaw': a[:, 3]}
