"""The tracker in its own process: following the sim's virtual camera, and bad images."""

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Image
from std_msgs.msg import String

from fish_msgs_py import convert, qos

CAMERA = ['-p', 'camera_rate:=30.0', '-p', 'camera_width:=640', '-p', 'camera_height:=480']


def key(msg):
    return msg.header.stamp.sec, msg.header.stamp.nanosec


def test_head_pose_follows_odom_within_10_mm(launch, probe):
    launch('sim')
    launch('sim_camera', CAMERA + ['-p', 'camera_noise:=3.0'])
    launch('tracker')
    launch('cpg', ['-p', 'motion:=c_turn'])
    odom = {}
    probe.node.create_subscription(
        Odometry, '/fish/odom', lambda m: odom.__setitem__(key(m), m), qos.RELIABLE
    )
    poses = probe.subscribe(PoseStamped, '/fish/head_pose', qos.SENSOR)
    states = probe.subscribe(String, '/fish/tracker_state', qos.LATCHED)
    # both streams matched (discovery can take seconds) before the window starts
    probe.spin_until(lambda: len(poses) > 10 and len(odom) > 10, 30, 'head poses and odom')
    n0 = len(poses)

    def matched():
        return [(p, odom[key(p)]) for p in poses[n0:] if key(p) in odom]

    # 30 a second when the machine is free; a loaded one is slower, so wait for a count
    probe.spin_until(lambda: len(matched()) > 50, 60, 'fifty head poses matched to odom')
    matched = matched()
    errors = [
        math.hypot(
            p.pose.position.x - o.pose.pose.position.x, p.pose.position.y - o.pose.pose.position.y
        )
        for p, o in matched
    ]
    assert max(errors) <= 0.010, max(errors)
    path = np.array([[o.pose.pose.position.x, o.pose.pose.position.y] for _, o in matched])
    assert np.linalg.norm(path[-1] - path[0]) > 0.02  # the fish did move
    assert matched[0][0].header.frame_id == 'tank'
    assert states[-1].data == 'tracking'


def test_bad_images_get_a_diagnostic_and_the_tracker_carries_on(launch, probe):
    launch('tracker')
    pub = probe.node.create_publisher(Image, '/camera/image_raw', qos.SENSOR)
    diag = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT)
    states = probe.subscribe(String, '/fish/tracker_state', qos.LATCHED)
    poses = probe.subscribe(PoseStamped, '/fish/head_pose', qos.SENSOR)
    probe.spin_until(lambda: pub.get_subscription_count() > 0 and states, 20, 'the tracker')

    def image(encoding, data, width=64, height=48, step=None):
        msg = Image(
            encoding=encoding,
            width=width,
            height=height,
            step=step if step is not None else width * 3,
        )
        msg.data = data
        msg.header.stamp = convert.time_msg(1.0)
        return msg

    pub.publish(image('yuv422', bytes(64 * 48 * 2), step=128))
    probe.spin_until(
        lambda: "encoding 'yuv422' is not supported" in states[-1].data, 10, 'the encoding refusal'
    )
    pub.publish(image('rgb8', bytes(100)))
    probe.spin_until(lambda: 'truncated' in states[-1].data, 10, 'the truncation refusal')
    probe.spin_until(
        lambda: any(
            kv.key == 'images_refused' and kv.value == '2'
            for d in diag
            for s in d.status
            for kv in s.values
        ),
        5,
        'two refused images in diagnostics',
    )
    from fish_dynamics_sim.camera import CameraConfig, VirtualCamera

    frame = VirtualCamera(CameraConfig(width=640, height=480)).render(1.0, 1.0, 0.3)
    pub.publish(image('rgb8', frame.tobytes(), width=640, height=480))
    probe.spin_until(lambda: poses, 10, 'a pose from a good frame')
    assert poses[-1].pose.position.x == pytest.approx(1.0, abs=0.005)


def test_an_occluded_marker_is_reported_lost(launch, probe):
    launch('sim')
    launch('sim_camera', CAMERA + ['-p', 'camera_occlude:=rear'])
    launch('tracker')
    states = probe.subscribe(String, '/fish/tracker_state', qos.LATCHED)
    poses = probe.subscribe(PoseStamped, '/fish/head_pose', qos.SENSOR)
    probe.spin_until(
        lambda: states and states[-1].data.startswith('lost: rear marker'), 30, 'the lost state'
    )
    probe.spin_for(0.5)
    assert not poses


def test_no_images_for_the_timeout_is_reported_lost_and_stale(launch, probe):
    from fish_dynamics_sim.camera import CameraConfig, VirtualCamera

    launch('tracker', ['-p', 'image_timeout:=0.5'])
    pub = probe.node.create_publisher(Image, '/camera/image_raw', qos.SENSOR)
    diag = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT)
    states = probe.subscribe(String, '/fish/tracker_state', qos.LATCHED)
    probe.spin_until(lambda: pub.get_subscription_count() > 0 and states, 20, 'the tracker')
    frame = VirtualCamera(CameraConfig(width=640, height=480)).render(1.0, 1.0, 0.3)

    def image(t):
        msg = Image(encoding='rgb8', width=640, height=480, step=640 * 3)
        msg.data = frame.tobytes()
        msg.header.stamp = convert.time_msg(t)
        return msg

    for i in range(10):  # the camera runs ...
        pub.publish(image(1.0 + i / 30))
        probe.spin_for(1 / 30)
    probe.spin_until(lambda: states[-1].data == 'tracking', 10, 'tracking')
    # ... and stops: after image_timeout the state says so, and diagnostics warn with the age
    probe.spin_until(lambda: states[-1].data == 'lost: no images', 10, 'lost: no images')

    def stale_report():
        for d in reversed(diag):
            for s in d.status:
                if 'head markers' in s.name:
                    values = {kv.key: kv.value for kv in s.values}
                    return s, values
        return None, {}

    probe.spin_until(
        lambda: 'no images for' in (stale_report()[0].message if stale_report()[0] else ''),
        10,
        'a stale warning in diagnostics',
    )
    status, values = stale_report()
    assert status.level == status.WARN
    assert values['frame_rate_hz'] == '0.0' and float(values['last_image_age_s']) > 0.5
    pub.publish(image(5.0))  # the camera is back
    probe.spin_until(lambda: states[-1].data == 'tracking', 10, 'tracking again')
