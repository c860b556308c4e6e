"""The tracker on frames with known truth: ours (drawn here), and the sim's virtual camera."""

import math

import numpy as np
import pytest

from fish_msgs_py.units import wrap_angle
from fish_tracker.errors import TrackerError
from fish_tracker.tracker import Tracker, TrackerConfig

W, H = 1280, 720
WATER = np.array([90, 118, 135], dtype=float)
RED_RGB = np.array([215, 35, 45], dtype=float)
GREEN_RGB = np.array([35, 185, 90], dtype=float)
D, R = 0.08, 0.012  # marker distance and radius, m


def draw_frame(discs, width=W, height=H, supersample=8):
    """A frame drawn here, independently of the sim's camera: supersampled discs on water.

    ``discs`` holds (x, y, radius, rgb) in tank metres; the image spans the 3 x 2 m tank
    with u = x / 3 * width, v = (2 - y) / 2 * height.
    """
    img = np.tile(WATER, (height, width, 1))
    sx, sy = width / 3.0, height / 2.0
    for x, y, r, rgb in discs:
        u, v = x * sx, (2.0 - y) * sy
        u0, u1 = int(max(u - r * sx - 2, 0)), int(min(u + r * sx + 3, width))
        v0, v1 = int(max(v - r * sy - 2, 0)), int(min(v + r * sy + 3, height))
        sub = (np.arange(supersample) + 0.5) / supersample
        uu = (np.arange(u0, u1)[:, None] + sub).ravel()
        vv = (np.arange(v0, v1)[:, None] + sub).ravel()
        inside = ((uu[None, :] / sx - x) ** 2 + ((2.0 - vv[:, None] / sy) - y) ** 2) <= r * r
        cover = inside.reshape(v1 - v0, supersample, u1 - u0, supersample).mean(axis=(1, 3))
        img[v0:v1, u0:u1] += cover[..., None] * (rgb - img[v0:v1, u0:u1])
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def markers(x, y, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return [
        (x + D / 2 * c, y + D / 2 * s, R, RED_RGB),
        (x - D / 2 * c, y - D / 2 * s, R, GREEN_RGB),
    ]


def angle_error(a, b):
    return abs(wrap_angle(a - b))


def random_poses(n, seed=0, margin=0.06):
    rng = np.random.default_rng(seed)
    return [
        (
            rng.uniform(margin, 3 - margin),
            rng.uniform(margin, 2 - margin),
            rng.uniform(-math.pi, math.pi),
        )
        for _ in range(n)
    ]


def test_frames_drawn_here_give_5_mm_and_1_degree_anywhere_in_the_tank():
    tracker = Tracker()
    poses = random_poses(60) + [(0.05, 0.05, 0.3), (2.95, 1.95, -2.0), (1.5, 1.0, 0.0)]
    for i, (x, y, yaw) in enumerate(poses):
        r = tracker.process(draw_frame(markers(x, y, yaw)), 'colour', i / 30)
        assert r.found, r.reason
        assert math.hypot(r.x - x, r.y - y) <= 0.005
        assert math.degrees(angle_error(r.yaw, yaw)) <= 1.0


def test_virtual_camera_frames_give_5_mm_and_1_degree():
    from fish_dynamics_sim.camera import CameraConfig, VirtualCamera

    cam = VirtualCamera(CameraConfig(width=W, height=H))
    tracker = Tracker()
    for i, (x, y, yaw) in enumerate(random_poses(80, seed=1)):
        r = tracker.process(cam.render(x, y, yaw), 'colour', i / 30)
        assert r.found, r.reason
        assert math.hypot(r.x - x, r.y - y) <= 0.005
        assert math.degrees(angle_error(r.yaw, yaw)) <= 1.0


@pytest.mark.parametrize('encoding', ['rgb8', 'mono8'])
def test_noise_blur_and_a_lighting_gradient_stay_within_10_mm_and_2_degrees(encoding):
    from fish_dynamics_sim.camera import CameraConfig, VirtualCamera
    from fish_tracker.image import decode

    cam = VirtualCamera(
        CameraConfig(
            width=W,
            height=H,
            noise_sigma=8.0,
            blur_sigma_px=1.5,
            lighting_gradient=0.35,
            encoding=encoding,
        ),
        rng=3,
    )
    tracker = Tracker()
    for i, (x, y, yaw) in enumerate(random_poses(60, seed=2)):
        frame = cam.render(x, y, yaw)
        pixels, kind = decode(encoding, H, W, frame.strides[0], frame.tobytes())
        r = tracker.process(pixels, kind, i / 30)
        assert r.found, r.reason
        assert math.hypot(r.x - x, r.y - y) <= 0.010
        assert math.degrees(angle_error(r.yaw, yaw)) <= 2.0


def test_an_occluded_marker_gives_no_pose_and_the_next_good_frame_recovers():
    tracker = Tracker()
    assert tracker.process(draw_frame(markers(1.0, 1.0, 0.5)), 'colour', 0.0).found
    front_only = draw_frame(markers(1.01, 1.0, 0.5)[:1])
    r = tracker.process(front_only, 'colour', 1 / 30)
    assert not r.found and r.state == 'lost' and math.isnan(r.x)
    assert 'rear marker not found' in r.reason
    r = tracker.process(draw_frame(markers(1.02, 1.0, 0.5)[1:]), 'colour', 2 / 30)
    assert not r.found and 'front marker not found' in r.reason
    r = tracker.process(draw_frame(markers(1.03, 1.0, 0.5)), 'colour', 3 / 30)
    assert r.found and r.state == 'tracking' and abs(r.x - 1.03) < 0.005
    assert tracker.lost == 2 and tracker.found == 2


@pytest.mark.parametrize('where', [(1.3, 1.0), (1.07, 1.05), (0.5, 1.6)])
def test_a_distractor_of_the_front_colour_that_breaks_the_distance_is_ignored(where):
    x, y, yaw = 1.0, 1.0, 0.2
    discs = markers(x, y, yaw) + [(where[0], where[1], R, RED_RGB)]
    for tracker in (Tracker(), Tracker()):
        if tracker.frames == 0 and where == (1.07, 1.05):
            tracker.process(draw_frame(markers(x, y, yaw)), 'colour', 0.0)  # ROI path too
        r = tracker.process(draw_frame(discs), 'colour', 1 / 30)
        assert r.found and r.candidates[0] == 2
        assert math.hypot(r.x - x, r.y - y) <= 0.005
        assert math.degrees(angle_error(r.yaw, yaw)) <= 1.0


def test_region_of_interest_and_full_search_agree():
    tracker = Tracker()
    frame = draw_frame(markers(2.0, 0.7, -1.0))
    full = tracker.process(frame, 'colour', 0.0)
    roi = tracker.process(frame, 'colour', 1 / 30)
    assert (full.search, roi.search) == ('full', 'roi')
    assert abs(full.x - roi.x) < 1e-6 and abs(full.yaw - roi.yaw) < 1e-6


def test_the_filter_estimates_velocity_and_yaw_rate():
    tracker = Tracker()
    v, omega = (0.12, -0.05), 0.6  # m/s and rad/s
    for i in range(60):
        t = i / 30
        r = tracker.process(
            draw_frame(markers(1.0 + v[0] * t, 1.0 + v[1] * t, omega * t)), 'colour', t
        )
    assert r.vx == pytest.approx(v[0], abs=0.01) and r.vy == pytest.approx(v[1], abs=0.01)
    assert r.yaw_rate == pytest.approx(omega, abs=0.02)


def test_the_front_marker_position_is_available():
    tracker = Tracker(TrackerConfig(position='front'))
    r = tracker.process(draw_frame(markers(1.0, 1.0, 0.0)), 'colour', 0.0)
    assert r.x == pytest.approx(1.0 + D / 2, abs=0.004)


def test_a_calibration_from_points_replaces_the_default():
    # the camera sees only the left half of the tank (x 0..1.5 m)
    pts_img = [(0, 0), (W, 0), (W, H), (0, H)]
    pts_tank = [(0, 2), (1.5, 2), (1.5, 0), (0, 0)]
    tracker = Tracker(TrackerConfig(image_points=pts_img, tank_points=pts_tank))
    frame = draw_frame(markers(1.6, 1.0, 0.0))  # drawn for the whole tank: u = x / 3 * W
    r = tracker.process(frame, 'colour', 0.0)
    assert not r.found and 'no pair of markers 0.08 m' in r.reason  # they are 4 cm apart
    tracker = Tracker(
        TrackerConfig(image_points=pts_img, tank_points=pts_tank, marker_distance_m=D / 2)
    )
    r = tracker.process(frame, 'colour', 0.0)
    assert r.found and r.x == pytest.approx(0.8, abs=0.003)


@pytest.mark.parametrize(
    'kwargs, match',
    [
        ({'position': 'tail'}, 'position must be one of midpoint, front'),
        ({'distance_tolerance': 1.5}, 'distance_tolerance is a fraction'),
        ({'marker_distance_m': -1.0}, 'marker_distance_m must be > 0'),
        ({'image_points': ((0, 0),) * 4}, 'give both image_points and tank_points'),
    ],
)
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(TrackerError, match=match):
        Tracker(TrackerConfig(**kwargs))


def test_frames_of_the_wrong_shape_are_refused():
    with pytest.raises(TrackerError, match='a colour frame is'):
        Tracker().process(np.zeros((10, 10), dtype=np.uint8), 'colour', 0.0)
