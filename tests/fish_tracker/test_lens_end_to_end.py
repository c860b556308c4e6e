"""Issue 24's goal end to end, in process: a wide webcam's lens (k1 = -0.25, 1280 x 720) on
the virtual camera, ``fish calibrate camera`` on its checkerboard views, ``fish calibrate
tank --camera`` on its ArUco frame, then the tracker set up as the node sets it up from the
two files (tests/fish_tracker/lens_rig.py). The truth is what the camera was given: its
lens (k1, and the K it draws with) and the head poses. benchmarks/bench_lens_e2e.py runs
the same chain on more views and frames."""

import re

import numpy as np
import pytest

pytest.importorskip('cv2', reason='the chain needs the camera extra (OpenCV)')

import lens_rig as rig  # noqa: E402

from fish_tracker import calibration as cal  # noqa: E402
from fish_tracker.camera_info import CameraCalibration, load_calibration  # noqa: E402


@pytest.fixture(scope='module')
def chain(tmp_path_factory):
    """camera.yaml and tank.yaml from 10 board views and one marker frame, the printout."""
    frame = rig.marker_frame()
    camera_yaml, tank_yaml, printed = rig.calibrate(
        rig.board_views(10), frame, tmp_path_factory.mktemp('rig')
    )
    return camera_yaml, tank_yaml, printed, frame


@pytest.fixture(scope='module')
def true_lens():
    return rig.camera().lens


def test_fish_calibrate_camera_recovers_k1_within_5_percent_below_03_px(chain, true_lens):
    camera_yaml, _, printed, _ = chain
    c = load_calibration(camera_yaml)
    assert (c.width, c.height) == (rig.W, rig.H)
    assert c.D[0] == pytest.approx(rig.K1, rel=0.05), c.D
    # the camera draws with the K of lens_for (non-square pixels: the tank's 3 x 2 m on
    # 16 : 9); the calibration finds it within a per cent
    assert c.K[0, 0] == pytest.approx(true_lens.fx, rel=0.01)
    assert c.K[1, 1] == pytest.approx(true_lens.fy, rel=0.01)
    assert 'found in 10 of 10 views' in printed
    rms = float(re.search(r'RMS reprojection error ([0-9.]+) px', printed)[1])
    assert rms < 0.3, printed


def test_the_head_at_the_tank_s_edges_and_corners_within_3_mm_through_the_chain(chain):
    camera_yaml, tank_yaml, _, _ = chain
    frames = rig.head_frames(rig.CORNERS + rig.EDGES)
    with_lens = rig.head_errors(frames, lambda: rig.node_tracker(tank_yaml, camera_yaml))
    assert np.isfinite(with_lens).all(), with_lens  # found in every frame
    assert np.median(with_lens[:, 0]) <= 3.0, with_lens[:, 0]
    assert np.max(with_lens[:, 0]) <= 5.0, with_lens[:, 0]
    assert np.median(with_lens[:, 1]) <= 1.0, with_lens[:, 1]  # yaw, deg
    # the tank file's points straight into a plain homography (no camera_info): the barrel
    # distortion moves the head by centimetres, and at the corners the two markers come out
    # too close together to be a pair (lost: counted as infinitely wrong)
    bare = rig.head_errors(frames, lambda: rig.node_tracker(tank_yaml))
    assert np.median(np.nan_to_num(bare[:, 0], nan=np.inf)) > 10.0, bare[:, 0]
    # in the middle of the image both are right
    (centre,) = rig.head_errors(
        rig.head_frames(rig.CENTRE), lambda: rig.node_tracker(tank_yaml, camera_yaml)
    )
    assert centre[0] <= 1.0, centre


def test_the_tank_markers_centres_are_found_where_the_lens_puts_them(chain, true_lens):
    # with the true lens, each marker's raw-image centre (the tank file's raw_image_points,
    # what the tracker fits) is the camera's own projection of the marker's centre: its
    # diagonals crossed in the pinhole image, not in the raw one, where the lens bends them
    # (crossed in the raw image: 0.2 to 0.54 px off at all but the middle marker)
    frame = chain[3]
    lens = CameraCalibration(rig.W, rig.H, true_lens.camera_matrix, true_lens.coefficients)
    layout = cal.MarkerLayout(dict(rig.MARKERS), rig.MARKER_M, [])
    result = cal.calibrate_tank(frame, layout, lens)
    assert sorted(result.labels) == sorted(f'marker {i}' for i in rig.MARKERS)
    cam = rig.camera()
    centres = np.column_stack([result.tank_points, np.zeros(len(result.tank_points))])
    truth = cam.project(centres) - 0.5  # the suite's pixel centres to OpenCV's
    offsets = np.linalg.norm(result.raw_image_points - truth, axis=1)
    assert offsets.max() < 0.15, offsets
    assert result.residuals_mm.max() < 0.5, result.residuals_mm


def test_with_the_true_lens_in_both_files_the_chain_adds_nothing(chain, tmp_path):
    # camera.yaml of the camera's own lens, then fish calibrate tank with it: what is left
    # is the chain's own error (pixel conventions, which points the tracker fits, one
    # undistortion): a tenth of a millimetre; half a pixel anywhere would be a millimetre
    camera_yaml = rig.true_camera_yaml(tmp_path / 'true.yaml')
    tank_yaml, _ = rig.calibrate_tank(chain[3], camera_yaml, tmp_path)
    frames = rig.head_frames(rig.CORNERS + rig.EDGES + rig.CENTRE)
    errors = rig.head_errors(frames, lambda: rig.node_tracker(tank_yaml, camera_yaml))
    assert np.max(errors[:, 0]) < 0.5, errors[:, 0]
