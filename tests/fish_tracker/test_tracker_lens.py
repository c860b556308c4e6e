"""The tracker through a lens, and the body-marker centroid beside the edge of a body.

Distorted frames come from the virtual camera (its projection is checked against the
plumb_bob formula by hand in tests/fish_dynamics_sim/test_camera_lens.py); the truth is the
pose it was given. The centroid-bias frames are drawn here: a straight edge between two
backgrounds at a known distance from a disc, supersampled, blurred and noised.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy import ndimage

from fish_dynamics_sim.camera import CameraConfig, VirtualCamera
from fish_msgs_py.lens import Lens
from fish_msgs_py.robot import PROTOTYPE
from fish_tracker.body import BLUE, BodyConfig
from fish_tracker.detect import BlobLimits, colour_mask, find_blobs
from fish_tracker.errors import TrackerError
from fish_tracker.tracker import Tracker, TrackerConfig

W, H = 1280, 720
#: tank points near the edges and corners, and the centre
POSES = [(0.1, 0.1), (2.9, 0.1), (2.9, 1.9), (0.1, 1.9), (1.5, 0.08), (0.08, 1.0), (1.5, 1.0)]


@pytest.fixture(scope='module')
def lens_frames():
    cam = VirtualCamera(
        CameraConfig(width=W, height=H, k1=-0.25, camera_height_m=2.0, noise_sigma=2.0), rng=1
    )
    frames = [(x, y, 0.7 * i, cam.render(x, y, 0.7 * i)) for i, (x, y) in enumerate(POSES)]
    # the tank's corners in the raw image: four points a user would click
    corners = cam.to_pixels(np.array([0.0, 3.0, 3.0, 0.0]), np.array([2.0, 2.0, 0.0, 0.0]))
    return cam, frames, tuple(zip(*corners, strict=True))


def track(frames, corners, lens):
    config = TrackerConfig(
        image_points=corners, tank_points=((0, 2), (3, 2), (3, 0), (0, 0)), lens=lens
    )
    errors = []
    for x, y, yaw, frame in frames:
        r = Tracker(config).process(frame, 'colour', 0.0)
        assert r.found, r.reason
        errors.append((math.hypot(r.x - x, r.y - y), abs(r.yaw - yaw)))
    return np.array(errors)


def test_with_the_true_lens_the_head_pose_is_right_at_the_edges_and_corners(lens_frames):
    cam, frames, corners = lens_frames
    with_lens = track(frames, corners, cam.lens)
    assert np.max(with_lens[:, 0]) < 0.001, with_lens  # < 1 mm everywhere
    # the same four clicked corners without the lens model: centimetres off at the edges
    without = track(frames, corners, None)
    assert np.max(without[:, 0]) > 0.02, without


def test_a_lens_for_another_resolution_is_refused_with_both_sizes_and_the_last_kept(
    lens_frames,
):
    cam, frames, corners = lens_frames
    x, y, yaw, frame = frames[0]
    config = TrackerConfig(image_points=corners, tank_points=((0, 2), (3, 2), (3, 0), (0, 0)))
    tracker = Tracker(dataclasses.replace(config, lens=cam.lens))
    good = tracker.process(frame, 'colour', 0.0)
    assert good.found
    small = Lens(640, 480, 455.0, 512.0, 319.5, 239.5, -0.25)
    with pytest.raises(TrackerError, match=r'for 640 x 480 px, the frames are 1280 x 720'):
        tracker.set_lens(small)
    assert tracker.lens is cam.lens
    again = tracker.process(frame, 'colour', 1 / 30)
    assert (again.x, again.y) == pytest.approx((good.x, good.y), abs=1e-4)
    # set before the first frame: refused at it, said, and tracked without a lens
    early = Tracker(dataclasses.replace(config, lens=small))
    assert early.process(frame, 'colour', 0.0).found
    assert early.lens is None and '640 x 480' in early.lens_error


GREY, WATER = np.array([160.0, 160, 160]), np.array([95.0, 115, 130])
MARKER = np.array([45.0, 60, 225])
SX, SY = W / 3.0, H / 2.0  # px per m at 1280 x 720 over the 3 x 2 m tank


def edge_frame(cx, cy, gap, theta, near, far, rng, n=36, ss=8):
    """A blue 5 mm disc at (cx, cy) on ``near``, with ``far`` beyond a straight edge ``gap``
    from its centre (normal ``theta``); tank metres from the patch's top-left, y down."""
    sub = (np.arange(ss) + 0.5) / ss
    X, Y = np.meshgrid(
        (np.arange(n)[:, None] + sub).ravel() / SX, (np.arange(n)[:, None] + sub).ravel() / SY
    )
    beyond = (X - cx) * math.cos(theta) + (Y - cy) * math.sin(theta) > gap
    disc = (X - cx) ** 2 + (Y - cy) ** 2 <= 0.005**2

    def cover(mask):
        return mask.reshape(n, ss, n, ss).mean(axis=(1, 3))[..., None]

    img = near + cover(beyond) * (far - near)
    img = img + cover(disc) * (MARKER - img)
    img = ndimage.gaussian_filter(img, sigma=(0.8, 0.8, 0)) + rng.normal(0, 4.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


@pytest.mark.parametrize('near, far', [(GREY, WATER), (WATER, GREY)], ids=['on-body', 'on-water'])
def test_a_body_marker_beside_another_background_is_not_pulled_towards_it(near, far):
    rng = np.random.default_rng(5)
    worst = 0.0
    for gap in (0.004, 0.005, 0.006, 0.007, 0.008):
        for theta in np.linspace(0.0, math.pi, 5):
            shifts = []
            for _ in range(16):  # over sub-pixel positions and noise: the mean is the bias
                cx, cy = (18 + rng.uniform(0, 1)) / SX, (18 + rng.uniform(0, 1)) / SY
                img = edge_frame(cx, cy, gap, theta, near, far, rng)
                blobs = find_blobs(img, colour_mask(img, BLUE), BlobLimits(1, 500))
                b = blobs[0]
                shifts.append((b.u / SX - cx, b.v / SY - cy))
            bias = np.mean(shifts, axis=0) @ (math.cos(theta), math.sin(theta))
            worst = max(worst, abs(bias))
    assert worst <= 0.0003, worst  # the goal: 0.3 mm


def test_body_marker_joints_on_the_narrowing_body():
    cam = VirtualCamera(
        CameraConfig(
            width=W,
            height=H,
            noise_sigma=4.0,
            blur_sigma_px=0.8,
            body_points=PROTOTYPE.body_markers.points,
        ),
        rng=0,
    )
    tracker = Tracker(TrackerConfig(body=BodyConfig()))
    errors = []
    for i in range(90):  # bench_tracker's path: a circle, a travelling wave down the body
        t = i / 30
        x, y = 1.5 + 0.5 * math.cos(0.4 * t), 1.0 + 0.5 * math.sin(0.4 * t)
        yaw = 0.4 * t + math.pi / 2 + 0.2 * math.sin(2 * math.pi * t)
        alphas = [0.1 * (k + 1) * math.sin(2 * math.pi * t - 0.8 * k) for k in range(5)]
        r = tracker.process(cam.render(x, y, yaw, alphas), 'colour', t)
        assert r.body_state == 'measured', r.body_state
        errors.append(np.degrees(np.abs((r.joint_angles - alphas + np.pi) % (2 * np.pi) - np.pi)))
    errors = np.array(errors)
    median, p95 = np.median(errors, axis=0), np.percentile(errors, 95, axis=0)
    assert np.all(median <= 0.5) and np.all(p95 <= 1.5), (median, p95)  # the goal
    # and what unmixing two backgrounds gives here (one background: joint_1's p95 0.49)
    assert np.all(p95 <= 0.4), p95
