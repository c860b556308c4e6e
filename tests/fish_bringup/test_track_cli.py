"""`fish track` and `fish analyze` on bags written here with rosbags, and on CSVs."""

import csv
import json
import math

import numpy as np
import pytest

from fish_bringup.cli import main
from fish_dynamics_sim.camera import CameraConfig, VirtualCamera

pytest.importorskip('rosbags', reason='bags are written and read with rosbags (the [ros] extra)')
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)
R, OMEGA, RATE = 0.5, 0.4, 15.0  # a circle of 0.5 m at 0.4 rad/s, 15 frames a second


def truth(t):
    """Head pose on a CCW circle about the tank centre."""
    phase = OMEGA * t
    return 1.5 + R * math.cos(phase), 1.0 + R * math.sin(phase), phase + math.pi / 2


def stamp(t):
    return TS.types['builtin_interfaces/msg/Time'](
        sec=int(t), nanosec=int(round((t - int(t)) * 1e9))
    )


def header(t, frame):
    return TS.types['std_msgs/msg/Header'](stamp=stamp(t), frame_id=frame)


def write_bag(path, duration=6.0, storage=StoragePlugin.MCAP, frequency=1.0):
    T = TS.types
    cam = VirtualCamera(CameraConfig(width=640, height=480))
    with Writer(path, version=9, storage_plugin=storage) as w:
        img = w.add_connection('/camera/image_raw', 'sensor_msgs/msg/Image', typestore=TS)
        odom = w.add_connection('/fish/odom', 'nav_msgs/msg/Odometry', typestore=TS)
        gait = w.add_connection('/fish/gait', 'std_msgs/msg/String', typestore=TS)
        w.write(
            gait,
            0,
            TS.serialize_cdr(
                T['std_msgs/msg/String'](data=f'{{frequency: {frequency}, B: 0.0}}'),
                'std_msgs/msg/String',
            ),
        )
        for i in range(int(duration * RATE)):
            t = i / RATE
            x, y, yaw = truth(t)
            frame = cam.render(x, y, yaw)
            msg = T['sensor_msgs/msg/Image'](
                header=header(t, 'camera'),
                height=480,
                width=640,
                encoding='rgb8',
                is_bigendian=0,
                step=640 * 3,
                data=np.frombuffer(frame.tobytes(), np.uint8),
            )
            w.write(img, int(t * 1e9) + 1, TS.serialize_cdr(msg, 'sensor_msgs/msg/Image'))
            pose = T['geometry_msgs/msg/Pose'](
                position=T['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
                orientation=T['geometry_msgs/msg/Quaternion'](
                    x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
                ),
            )
            o = T['nav_msgs/msg/Odometry'](
                header=header(t, 'tank'),
                child_frame_id='fish_head',
                pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
                twist=T['geometry_msgs/msg/TwistWithCovariance'](
                    twist=T['geometry_msgs/msg/Twist'](
                        linear=T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
                        angular=T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
                    ),
                    covariance=np.zeros(36),
                ),
            )
            w.write(odom, int(t * 1e9) + 2, TS.serialize_cdr(o, 'nav_msgs/msg/Odometry'))
    return path


@pytest.mark.parametrize('storage', [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_fish_track_reads_a_bag_and_writes_the_track(tmp_path, capsys, storage):
    bag = write_bag(tmp_path / 'run', storage=storage)
    out = tmp_path / 'track.csv'
    assert main(['track', str(bag), '--output', str(out)]) == 0
    assert 'markers found in 90 (100.0 %)' in capsys.readouterr().out
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 90
    for r in rows:
        x, y, yaw = truth(float(r['t']))
        assert math.hypot(float(r['x']) - x, float(r['y']) - y) <= 0.005


def test_fish_analyze_a_bag_gives_the_circle(tmp_path, capsys):
    bag = write_bag(tmp_path / 'run', duration=8.0)
    out = tmp_path / 'analysis'
    assert main(['analyze', str(bag), '--output', str(out), '--json']) == 0
    overall = json.loads(capsys.readouterr().out)
    assert overall['mean_yaw_rate_deg_s'] == pytest.approx(math.degrees(OMEGA), rel=0.01)
    assert overall['turning_radius_m'] == pytest.approx(R, rel=0.01)
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['period_s'] == 1.0 and len(analysis['cycles']) == 7
    assert (out / 'track.png').stat().st_size > 10_000


def test_fish_analyze_takes_the_gait_period_from_the_bag_and_a_csv_too(tmp_path, capsys):
    bag = write_bag(tmp_path / 'run', duration=8.0, frequency=0.5)
    assert main(['analyze', str(bag), '--output', str(tmp_path / 'a')]) == 0
    text = capsys.readouterr().out
    assert 'period 2 s, 3 cycles' in text and 'radius' in text
    csv_path = tmp_path / 'track.csv'
    assert main(['track', str(bag), '--output', str(csv_path)]) == 0
    assert (
        main(
            ['analyze', str(csv_path), '--period', '2', '--output', str(tmp_path / 'b'), '--json']
        )
        == 0
    )
    overall = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert overall['turning_radius_m'] == pytest.approx(R, rel=0.01)


def test_missing_or_corrupt_bags_and_videos_without_opencv_fail_clearly(tmp_path, capsys):
    assert main(['track', str(tmp_path / 'nope'), '--output', str(tmp_path / 'x.csv')]) == 2
    assert 'nope: no such bag or video' in capsys.readouterr().err
    broken = tmp_path / 'broken'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: [1, 2\n')
    assert main(['analyze', str(broken), '--output', str(tmp_path / 'a')]) == 2
    assert 'not a readable rosbag2 bag' in capsys.readouterr().err
    try:
        import cv2  # noqa: F401
    except ImportError:
        video = tmp_path / 'run.mp4'
        video.write_bytes(b'\x00' * 100)
        assert main(['track', str(video), '--output', str(tmp_path / 'v.csv')]) == 2
        assert 'pip install opencv-python-headless' in capsys.readouterr().err


def test_fish_track_reads_a_video_when_opencv_is_installed(tmp_path, capsys):
    cv2 = pytest.importorskip('cv2', reason='video input needs opencv-python-headless')
    cam = VirtualCamera(CameraConfig(width=640, height=480))
    path = tmp_path / 'run.avi'
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), RATE, (640, 480))
    for i in range(30):
        writer.write(cam.render(*truth(i / RATE))[:, :, ::-1].copy())
    writer.release()
    out = tmp_path / 'video.csv'
    assert main(['track', str(path), '--output', str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 30 and all(r['found'] == '1' for r in rows)
    for r in rows:  # JPEG-compressed: looser than the raw frames
        x, y, _ = truth(float(r['t']))
        assert math.hypot(float(r['x']) - x, float(r['y']) - y) <= 0.010


def write_pose_part(path, topics, t0=0.0):
    """One bag part holding {topic: n} PoseStamped messages (1 s apart)."""
    T = TS.types
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        for topic, n in topics.items():
            conn = w.add_connection(topic, 'geometry_msgs/msg/PoseStamped', typestore=TS)
            for i in range(n):
                t = t0 + i
                msg = T['geometry_msgs/msg/PoseStamped'](
                    header=header(t, 'tank'),
                    pose=T['geometry_msgs/msg/Pose'](
                        position=T['geometry_msgs/msg/Point'](x=t, y=1.0, z=0.0),
                        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
                    ),
                )
                w.write(conn, int(t * 1e9), TS.serialize_cdr(msg, 'geometry_msgs/msg/PoseStamped'))


def test_topic_counts_of_a_split_bag_are_summed_over_every_part(tmp_path):
    from fish_bringup.replay import recorded_path
    from fish_msgs_py.bags import part_path
    from fish_tracker.offline import bag_topics

    root = tmp_path / 'split'
    root.mkdir()
    write_pose_part(part_path(root, 0), {'/fish/head_pose': 10, '/fish/odom': 10})
    # the last part, as the recorder writes it: every topic's connection, no head pose in it
    write_pose_part(part_path(root, 1), {'/fish/head_pose': 0, '/fish/odom': 10}, t0=10.0)
    topics = bag_topics(root)
    assert topics['/fish/head_pose'][1] == 10 and topics['/fish/odom'][1] == 20
    topic, _ = recorded_path(root)
    assert topic == '/fish/head_pose'  # not odom or nothing because the last part lacks it
