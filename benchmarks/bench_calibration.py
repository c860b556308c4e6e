"""fish calibrate camera and tank on views drawn through a known lens: what is recovered.

The views are the tests' (tests/fish_tracker/synthetic_views.py): a 1280 x 720 camera of
f = 700 px with k1 = -0.25, k2 = 0.06 (a wide webcam), a 9 x 6 checkerboard of 30 mm in 12
poses, then the 3 x 2 m tank seen from 2.05 m with six 120 mm DICT_4X4_50 markers. Prints
k1, k2, fx, fy against the truth, the RMS reprojection error and the time, then the tank's
residuals at the markers and the homography's error over the whole tank (a 15 x 10 grid,
edges and corners included), with and without the lens model.

    python benchmarks/bench_calibration.py
"""

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests' / 'fish_tracker'))

from synthetic_views import Renderer, camera, checkerboard_image, poses  # noqa: E402

from fish_tracker import calibration as cal  # noqa: E402


def main():
    K, D, size = camera()
    renderer = Renderer(K, D, size)
    board = cal.Board.parse('checkerboard:9x6:0.03')
    flat, origin = checkerboard_image(9, 6, 0.03, 4000)
    views = [
        (f'view{i}', renderer.view(flat, 4000, origin, r, t))
        for i, (r, t) in enumerate(poses(K, size, (8 * 0.03, 5 * 0.03), n=12))
    ]
    t0 = time.perf_counter()
    result = cal.calibrate_camera(views, board)
    took = time.perf_counter() - t0
    c = result.calibration
    print(f'camera: {len(views)} views of a {board}, {size[0]} x {size[1]}:')
    print(
        f'  k1 {c.D[0]:.4f} (truth {D[0]:g}, {100 * (c.D[0] / D[0] - 1):+.1f} %), '
        f'k2 {c.D[1]:.4f} (truth {D[1]:g})'
    )
    print(f'  fx {c.K[0, 0]:.1f} fy {c.K[1, 1]:.1f} px (truth {K[0, 0]:.1f}, {K[1, 1]:.1f})')
    print(
        f'  RMS reprojection {result.rms_px:.3f} px, worst view '
        f'{max(result.view_errors_px.values()):.3f} px, coverage {result.coverage:.0%}; '
        f'{took:.1f} s to find the boards and calibrate'
    )
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests' / 'fish_tracker'))
    import test_camera_calibration as tc

    view = renderer.view(
        tc.tank_floor(), tc.TANK_PX_PER_M, (0.5e-3, 0.5e-3), *tc.TANK_POSE, background=60
    )
    for label, lens in (('with the lens model', c), ('without it', None)):
        tank = cal.calibrate_tank(view, tc.layout(), lens)
        grid = tc.grid_error_mm(tank, lens, renderer)
        print(
            f'tank, {label}: residuals at the {len(tank.labels)} markers max '
            f'{tank.residuals_mm.max():.2f} mm; over the tank median {np.median(grid):.2f} mm, '
            f'max {grid.max():.2f} mm'
        )


if __name__ == '__main__':
    main()
