"""Benchmark of the lens: tracking through a distorted virtual camera, and body markers.

1. A wide webcam's lens, k1 = -0.25, on 1280 x 720 (the virtual camera 2.0 m above the
   tank, noise 2, blur 0.8 px): head poses near the tank's edges and corners, tracked with
   the four tank corners clicked in the raw image as the calibration, once with the true
   camera_info (the centroids undistorted) and once without: the position error's median,
   p95 and worst, mm.
2. The tracker's frames per second on the same distorted frames with and without
   undistortion (steady, region of interest; also with the prototype's 6 body markers),
   1 / the median time a frame, the two fed each frame in turn so that a loaded machine
   slows both alike (without the
   lens model the body's search boxes and orders go wrong near the edges, which costs time
   of its own); and the undistortion's own cost: pinhole frames tracked through a lens that
   moves nothing (k1 = 1e-12) against none, the same search in both.
3. The body-marker centroid bias: a blue 5 mm marker with a straight edge to another
   background 4 to 8 mm from its centre (grey body beside blue water, and the other way
   round), at 1280 x 720, blur 0.8 px, noise 4: the mean shift along the edge's normal
   (positive: towards the other background) with the window's one or two background
   colours (now) and with one colour, the median of the window (as before).
4. Body-marker joint angles on the narrowing body (the virtual camera's grey body at the
   robot file's widths, 1280 x 720, noise 4, blur 0.8): per joint median and p95, deg, both
   ways.

Prints figures; asserts nothing. Run: python benchmarks/bench_lens.py [--frames N]
"""

import argparse
import contextlib
import dataclasses
import math
import os
import platform
import sys
import time
from pathlib import Path
from unittest import mock

import numpy as np

from fish_dynamics_sim.camera import CameraConfig, VirtualCamera
from fish_msgs_py.robot import PROTOTYPE
from fish_tracker import detect
from fish_tracker.body import BodyConfig
from fish_tracker.tracker import Tracker, TrackerConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests' / 'fish_tracker'))
from test_tracker_lens import GREY, SX, SY, WATER, edge_frame  # noqa: E402

W, H = 1280, 720
TANK_CORNERS = ((0.0, 2.0), (3.0, 2.0), (3.0, 0.0), (0.0, 0.0))


def one_background():
    """The window's background as one colour, its median (the model before the fix)."""
    return mock.patch.object(detect, '_backgrounds', lambda p: [np.median(p, axis=0)])


def edge_poses(n, rng):
    """Head poses within 0.06 .. 0.2 m of a wall, half of them in the corners' 0.3 m."""
    out = []
    while len(out) < n:
        x, y = rng.uniform(0.06, 2.94), rng.uniform(0.06, 1.94)
        edge = min(x, 3 - x, y, 2 - y)
        corner = min(x, 3 - x) < 0.3 and min(y, 2 - y) < 0.3
        if edge <= 0.2 and (corner or len(out) % 2):
            out.append((x, y, rng.uniform(-math.pi, math.pi)))
    return out


def head_errors(frames, poses, corners, lens):
    config = TrackerConfig(image_points=corners, tank_points=TANK_CORNERS, lens=lens)
    errors = []
    for (x, y, _), frame in zip(poses, frames, strict=True):
        r = Tracker(config).process(frame, 'colour', 0.0)
        errors.append(math.hypot(r.x - x, r.y - y) * 1e3 if r.found else math.nan)
    return np.array(errors)


def paired_fps(frames, config_a, config_b, rounds=3):
    """Frames per second (1 / the median time a frame) of two steady trackers fed the same
    frames in turn, frame by frame, the order swapped every frame: a loaded machine's bursts
    slow both alike. The best median of ``rounds``."""
    best_a = best_b = math.inf
    for _ in range(rounds):
        a, b = Tracker(config_a), Tracker(config_b)
        times_a, times_b = [], []
        for i, frame in enumerate(frames):
            pair = ((a, times_a), (b, times_b)) if i % 2 else ((b, times_b), (a, times_a))
            for tracker, times in pair:
                start = time.perf_counter()
                tracker.process(frame, 'colour', i / 30)
                times.append(time.perf_counter() - start)
        best_a = min(best_a, float(np.median(times_a)))
        best_b = min(best_b, float(np.median(times_b)))
    return 1.0 / best_a, 1.0 / best_b


def swim(n, width, height, body):
    """bench_tracker's path: a circle, yaw wobbling, a travelling wave down the body."""
    for i in range(n):
        t = i / 30
        x, y = 1.5 + 0.9 * math.cos(0.4 * t), 1.0 + 0.6 * math.sin(0.4 * t)
        yaw = 0.4 * t + math.pi / 2 + 0.2 * math.sin(2 * math.pi * t)
        alphas = [0.1 * (k + 1) * math.sin(2 * math.pi * t - 0.8 * k) for k in range(5)]
        yield t, x, y, yaw, alphas


def bias_table():
    rng = np.random.default_rng(5)
    rows = []
    for name, near, far in (
        ('grey body, water beyond', GREY, WATER),
        ('water, grey beyond', WATER, GREY),
    ):
        for gap in (0.004, 0.005, 0.006, 0.007, 0.008):
            cells = []
            for patch in (None, one_background):
                ctx = patch() if patch else contextlib.nullcontext()
                worst = 0.0
                with ctx:
                    for theta in np.linspace(0.0, math.pi, 5):
                        shifts = []
                        for _ in range(24):
                            cx, cy = (18 + rng.uniform(0, 1)) / SX, (18 + rng.uniform(0, 1)) / SY
                            img = edge_frame(cx, cy, gap, theta, near, far, rng)
                            b = detect.find_blobs(
                                img,
                                detect.colour_mask(img, BodyConfig().colour),
                                detect.BlobLimits(1, 500),
                            )[0]
                            shifts.append((b.u / SX - cx, b.v / SY - cy))
                        bias = float(np.mean(shifts, axis=0) @ (math.cos(theta), math.sin(theta)))
                        worst = bias if abs(bias) > abs(worst) else worst
                cells.append(worst * 1e3)
            rows.append((name, gap, cells))
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--frames', type=int, default=150, help='frames per figure (150)')
    opts = parser.parse_args()
    print(
        f'bench_lens: {platform.machine()}, {os.cpu_count()} cores, Python '
        f'{platform.python_version()}, numpy {np.__version__}'
    )
    points = PROTOTYPE.body_markers.points
    start = time.perf_counter()
    cam = VirtualCamera(
        CameraConfig(
            width=W,
            height=H,
            k1=-0.25,
            camera_height_m=2.0,
            noise_sigma=2.0,
            blur_sigma_px=0.8,
            body_points=points,
        ),
        rng=0,
    )
    lens = cam.lens
    print(
        f'1. virtual camera k1 = -0.25, 1280 x 720, 2.0 m up: fx {lens.fx:.1f}, fy '
        f'{lens.fy:.1f} px (the lens table: {time.perf_counter() - start:.2f} s once)'
    )
    corners = tuple(zip(*cam.to_pixels(*np.array(TANK_CORNERS).T), strict=True))
    rng = np.random.default_rng(1)
    poses = edge_poses(opts.frames, rng)
    frames = [cam.render(x, y, yaw) for x, y, yaw in poses]
    for label, use in (('with the true camera_info', lens), ('without a lens model', None)):
        e = head_errors(frames, poses, corners, use)
        print(
            f'   head position at the edges and corners, {label}: median {np.nanmedian(e):.2f}'
            f' mm, p95 {np.nanpercentile(e, 95):.2f} mm, worst {np.nanmax(e):.2f} mm '
            f'({np.isfinite(e).sum()} of {len(e)} found)'
        )
    for body in (False, True):
        steps = list(swim(opts.frames, W, H, body))
        shots = [cam.render(x, y, yaw, a if body else None) for _, x, y, yaw, a in steps]
        base = TrackerConfig(
            image_points=corners,
            tank_points=TANK_CORNERS,
            body=BodyConfig() if body else None,
        )
        a, b = paired_fps(shots, dataclasses.replace(base, lens=lens), base)
        what = 'with 6 body markers' if body else 'head markers'
        print(
            f'2. tracker fps, 1280 x 720 steady, {what}: undistorting {a:.1f}, without '
            f'{b:.1f} ({100 * (a / b - 1):+.1f} %)'
        )
    # the undistortion's own cost: pinhole frames, and a lens that moves nothing (k1 = 1e-12)
    # against none, so both trackers do the same search
    pinhole = VirtualCamera(
        CameraConfig(width=W, height=H, noise_sigma=2.0, blur_sigma_px=0.8, body_points=points),
        rng=0,
    )
    null = dataclasses.replace(pinhole.lens, k1=1e-12)
    for body in (False, True):
        shots = [
            pinhole.render(x, y, yaw, a if body else None)
            for _, x, y, yaw, a in swim(opts.frames, W, H, body)
        ]
        base = TrackerConfig(body=BodyConfig() if body else None)
        a, b = paired_fps(shots, dataclasses.replace(base, lens=null), base)
        what = 'with 6 body markers' if body else 'head markers'
        print(
            f'2. the same on pinhole frames, a lens of k1 = 1e-12 against none, {what}: '
            f'{a:.1f} against {b:.1f} fps ({100 * (a / b - 1):+.1f} %)'
        )
    print(
        '3. body-marker centroid bias, 5 mm marker, mm along the normal (+: towards the '
        'other background), worst over 5 edge directions; two backgrounds (now) | one (before)'
    )
    for name, gap, (now, before) in bias_table():
        print(f'   {name:24s} edge {gap * 1e3:.0f} mm: {now:+.2f} | {before:+.2f}')
    body_cam = VirtualCamera(
        CameraConfig(width=W, height=H, noise_sigma=4.0, blur_sigma_px=0.8, body_points=points),
        rng=0,
    )
    steps = list(swim(opts.frames, W, H, True))
    shots = [body_cam.render(x, y, yaw, a) for _, x, y, yaw, a in steps]
    truth = np.array([a for *_, a in steps])
    for label, patch in (
        ('two backgrounds (now)', None),
        ('one background (before)', one_background),
    ):
        ctx = patch() if patch else contextlib.nullcontext()
        with ctx:
            tracker = Tracker(TrackerConfig(body=BodyConfig()))
            joints = []
            for (t, *_), frame in zip(steps, shots, strict=True):
                r = tracker.process(frame, 'colour', t)
                joints.append(r.joint_angles if r.joint_angles is not None else np.full(5, np.nan))
        err = np.degrees(np.abs((np.array(joints) - truth + np.pi) % (2 * np.pi) - np.pi))
        print(
            f'4. joints on the narrowing body, {label}: median '
            + ' '.join(f'{v:.2f}' for v in np.nanmedian(err, axis=0))
            + ', p95 '
            + ' '.join(f'{v:.2f}' for v in np.nanpercentile(err, 95, axis=0))
            + f' deg (joint_1 .. joint_5; {np.isfinite(err).mean():.0%} measured)'
        )
    print(
        'goals: head within 3 mm median at the edges and corners with the lens model; fps '
        'with undistortion within 5 % of without; bias <= 0.3 mm; joints median <= 0.5, '
        'p95 <= 1.5 deg'
    )


if __name__ == '__main__':
    main()
