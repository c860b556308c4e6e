"""A wide webcam's rig, end to end, on the virtual camera: calibrate, then track.

The virtual camera (:mod:`fish_dynamics_sim.camera`) with a lens of k1 = -0.25 on 1280 x 720,
2.0 m above the 3 x 2 m tank, draws every image: checkerboard views (tilted, over the whole
image), a frame of ArUco markers laid in the tank, and frames of the fish's head. They go
through what a user runs: ``fish calibrate camera`` -> camera.yaml, ``fish calibrate tank
--camera camera.yaml`` -> tank.yaml (the command line, in process), and the tracker
configured as the node configures it from ``camera_info_file`` and ``calibration_file``
(:func:`fish_tracker.node.config_from_parameters`, then :meth:`Tracker.set_lens` of
:meth:`Lens.from_file`), with no ROS graph. The truth is what the camera was given: its lens
and the poses. Used by tests/fish_tracker/test_lens_end_to_end.py and
benchmarks/bench_lens_e2e.py.
"""

import math
from pathlib import Path

import numpy as np
import yaml

from fish_dynamics_sim.camera import CameraConfig, VirtualCamera
from fish_msgs_py.lens import Lens
from fish_msgs_py.robot import PROTOTYPE

W, H = 1280, 720
K1 = -0.25
HEIGHT_M = 2.0
#: The board: 9 x 6 inner corners of 70 mm (10 x 7 squares, 0.7 x 0.49 m).
BOARD = 'checkerboard:9x6:0.07'
#: ArUco markers (DICT_4X4_50) of 150 mm laid in the tank: id -> centre (m), near the four
#: corners, at the middle of each wall and one in the middle.
MARKER_M = 0.15
MARKERS = {
    0: (0.2, 0.2),
    1: (1.5, 0.2),
    2: (2.8, 0.2),
    3: (2.8, 1.0),
    4: (2.8, 1.8),
    5: (1.5, 1.8),
    6: (0.2, 1.8),
    7: (0.2, 1.0),
    8: (1.5, 1.0),
}
#: A head pose off the image: the calibration frames show no fish.
NO_FISH = (-5.0, -5.0, 0.0)
#: Head positions at the tank's corners (0.1 m from both walls) and edges (0.08 m from one).
CORNERS = [(0.1, 0.1), (2.9, 0.1), (2.9, 1.9), (0.1, 1.9)]
EDGES = [(1.5, 0.08), (2.92, 1.0), (1.5, 1.92), (0.08, 1.0), (0.75, 0.08), (2.25, 1.92)]
CENTRE = [(1.5, 1.0)]


def camera(rng=0, **extra):
    """The virtual camera of the rig: the lens, noise 2, blur 0.8 px, plus ``extra``."""
    config = dict(
        width=W, height=H, k1=K1, camera_height_m=HEIGHT_M, noise_sigma=2.0, blur_sigma_px=0.8
    )
    config.update(extra)
    return VirtualCamera(CameraConfig(**config), rng=rng)


def board_poses(n, seed=3):
    """``n`` board placements (x, y, yaw deg, tilt deg): centres spread over the tank (the
    image) on a 3 x 3 grid reaching into its corners and the middle of its edges, turned at
    random, tilted 20 to 40 deg either way."""
    rng = np.random.default_rng(seed)
    spots = [(x, y) for y in (0.4, 1.0, 1.6) for x in (0.48, 1.5, 2.52)]
    out = []
    for i in range(n):
        x, y = spots[i % len(spots)]
        yaw = float(rng.uniform(-180, 180))
        tilt = float(rng.choice([-1, 1]) * rng.uniform(20, 40))
        out.append((x, y, yaw, tilt))
    return out


def board_views(n, seed=3):
    """(name, BGR image) of ``n`` checkerboard views."""
    views = []
    for i, (x, y, yaw, tilt) in enumerate(board_poses(n, seed)):
        spec = f'{BOARD}:{x:g}:{y:g}:{yaw:.1f}:{tilt:.1f}'
        cam = camera(rng=100 + i, board=spec, encoding='bgr8')
        views.append((f'view{i:02d}.png', cam.render(*NO_FISH)))
    return views


def marker_frame():
    """The BGR frame of the tank's ArUco markers (no fish)."""
    aruco = tuple((i, x, y, MARKER_M) for i, (x, y) in MARKERS.items())
    return camera(rng=7, aruco=aruco, encoding='bgr8').render(*NO_FISH)


def _fish(argv):
    """``fish ARGV`` in process: (exit status, what it printed)."""
    import contextlib
    import io

    from fish_bringup.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main([str(a) for a in argv])
    return status, out.getvalue()


def calibrate_camera(views, folder):
    """``fish calibrate camera`` on the views (written as PNG files into ``folder``):
    (camera.yaml, printed text)."""
    import cv2

    folder = Path(folder)
    (folder / 'views').mkdir(parents=True, exist_ok=True)
    for name, image in views:
        cv2.imwrite(str(folder / 'views' / name), image)
    camera_yaml = folder / 'camera.yaml'
    argv = ['calibrate', 'camera', folder / 'views', '--board', BOARD, '-o', camera_yaml]
    status, printed = _fish(argv)
    if status != 0:
        raise RuntimeError(f'fish calibrate camera refused (exit {status}):\n{printed}')
    return camera_yaml, printed


def calibrate_tank(frame, camera_yaml, folder, name='tank.yaml'):
    """``fish calibrate tank --camera camera_yaml`` on the marker frame (written into
    ``folder`` with the markers file): (tank.yaml, printed text)."""
    import cv2

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / 'frame.png'), frame)
    markers = folder / 'markers.yaml'
    markers.write_text(
        yaml.safe_dump(
            {'marker_size_m': MARKER_M, 'markers': {k: list(v) for k, v in MARKERS.items()}}
        )
    )
    tank_yaml = folder / name
    argv = ['calibrate', 'tank', folder / 'frame.png', '--markers', markers, '-o', tank_yaml]
    status, printed = _fish([*argv, '--camera', camera_yaml])
    if status != 0:
        raise RuntimeError(f'fish calibrate tank refused (exit {status}):\n{printed}')
    return tank_yaml, printed


def calibrate(views, frame, folder):
    """Both, as a user runs them: (camera.yaml, tank.yaml, printed text)."""
    camera_yaml, printed = calibrate_camera(views, folder)
    tank_yaml, more = calibrate_tank(frame, camera_yaml, folder)
    return camera_yaml, tank_yaml, printed + more


def true_camera_yaml(path):
    """The camera's own lens as a camera.yaml (what a perfect calibration would write)."""
    from fish_tracker.camera_info import CameraCalibration, write_calibration

    lens = camera().lens
    return write_calibration(
        CameraCalibration(W, H, lens.camera_matrix, lens.coefficients), Path(path)
    )


def node_tracker(calibration_file, camera_info_file=''):
    """A Tracker set up as fish-tracker sets it up from these two parameters (the others
    their defaults, the robot the prototype, no body markers)."""
    from fish_tracker.node import PARAMETERS, ROBOT_PARAMETERS, config_from_parameters
    from fish_tracker.tracker import Tracker

    params = {name: default for name, (default, _, _) in PARAMETERS.items()}
    params.update({name: get(PROTOTYPE) for name, (get, _, _) in ROBOT_PARAMETERS.items()})
    params.update(body_markers=0, calibration_file=str(calibration_file))
    tracker = Tracker(config_from_parameters(params, PROTOTYPE))
    if camera_info_file:
        tracker.set_lens(Lens.from_file(camera_info_file))
    return tracker


def head_frames(positions, seed=11):
    """(x, y, yaw, RGB frame) of the head at each position, its yaw at random."""
    rng = np.random.default_rng(seed)
    cam = camera(rng=seed)
    out = []
    for x, y in positions:
        yaw = float(rng.uniform(-math.pi, math.pi))
        out.append((x, y, yaw, cam.render(x, y, yaw)))
    return out


def head_errors(frames, make_tracker):
    """Per frame (position error mm, yaw error deg), each frame by a new tracker (no region
    of interest, no filter from the frame before); NaN where the head was not found."""
    errors = []
    for x, y, yaw, frame in frames:
        r = make_tracker().process(frame, 'colour', 0.0)
        if not r.found:
            errors.append((math.nan, math.nan))
            continue
        dyaw = (r.yaw - yaw + math.pi) % (2 * math.pi) - math.pi
        errors.append((math.hypot(r.x - x, r.y - y) * 1e3, abs(math.degrees(dyaw))))
    return np.array(errors)


def edge_poses(n, seed=1):
    """``n`` head positions within 0.06 .. 0.2 m of a wall, every other one in a corner's
    0.3 m (benchmarks/bench_lens.py's)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        x, y = rng.uniform(0.06, 2.94), rng.uniform(0.06, 1.94)
        edge = min(x, 3 - x, y, 2 - y)
        corner = min(x, 3 - x) < 0.3 and min(y, 2 - y) < 0.3
        if edge <= 0.2 and (corner or len(out) % 2):
            out.append((float(x), float(y)))
    return out


def centre_poses(n, seed=2):
    """``n`` head positions within 0.4 m of the tank's centre."""
    rng = np.random.default_rng(seed)
    return [(1.5 + float(a), 1.0 + float(b)) for a, b in rng.uniform(-0.4, 0.4, (n, 2))]
