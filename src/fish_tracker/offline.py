"""Offline tracking of recorded frames: a rosbag2 bag (rosbags) or a video (OpenCV, optional).

Neither needs a ROS graph: bags are read with rosbags, which deserialises
``sensor_msgs/Image`` without rclpy.
"""

import numpy as np

from fish_msgs_py import bags, contract
from fish_msgs_py.units import header_seconds
from fish_tracker.errors import TrackerError
from fish_tracker.image import decode
from fish_tracker.tracker import Tracker


def bag_messages(path, topics):
    """(topic, stamp s, message) of ``topics`` in a bag (:func:`fish_msgs_py.bags.messages`),
    a bag that does not read raising TrackerError."""
    try:
        yield from bags.messages(path, topics)
    except bags.BagLayoutError as exc:
        raise TrackerError(str(exc)) from None


def bag_topics(path):
    """{topic: (type, count)} of a bag (:func:`fish_msgs_py.bags.topics`), or TrackerError."""
    try:
        return bags.topics(path)
    except bags.BagLayoutError as exc:
        raise TrackerError(str(exc)) from None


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
        raise TrackerError(
            'reading a video needs OpenCV: pip install opencv-python-headless '
            '(or record the camera to a bag and track the bag)'
        ) from None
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
            results.append(
                tracker.process(np.ascontiguousarray(frame[:, :, ::-1]), 'colour', i / fps)
            )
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
    """Arrays t, x, y, yaw of a PoseStamped or Odometry topic of a bag
    (:func:`fish_msgs_py.bags.poses`), or TrackerError."""
    try:
        return bags.poses(path, topic)
    except bags.BagLayoutError as exc:
        raise TrackerError(str(exc)) from None


def bag_gaits(path):
    """[(log time s, mapping)] of a bag's /fish/gait messages with a frequency > 0, in order
    (none when the bag has no such topic; a message that is not such a mapping is passed
    over)."""
    import yaml

    topic = f'{contract.NAMESPACE}/{contract.TOPIC_GAIT}'
    if topic not in bag_topics(path):
        return []
    out = []
    for _, logged, msg in bag_messages(path, [topic]):
        try:
            data = yaml.safe_load(msg.data)
            if isinstance(data, dict) and float(data.get('frequency', 0) or 0) > 0:
                out.append((logged, data))
        except (TypeError, ValueError, yaml.YAMLError):
            continue
    return out


def gait_period_from_bag(path):
    """1 / frequency of the first latched gait in a bag, or None."""
    gaits = bag_gaits(path)
    return 1.0 / float(gaits[0][1]['frequency']) if gaits else None
