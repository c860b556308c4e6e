"""Issue 24's goal end to end: a wide webcam (k1 = -0.25 on 1280 x 720) calibrated and tracked.

Everything is drawn by the virtual camera (fish_dynamics_sim.camera, 2.0 m above the 3 x 2 m
tank, noise 2, blur 0.8 px; tests/fish_tracker/lens_rig.py): checkerboard views (9 x 6 inner
corners of 70 mm, centres on a 3 x 3 grid over the tank, turned at random, tilted 20 to 40
deg), a frame of nine 150 mm ArUco markers, and frames of the fish's head. Then what a user
runs, in process: ``fish calibrate camera`` -> camera.yaml, ``fish calibrate tank --camera
camera.yaml`` -> tank.yaml, and the tracker set up as fish-tracker sets it up from
``camera_info_file`` and ``calibration_file`` (no ROS graph), each frame by a new tracker.
Prints k1 recovered and the RMS reprojection error, the tank's residuals and how far each
marker's centre is from the camera's own projection of it, and the head pose's error
(median, p95, worst, mm; yaw, deg) at the tank's edges and corners and near its centre:
through the chain, without the lens model (the tank file's points straight into a plain
homography), and with the camera's true lens in both files (the chain's own error).

    python benchmarks/bench_lens_e2e.py [--views 18] [--frames 100] [--keep DIR]

Measured on the shared 2-core machine (every image is seeded: only the times depend on the
machine), ``.venv/bin/python benchmarks/bench_lens_e2e.py``::

    bench_lens_e2e: x86_64, 2 cores, Python 3.11.7, numpy 2.4.6, OpenCV 5.1.0
    1. fish calibrate camera, 18 views of 1280 x 720 (drawn in 4.0 s, calibrated in 9.7 s):
       k1 -0.2488 (truth -0.25, -0.48 %), k2 0.0008, p1 -0.00042, p2 -0.00019 (truth 0)
       fx 909.9 fy 767.8 cx 640.3 cy 361.6 px (truth 910.2 768.0 639.5 359.5)
       RMS reprojection error 0.152 px; coverage 90%
    2. fish calibrate tank --camera camera.yaml, 9 ArUco markers of 150 mm:
       residuals RMS 0.63 mm, largest 1.06 mm; the marker centres 0.030 px from the
       true projection (median), 0.082 px at most
    3. the head, 100 frames 0.06-0.2 m from a wall, half in a corner (median / p95 / worst):
       through camera.yaml and tank.yaml:
          0.58 / 1.65 / 2.30 mm, yaw 0.09 / 0.23 / 0.38 deg
       without the lens model (tank.yaml only):
          40.41 / 80.02 / 99.35 mm, yaw 5.28 / 11.50 / 13.03 deg, lost in 16 of 100
       the true lens in both files:
          0.06 / 0.16 / 0.21 mm, yaw 0.03 / 0.09 / 0.17 deg
    3. the head, 20 frames within 0.4 m of the centre (median / p95 / worst):
       through camera.yaml and tank.yaml:
          0.28 / 0.65 / 0.66 mm, yaw 0.04 / 0.07 / 0.07 deg
       without the lens model (tank.yaml only):
          33.70 / 55.04 / 55.21 mm, yaw 0.68 / 1.01 / 1.19 deg
       the true lens in both files:
          0.02 / 0.06 / 0.07 mm, yaw 0.04 / 0.06 / 0.07 deg
    goals: k1 within 5 %, RMS below 0.3 px, the head within 3 mm median at the edges
    and corners

Before the tank's marker centres were crossed in the pinhole image (they were crossed in the
raw one, where the lens bends the diagonals), the same run gave the marker centres 0.506 px
from the true projection (median), and the head at the walls 1.52 mm off (median) through
the chain, 1.84 mm with the true lens in both files.
"""

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests' / 'fish_tracker'))

import lens_rig as rig  # noqa: E402

from fish_tracker.calibration import load_tank  # noqa: E402
from fish_tracker.camera_info import load_calibration  # noqa: E402


def figures(errors):
    """'median / p95 / worst' of the found frames' position (mm) and yaw (deg) errors."""
    found = np.isfinite(errors[:, 0])
    if not found.any():
        return 'never found'
    e = errors[found]
    pos, yaw = (f'{np.median(v):.2f} / {np.percentile(v, 95):.2f} / {v.max():.2f}' for v in e.T)
    lost = '' if found.all() else f', lost in {(~found).sum()} of {len(found)}'
    return f'{pos} mm, yaw {yaw} deg{lost}'


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--views', type=int, default=18, help='board views (18)')
    parser.add_argument('--frames', type=int, default=100, help='head frames at the edges (100)')
    parser.add_argument(
        '--keep', metavar='DIR', help='write the views, camera.yaml and tank.yaml here (kept)'
    )
    opts = parser.parse_args()
    print(
        f'bench_lens_e2e: {platform.machine()}, {os.cpu_count()} cores, Python '
        f'{platform.python_version()}, numpy {np.__version__}, OpenCV {cv2.__version__}'
    )
    with tempfile.TemporaryDirectory(prefix='bench_lens_e2e_') as scratch:
        run(opts, Path(opts.keep) if opts.keep else Path(scratch))


def run(opts, folder):
    true = rig.camera().lens
    start = time.perf_counter()
    views = rig.board_views(opts.views)
    frame = rig.marker_frame()
    drawn = time.perf_counter() - start
    start = time.perf_counter()
    camera_yaml, printed = rig.calibrate_camera(views, folder)
    took = time.perf_counter() - start
    c = load_calibration(camera_yaml)
    rms = next(line for line in printed.splitlines() if line.startswith('RMS'))
    print(
        f'1. fish calibrate camera, {len(views)} views of 1280 x 720 (drawn in {drawn:.1f} s, '
        f'calibrated in {took:.1f} s):'
    )
    print(
        f'   k1 {c.D[0]:.4f} (truth {rig.K1}, {100 * (c.D[0] / rig.K1 - 1):+.2f} %), k2 '
        f'{c.D[1]:.4f}, p1 {c.D[2]:.5f}, p2 {c.D[3]:.5f} (truth 0)'
    )
    print(
        f'   fx {c.K[0, 0]:.1f} fy {c.K[1, 1]:.1f} cx {c.K[0, 2]:.1f} cy {c.K[1, 2]:.1f} px '
        f'(truth {true.fx:.1f} {true.fy:.1f} {true.cx:.1f} {true.cy:.1f})'
    )
    print(f'   {rms}')
    tank_yaml, _ = rig.calibrate_tank(frame, camera_yaml, folder)
    tank = load_tank(tank_yaml)
    raw = np.asarray(tank.raw_image_points)
    truth = rig.camera().project(np.column_stack([tank.tank_points, np.zeros(len(raw))]))
    offsets = np.linalg.norm(raw - (truth - 0.5), axis=1)  # OpenCV's pixel centres
    residuals = np.array(yaml.safe_load(tank_yaml.read_text())['residuals_mm'], dtype=float)
    print(
        f'2. fish calibrate tank --camera camera.yaml, {len(raw)} ArUco markers of '
        f'{rig.MARKER_M * 1e3:.0f} mm:'
    )
    print(
        f'   residuals RMS {np.sqrt(np.mean(residuals**2)):.2f} mm, largest '
        f'{residuals.max():.2f} mm; the marker centres {np.median(offsets):.3f} px from the'
    )
    print(f'   true projection (median), {offsets.max():.3f} px at most')
    true_yaml = rig.true_camera_yaml(folder / 'true_camera.yaml')
    true_tank, _ = rig.calibrate_tank(frame, true_yaml, folder, 'true_tank.yaml')
    setups = (
        ('through camera.yaml and tank.yaml', lambda: rig.node_tracker(tank_yaml, camera_yaml)),
        ('without the lens model (tank.yaml only)', lambda: rig.node_tracker(tank_yaml)),
        ('the true lens in both files', lambda: rig.node_tracker(true_tank, true_yaml)),
    )
    n_centre = max(opts.frames // 5, 1)
    for where, positions in (
        (f'{opts.frames} frames 0.06-0.2 m from a wall, half in a corner', rig.edge_poses),
        (f'{n_centre} frames within 0.4 m of the centre', rig.centre_poses),
    ):
        n = n_centre if positions is rig.centre_poses else opts.frames
        frames = rig.head_frames(positions(n))
        print(f'3. the head, {where} (median / p95 / worst):')
        for label, make in setups:
            print(f'   {label}:')
            print(f'      {figures(rig.head_errors(frames, make))}')
    print('goals: k1 within 5 %, RMS below 0.3 px, the head within 3 mm median at the edges')
    print('and corners')
    if opts.keep:
        print(f'(the views, camera.yaml, camera.png and tank.yaml are in {folder})')


if __name__ == '__main__':
    main()
