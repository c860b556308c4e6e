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
    base = CameraConfig(width=320, height=240, occlude='front', distractors=[(2.0, 1.5,
                                                                               'front')])
    cam = VirtualCamera(base)
    frame = cam.render(1.0, 1.0, 0.0)
    assert pixel(frame, cam, 1.04, 1.0).tolist() != list(base.front_rgb)
    assert pixel(frame, cam, 2.0, 1.5).tolist() == list(base.front_rgb)
    bgr = VirtualCamera(CameraConfig(width=320, height=240, encoding='bgr8'))
    assert np.array_equal(bgr.render(1, 1, 0)[:, :, ::-1],
                          VirtualCamera(CameraConfig(width=320, height=240)).render(1, 1, 0))
    mono = VirtualCamera(CameraConfig(width=320, height=240, encoding='mono8')).render(1, 1, 0)
    assert mono.shape == (240, 320) and mono.dtype == np.uint8


def test_the_same_seed_gives_the_same_noisy_frame_and_a_gradient_darkens_the_right():
    def frame(seed):
        return VirtualCamera(CameraConfig(width=160, height=120, noise_sigma=5.0,
                                          lighting_gradient=0.5), rng=seed).render(1, 1, 0)
    assert np.array_equal(frame(4), frame(4)) and not np.array_equal(frame(4), frame(5))
    f = frame(4).astype(float)
    assert f[:, -10:].mean() < 0.6 * f[:, :10].mean()


@pytest.mark.parametrize('kwargs, match', [
    ({'encoding': 'yuv422'}, 'encoding must be one of'),
    ({'occlude': 'tail'}, "occlude must be ''"),
    ({'width': 4}, 'camera size'),
])
def test_bad_camera_settings_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        VirtualCamera(CameraConfig(**kwargs))
