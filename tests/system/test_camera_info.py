"""The lens over DDS: the sim camera's /camera/camera_info beside its frames, the tracker
undistorting with it, and a camera_info for another resolution refused on /diagnostics."""

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, Image

from fish_msgs_py import qos

LENS = ['-p', 'camera_k1:=-0.05', '-p', 'camera_height_m:=1.5']
CAMERA = ['-p', 'camera_rate:=30.0', '-p', 'camera_width:=640', '-p', 'camera_height:=480']
ERROR = b'\x02'


def key(msg):
    return msg.header.stamp.sec, msg.header.stamp.nanosec


def lens_status(diag, level=None):
    return [
        s
        for d in diag
        for s in d.status
        if s.name.endswith(': lens') and (level is None or s.level == level)
    ]


def test_camera_info_comes_with_every_frame_and_the_tracker_undistorts_with_it(launch, probe):
    from fish_dynamics_sim.camera import CameraConfig, VirtualCamera

    # the tank's corners in the raw image: the four points a user would click
    cam = VirtualCamera(CameraConfig(width=640, height=480, k1=-0.05, camera_height_m=1.5))
    us, vs = cam.to_pixels(np.array([0.0, 3.0, 3.0, 0.0]), np.array([2.0, 2.0, 0.0, 0.0]))
    corners = ', '.join(f'{float(u)!r}, {float(v)!r}' for u, v in zip(us, vs, strict=True))
    launch('sim')
    launch('sim_camera', CAMERA + LENS)
    launch(
        'tracker',
        [
            '-p',
            f'image_points:=[{corners}]',
            '-p',
            'tank_points:=[0.0, 2.0, 3.0, 2.0, 3.0, 0.0, 0.0, 0.0]',
        ],
    )
    odom = {}
    probe.node.create_subscription(
        Odometry, '/fish/odom', lambda m: odom.__setitem__(key(m), m), qos.RELIABLE
    )
    images = probe.subscribe(Image, '/camera/image_raw', qos.SENSOR)
    infos = probe.subscribe(CameraInfo, '/camera/camera_info', qos.SENSOR)
    poses = probe.subscribe(PoseStamped, '/fish/head_pose', qos.SENSOR)
    diag = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT)
    probe.spin_until(
        lambda: len(images) > 5 and len(infos) > 5 and len(poses) > 5, 60, 'frames and poses'
    )
    info = infos[-1]
    assert (info.width, info.height, info.distortion_model) == (640, 480, 'plumb_bob')
    assert list(info.d) == [-0.05, 0.0, 0.0, 0.0, 0.0]
    # K's principal point at the image centre, pixel centres at integers: (W - 1) / 2
    assert (info.k[2], info.k[5], info.k[8]) == (319.5, 239.5, 1.0)
    assert list(info.r) == [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    assert list(info.p) == [info.k[0], 0, 319.5, 0, 0, info.k[4], 239.5, 0, 0, 0, 1.0, 0]
    assert info.header.frame_id == images[-1].header.frame_id == 'camera'
    # stamped like the frames: every camera_info's stamp is a frame's
    frames = {key(m) for m in images}
    probe.spin_until(lambda: len({key(m) for m in infos} & frames) >= 5, 60, 'matched stamps')
    probe.spin_until(
        lambda: any('undistorted' in s.message for s in lens_status(diag)), 60, 'the lens in use'
    )

    def errors(since):
        return [
            math.hypot(
                p.pose.position.x - odom[key(p)].pose.pose.position.x,
                p.pose.position.y - odom[key(p)].pose.pose.position.y,
            )
            for p in poses[since:]
            if key(p) in odom
        ]

    probe.spin_until(lambda: len(errors(0)) > 10, 60, 'head poses matched to odom')
    assert max(errors(0)) < 0.005, max(errors(0))
    # a calibration for another resolution: refused with both sizes, the lens in use kept
    pub = probe.node.create_publisher(CameraInfo, '/camera/camera_info', qos.SENSOR)
    bad = CameraInfo(width=1280, height=720, distortion_model='plumb_bob')
    bad.d = [-0.2, 0.0, 0.0, 0.0, 0.0]
    bad.k = [900.0, 0.0, 639.5, 0.0, 900.0, 359.5, 0.0, 0.0, 1.0]
    n = len(poses)
    probe.spin_until(
        lambda: pub.publish(bad) or lens_status(diag, ERROR), 60, 'the refusal on /diagnostics'
    )
    message = lens_status(diag, ERROR)[-1].message
    assert '1280 x 720' in message and '640 x 480' in message, message
    probe.spin_until(lambda: len(errors(n)) > 10, 60, 'head poses after the refusal')
    assert max(errors(n)) < 0.005, max(errors(n))
