"""Where the suite's bags live on disk, and QoS as rosbag2 records it (no rclpy).

A recording is one rosbag2 bag (a directory with ``metadata.yaml``, version 9, written by
rosbags), or, when it is split, a directory of complete bags ``part_0000``, ``part_0001``,
... so that a hard kill loses at most the part being written. Every reader of the suite
(``fish bag``, ``fish track``, ``fish analyze``, ``fish simulate --from-bag``) takes either.
"""

from pathlib import Path

PART_PREFIX = 'part_'


class BagLayoutError(ValueError):
    """A path that is neither a bag nor a directory of bag parts, or one rosbags cannot read."""


def part_path(root, index):
    """The directory of split part ``index`` of a recording at ``root``."""
    return Path(root) / f'{PART_PREFIX}{index:04d}'


def bag_parts(path):
    """The bag directories of a recording, in order: [path] or its parts.

    Raises:
        BagLayoutError: nothing at ``path``, or no ``metadata.yaml`` in it or its parts (a
            part still being written, or lost to a hard kill, has none and is skipped).
    """
    path = Path(path)
    if not path.exists():
        raise BagLayoutError(f'{path}: no such bag')
    if path.is_file():
        return [path]  # a bare .mcap or .db3
    if (path / 'metadata.yaml').exists():
        return [path]
    parts = sorted(p for p in path.glob(f'{PART_PREFIX}*') if (p / 'metadata.yaml').exists())
    if not parts:
        raise BagLayoutError(
            f'{path}: not a bag (no metadata.yaml) and holds no complete parts '
            f'({PART_PREFIX}NNNN/metadata.yaml); was the recorder killed before the first '
            'part closed?')
    return parts


def qos_dict(reliability, durability, history, depth):
    """A QoS as plain names (``'reliable'``, ``'transient_local'``, ``'keep_last'``, depth)."""
    return {'reliability': str(reliability).lower(), 'durability': str(durability).lower(),
            'history': str(history).lower(), 'depth': int(depth)}


def open_reader(path):
    """An open rosbags ``AnyReader`` over a recording's parts (close it when done).

    Raises:
        BagLayoutError: nothing readable at ``path`` (the message says why).
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    parts = bag_parts(path)
    try:
        reader = AnyReader(parts, default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except AnyReaderError as exc:
        raise BagLayoutError(f'{path}: not a readable rosbag2 bag ({exc})') from None
    return reader
