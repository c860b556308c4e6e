"""Offline tracking of recorded frames: a rosbag2 bag (rosbags) or a video (OpenCV, optional).

Neither needs a ROS graph: bags are read with rosbags, which deserialises
``sensor_msgs/Image`` without rclpy.
"""

import contextlib

import numpy as np

from fish_msgs_py import contract
from fish_msgs_py.units import header_seconds, yaw_of
from fish_tracker.errors import TrackerError
from fish_tracker.image import decode
from fish_tracker.tracker import Tracker


@contextlib.contextmanager
def open_bag(path):
    """An open rosbags AnyReader; a missing or broken bag raises TrackerError."""
    from fish_msgs_py.bags import BagLayoutError, open_reader

    try:
        reader = open_reader(path)
    except BagLayoutError as exc:
        raise TrackerError(str(exc)) from None
    try:
        yield reader
    finally:
        reader.close()


def bag_messages(path, topics):
    """(topic, stamp s, message) of ``topics`` in a bag, in log-time order."""
    from rosbags.highlevel import AnyReaderError

    with open_bag(path) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        try:
            for conn, stamp_ns, raw in reader.messages(connections=conns):
                yield conn.topic, stamp_ns * 1e-9, reader.deserialize(raw, conn.msgtype)
        except AnyReaderError as exc:
            raise TrackerError(f'{path}: a message does not read ({exc})') from None


def bag_topics(path):
    """{topic: (type, count)} of a bag, the counts summed over every part of a split one."""
    out = {}
    with open_bag(path) as reader:
        for c in reader.connections:  # one connection per topic and part
            _, count = out.get(c.topic, (c.msgtype, 0))
            out[c.topic] = (c.msgtype, count + c.msgcount)
    return out


def track_bag(path, tracker=None, topic=contract.TOPIC_IMAGE, progress=None):
    """Track every image of ``topic`` in a bag; returns the list of TrackResults."""
    tracker = tracker or Tracker()
    topics = bag_topics(path)
    if topic not in topics:
        raise TrackerError(f'{path} has no {topic}; its topics: {", ".join(sorted(topics))}')
    total = topics[topic][1]
    results = []
    for i, (_, logged, msg) in enumerate(bag_messages(path, [topic])):
        stamp = header_seconds(msg) or logged
        try:
            pixels, kind = decode(msg.encoding, msg.height, msg.width, msg.step, msg.data)
        except TrackerError as exc:
            results.append(_lost(stamp, f'image refused: {exc}'))
            continue
        results.append(tracker.process(pixels, kind, stamp))
        if progress is not None:
            progress(i + 1, total)
    return results


def track_video(path, tracker=None, progress=None):
    """Track every frame of a video file (needs ``opencv-python-headless``)."""
    try:
        import cv2
    except ImportError:
        raise TrackerError('reading a video needs OpenCV: pip install opencv-python-headless '
                           '(or record the camera to a bag and track the bag)') from None
    tracker = tracker or Tracker()
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise TrackerError(f'{path}: OpenCV cannot open this video')
    fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    results, i = [], 0
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            results.append(tracker.process(np.ascontiguousarray(frame[:, :, ::-1]), 'colour',
                                           i / fps))
            i += 1
            if progress is not None:
                progress(i, total)
    finally:
        cap.release()
    return results


def _lost(stamp, reason):
    from fish_tracker.tracker import TrackResult

    return TrackResult(False, 'lost', reason, stamp=stamp)


def poses_from_bag(path, topic):
    """Arrays t, x, y, yaw of a PoseStamped or Odometry topic of a bag."""
    rows = []
    for _, logged, msg in bag_messages(path, [topic]):
        pose = msg.pose.pose if hasattr(msg.pose, 'pose') else msg.pose
        q = pose.orientation
        rows.append((header_seconds(msg) or logged, pose.position.x, pose.position.y,
                     yaw_of(q)))
    a = np.array(rows, dtype=float).reshape(-1, 4)
    return {'t': a[:, 0], 'x': a[:, 1], 'y': a[:, 2], 'yaw': a[:, 3]}


def gait_period_from_bag(path):
    """1 / frequency of the first latched gait in a bag, or None."""
    import yaml

    topic = f'{contract.NAMESPACE}/{contract.TOPIC_GAIT}'
    if topic not in bag_topics(path):
        return None
    for _, _, msg in bag_messages(path, [topic]):
        try:
            frequency = float(yaml.safe_load(msg.data)['frequency'])
        except (TypeError, KeyError, ValueError, yaml.YAMLError):
            continue
        if frequency > 0:
            return 1.0 / frequency
    return None
