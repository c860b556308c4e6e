"""The virtual camera draws what it should where it should."""

import math

import numpy as np
import pytest

from fish_dynamics_sim.camera import CameraConfig, VirtualCamera


def pixel(frame, cam, x, y):
    u, v = cam.to_pixels(x, y)
    return frame[int(v), int(u)]


def test_markers_sit_on_the_head_axis_at_the_documented_pixels():
    cam = VirtualCamera(CameraConfig(width=1280, height=720))
    x, y, yaw = 1.2, 0.8, math.radians(30)
    frame = cam.render(x, y, yaw)
    d = 0.04
    front = (x + d * math.cos(yaw), y + d * math.sin(yaw))
    rear = (x - d * math.cos(yaw), y - d * math.sin(yaw))
    assert pixel(frame, cam, *front).tolist() == list(cam.config.front_rgb)
    assert pixel(frame, cam, *rear).tolist() == list(cam.config.rear_rgb)
    assert pixel(frame, cam, x, y).tolist() == list(cam.config.head_rgb)
    assert pixel(frame, cam, 2.5, 1.5).tolist() == list(cam.config.water_rgb)
    # the documented mapping: u = x / 3 * W, v = (2 - y) / 2 * H
    assert cam.to_pixels(1.5, 0.5) == (640.0, 540.0)


def test_occlusion_distractors_and_encodings():
    base = CameraConfig(width=320, height=240, occlude='front', distractors=[(2.0, 1.5, 'front')])
    cam = VirtualCamera(base)
    frame = cam.render(1.0, 1.0, 0.0)
    assert pixel(frame, cam, 1.04, 1.0).tolist() != list(base.front_rgb)
    assert pixel(frame, cam, 2.0, 1.5).tolist() == list(base.front_rgb)
    bgr = VirtualCamera(CameraConfig(width=320, height=240, encoding='bgr8'))
    assert np.array_equal(
        bgr.render(1, 1, 0)[:, :, ::-1],
        VirtualCamera(CameraConfig(width=320, height=240)).render(1, 1, 0),
    )
    mono = VirtualCamera(CameraConfig(width=320, height=240, encoding='mono8')).render(1, 1, 0)
    assert mono.shape == (240, 320) and mono.dtype == np.uint8


def test_the_same_seed_gives_the_same_noisy_frame_and_a_gradient_darkens_the_right():
    def frame(seed):
        return VirtualCamera(
            CameraConfig(width=160, height=120, noise_sigma=5.0, lighting_gradient=0.5), rng=seed
        ).render(1, 1, 0)

    assert np.array_equal(frame(4), frame(4)) and not np.array_equal(frame(4), frame(5))
    f = frame(4).astype(float)
    assert f[:, -10:].mean() < 0.6 * f[:, :10].mean()


@pytest.mark.parametrize(
    'kwargs, match',
    [
        ({'encoding': 'yuv422'}, 'encoding must be one of'),
        ({'occlude': 'tail'}, "occlude must be ''"),
        ({'width': 4}, 'camera size'),
    ],
)
def test_bad_camera_settings_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        VirtualCamera(CameraConfig(**kwargs))


def test_body_markers_are_drawn_at_the_chain_points_of_the_joint_angles():
    # the chain laid out here: joint_1 half the head (0.115 m) behind the head's centre, then
    # links of 0.08 m (four) and 0.11 m, each turned counter-clockwise by its joint angle
    names = ('joint_1', 'joint_2', 'joint_3', 'joint_4', 'joint_5', 'tail_tip')
    cam = VirtualCamera(
        CameraConfig(width=1280, height=720, body_points=names, body_marker_radius_m=0.006)
    )
    x, y, yaw, alphas = 1.5, 1.0, 0.4, [0.3, -0.2, 0.25, -0.3, 0.5]
    theta = yaw + math.pi
    p = (x + 0.0575 * math.cos(theta), y + 0.0575 * math.sin(theta))
    points = [p]
    for length, a in zip((0.08, 0.08, 0.08, 0.08, 0.11), alphas, strict=True):
        theta += a
        p = (p[0] + length * math.cos(theta), p[1] + length * math.sin(theta))
        points.append(p)
    frame = cam.render(x, y, yaw, alphas)
    for px, py in points:
        assert pixel(frame, cam, px, py).tolist() == list(cam.config.body_rgb)
    # between two markers: the body (grey), 0.06 m off the midline (beyond its 0.04 m
    # half-width): water; without joint angles no body and no body markers at all
    mid = 0.5 * (np.array(points[2]) + np.array(points[3]))
    assert pixel(frame, cam, *mid).tolist() == list(cam.config.fish_rgb)
    side = yaw + 0.3 - 0.2 + 0.25  # link_3 runs along yaw + pi + 0.35
    off = mid + 0.06 * np.array([-math.sin(side), math.cos(side)])
    assert pixel(frame, cam, *off).tolist() == list(cam.config.water_rgb)
    plain = cam.render(x, y, yaw)
    assert pixel(plain, cam, *points[3]).tolist() == list(cam.config.water_rgb)
    assert pixel(plain, cam, *mid).tolist() == list(cam.config.water_rgb)


def test_unknown_body_marker_points_are_refused():
    with pytest.raises(ValueError, match=r"points \['fin'\] are not chain points"):
        CameraConfig(body_points=('joint_1', 'fin')).check()
