"""Benchmark of the tracker: frames per second, steady (region of interest) and full-frame.

Frames come from the sim's virtual camera (with noise, so the thresholds have work to do)
along a swimming path, at 1280 x 720 also with the prototype's 6 body markers (a travelling
wave down the body) and the measured joints' errors. When OpenCV is installed
(``pip install opencv-python-headless``)
an equivalent OpenCV pipeline (cvtColor to HSV, inRange, connectedComponentsWithStats, the
pair at the marker distance) runs on the same frames, full-frame, side by side. Prints
figures; asserts nothing.

Run: python benchmarks/bench_tracker.py [--frames N]
"""

import argparse
import math
import os
import platform
import time

import numpy as np

from fish_dynamics_sim.camera import CameraConfig, VirtualCamera
from fish_msgs_py.robot import PROTOTYPE
from fish_tracker.body import BodyConfig
from fish_tracker.homography import Homography
from fish_tracker.tracker import Tracker, TrackerConfig

SIZES = ((640, 480), (1280, 720))


def frames(width, height, n, body=False):
    points = PROTOTYPE.body_markers.points if body else ()
    cam = VirtualCamera(
        CameraConfig(
            width=width, height=height, noise_sigma=4.0, blur_sigma_px=0.8, body_points=points
        ),
        rng=0,
    )
    out, truth, angles = [], [], []
    for i in range(n):
        t = i / 30
        x, y, yaw = (
            1.5 + 0.5 * math.cos(0.4 * t),
            1.0 + 0.5 * math.sin(0.4 * t),
            (0.4 * t + math.pi / 2 + 0.2 * math.sin(2 * math.pi * t)),
        )
        # a travelling wave down the body, up to 0.5 rad at the tail
        alphas = [0.1 * (k + 1) * math.sin(2 * math.pi * t - 0.8 * k) for k in range(5)]
        out.append(cam.render(x, y, yaw, alphas))
        truth.append((x, y))
        angles.append(alphas)
    return out, np.array(truth), np.array(angles)


def run_ours(images, full, body=False):
    tracker = Tracker(TrackerConfig(body=BodyConfig() if body else None))
    errors, joints = [], []
    start = time.perf_counter()
    for i, img in enumerate(images):
        if full:
            tracker._last = None  # forget the last pose: every frame a full-frame search
            tracker._last_body_px = None
        r = tracker.process(img, 'colour', i / 30)
        errors.append((r.x, r.y))
        joints.append(r.joint_angles if r.joint_angles is not None else np.full(5, np.nan))
    return len(images) / (time.perf_counter() - start), np.array(errors), np.array(joints)


def run_opencv(images, cv2):
    h, w = images[0].shape[:2]
    H = Homography.default(w, h)
    start = time.perf_counter()
    out = []
    for img in images:
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)  # H in 0..179
        red = cv2.inRange(hsv, (170, 115, 64), (180, 255, 255)) | cv2.inRange(
            hsv, (0, 115, 64), (10, 255, 255)
        )
        green = cv2.inRange(hsv, (42, 102, 64), (82, 255, 255))
        found = []
        for mask in (red, green):
            n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
            keep = [i for i in range(1, n) if 6 <= stats[i, cv2.CC_STAT_AREA] <= 5000]
            found.append(centroids[keep] + 0.5)  # pixel centres at half integers
        best = None
        for f in found[0]:
            for r in found[1]:
                d = np.linalg.norm(H.to_tank(f) - H.to_tank(r))
                if abs(d - 0.08) <= 0.024 and (best is None or abs(d - 0.08) < best[0]):
                    best = (abs(d - 0.08), 0.5 * (H.to_tank(f) + H.to_tank(r)))
        out.append(best[1] if best else (np.nan, np.nan))
    return len(images) / (time.perf_counter() - start), np.array(out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--frames', type=int, default=150, help='frames per size (150)')
    opts = parser.parse_args()
    try:
        import cv2
    except ImportError:
        cv2 = None
    print(
        f'tracker, virtual-camera frames with noise 4 and blur 0.8 px; {platform.machine()}, '
        f'{os.cpu_count()} cores, Python {platform.python_version()}, numpy '
        f'{np.__version__}' + (f', OpenCV {cv2.__version__}' if cv2 else ', no OpenCV')
    )
    for w, h in SIZES:
        images, truth, _ = frames(w, h, opts.frames)
        for label, full in (('steady (region of interest)', False), ('full-frame search', True)):
            fps, est, _ = run_ours(images, full)
            err = np.nanmax(np.hypot(*(est - truth).T)) * 1e3
            print(f'{w}x{h} ours, {label}: {fps:7.1f} fps, worst position error {err:.2f} mm')
        if (w, h) == (1280, 720):
            images, truth, angles = frames(w, h, opts.frames, body=True)
            for label, full in (('steady', False), ('full-frame search', True)):
                fps, est, joints = run_ours(images, full, body=True)
                err = np.degrees(np.abs((joints - angles + np.pi) % (2 * np.pi) - np.pi))
                print(
                    f'{w}x{h} ours with 6 body markers, {label}: {fps:7.1f} fps, joints '
                    f'measured {np.isfinite(err).mean():.0%}, worst joint error '
                    f'{np.nanmax(err):.2f} deg, RMS {np.sqrt(np.nanmean(err**2)):.2f} deg'
                )
        if cv2 is not None:
            fps, est = run_opencv(images, cv2)
            err = np.nanmax(np.hypot(*(est - truth).T)) * 1e3
            print(
                f'{w}x{h} OpenCV, full frame (binary centroids): {fps:7.1f} fps, worst '
                f'position error {err:.2f} mm'
            )
    print(
        'goals: >= 60 fps steady and >= 30 fps full-frame at 1280x720, also with 6 body '
        'markers steady'
    )


if __name__ == '__main__':
    main()
