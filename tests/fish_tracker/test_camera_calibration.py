"""Camera and tank calibration on views drawn through a known lens (tests/fish_tracker/
synthetic_views.py): k1 = -0.25 on 1280 x 720, as a wide webcam. The truths are the
renderer's own K, D and the poses; nothing expected is computed by the code under test."""

import numpy as np
import pytest

cv2 = pytest.importorskip('cv2', reason='calibration needs the camera extra (OpenCV)')

from synthetic_views import (  # noqa: E402
    Renderer,
    camera,
    charuco_image,
    checkerboard_image,
    poses,
)

from fish_tracker import calibration as cal  # noqa: E402
from fish_tracker.camera_info import CameraCalibration  # noqa: E402
from fish_tracker.errors import TrackerError  # noqa: E402

K, D, SIZE = camera()
PX_PER_M = 4000


@pytest.fixture(scope='module')
def renderer():
    return Renderer(K, D, SIZE)


@pytest.fixture(scope='module')
def checker_views(renderer):
    board = cal.Board.parse('checkerboard:9x6:0.03')
    flat, origin = checkerboard_image(9, 6, 0.03, PX_PER_M)
    views = [
        (f'view{i}', renderer.view(flat, PX_PER_M, origin, r, t))
        for i, (r, t) in enumerate(poses(K, SIZE, (8 * 0.03, 5 * 0.03), n=12))
    ]
    return board, views


@pytest.fixture(scope='module')
def checker_result(checker_views):
    board, views = checker_views
    return cal.calibrate_camera(views, board)


def test_a_checkerboard_through_a_k1_of_minus_025_gives_k1_within_5_percent(checker_result):
    c = checker_result.calibration
    assert (c.width, c.height) == SIZE
    assert c.D[0] == pytest.approx(D[0], rel=0.05)
    assert checker_result.rms_px < 0.3
    assert c.K[0, 0] == pytest.approx(K[0, 0], rel=0.01)
    assert c.K[1, 1] == pytest.approx(K[1, 1], rel=0.01)
    assert c.K[:2, 2] == pytest.approx(K[:2, 2], abs=3.0)
    assert len(checker_result.view_errors_px) == 12 and checker_result.skipped == []
    assert max(checker_result.view_errors_px.values()) < 0.5
    # the per-view errors are the reprojection over each view's 54 corners: their mean
    # square, weighted equally, is the overall RMS's square
    squares = np.array(list(checker_result.view_errors_px.values())) ** 2
    assert np.sqrt(squares.mean()) == pytest.approx(checker_result.rms_px, rel=1e-3)
    assert checker_result.coverage >= 0.5


def test_a_charuco_board_through_the_same_lens(renderer):
    board = cal.Board.parse('charuco:7x5:0.04:0.03')
    flat, origin = charuco_image(board.charuco(), PX_PER_M)
    views = [
        (f'v{i}', renderer.view(flat, PX_PER_M, origin, r, t))
        for i, (r, t) in enumerate(poses(K, SIZE, (7 * 0.04, 5 * 0.04), n=10, seed=8))
    ]
    result = cal.calibrate_camera(views, board)
    assert result.calibration.D[0] == pytest.approx(D[0], rel=0.05)
    assert result.rms_px < 0.3
    assert result.calibration.K[0, 0] == pytest.approx(K[0, 0], rel=0.01)


def test_boards_are_parsed_or_refused_with_the_form_to_give():
    assert cal.Board.parse('checkerboard:9x6:0.025') == cal.Board('checkerboard', 9, 6, 0.025)
    assert cal.Board.parse('charuco:7x5:0.04:0.03').marker_m == 0.03
    for bad, reason in (
        ('checker:9x6:0.02', 'is not understood'),
        ('checkerboard:9x6', 'is not understood'),
        ('checkerboard:9by6:0.02', 'is not understood'),
        ('checkerboard:1x6:0.02', 'needs at least 2 x 2 inner corners, received 1 x 6'),
        ('checkerboard:9x6:-1', 'must be > 0'),
        ('charuco:7x5:0.03:0.04', 'the marker (0.04 m) must be smaller than the square'),
    ):
        with pytest.raises(
            cal.CalibrationError, match=reason.replace('(', r'\(').replace(')', r'\)')
        ):
            cal.Board.parse(bad)


def test_a_board_never_found_too_few_views_or_too_little_coverage_is_refused(checker_views):
    board, views = checker_views
    blank = [(f'b{i}', np.full((720, 1280, 3), 90, np.uint8)) for i in range(3)]
    with pytest.raises(cal.CalibrationError, match='found in none of the 3 views: check --board'):
        cal.calibrate_camera(blank, board)
    with pytest.raises(cal.CalibrationError, match='found in 3 of 6 views, 8 are needed'):
        cal.calibrate_camera(views[:3] + blank, board)
    # two views whose board is near the image's centre (poses 4 and 9 of the spread)
    centred = [views[i] for i in (4, 9)]
    with pytest.raises(cal.CalibrationError, match=r'the views cover \d+% of the image, 50%'):
        cal.calibrate_camera(centred, board, min_views=2)
    with pytest.raises(cal.CalibrationError, match='is 640 x 480 px, the views before it 1280'):
        cal.calibrate_camera([views[0], ('small', np.zeros((480, 640, 3), np.uint8))], board)


def test_coverage_counts_the_cells_with_a_corner():
    # one point in each of 12 of the 48 cells of an 8 x 6 grid over 800 x 600
    points = [np.array([[50 + 100 * i, 50 + 100 * j]]) for i in range(4) for j in range(3)]
    assert cal.coverage(points, (800, 600)) == 12 / 48


# --- the tank ---------------------------------------------------------------------------

TANK_PX_PER_M = 1000
MARKERS = {
    0: (0.25, 0.25),
    1: (2.75, 0.25),
    2: (2.75, 1.75),
    3: (0.25, 1.75),
    4: (1.5, 0.3),
    7: (1.5, 1.7),
}
MARKER_M = 0.12
HEIGHT_M = 2.05
#: The camera looks straight down: tank x to the image's right, tank y up the image.
TANK_POSE = (np.array([np.pi, 0.0, 0.0]), np.array([-1.5, 1.0, HEIGHT_M]))


def tank_floor():
    """The tank's floor seen from above, flat: grey, the markers on white squares. Its rows
    run along +y, so a marker is drawn flipped to read right from the camera above."""
    cv2_dict = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    floor = np.full((2 * TANK_PX_PER_M, 3 * TANK_PX_PER_M), 170, np.uint8)
    side = int(MARKER_M * TANK_PX_PER_M)
    for marker_id, (x, y) in MARKERS.items():
        c, r = int(x * TANK_PX_PER_M), int(y * TANK_PX_PER_M)
        pad = side // 2 + side // 4
        floor[r - pad : r + pad, c - pad : c + pad] = 255
        marker = np.flipud(cv2.aruco.generateImageMarker(cv2_dict, marker_id, side))
        floor[r - side // 2 : r + side // 2, c - side // 2 : c + side // 2] = marker
    return floor


@pytest.fixture(scope='module')
def tank_view(renderer):
    # pixel (c, r) of the floor spans [c, c + 1) / px_per_m: its centre at (c + 0.5) / px_per_m
    origin = (0.5 / TANK_PX_PER_M, 0.5 / TANK_PX_PER_M)
    return renderer.view(tank_floor(), TANK_PX_PER_M, origin, *TANK_POSE, background=60)


def layout():
    return cal.MarkerLayout(dict(MARKERS), MARKER_M, [])


def grid_error_mm(result, calibration, renderer):
    """The homography's error at a grid over the whole tank (edges and corners included):
    each tank point drawn through the true lens, undistorted as the result was, mapped."""
    from fish_tracker.homography import Homography

    xs, ys = np.meshgrid(np.linspace(0.05, 2.95, 15), np.linspace(0.05, 1.95, 10))
    truth = np.column_stack([xs.ravel(), ys.ravel()])
    pixels = renderer.project(truth, *TANK_POSE)
    if calibration is not None:
        pixels = cal.undistort_points(pixels, calibration)
    mapped = Homography(result.matrix).to_tank(pixels)
    return np.linalg.norm(mapped - truth, axis=1) * 1e3


def test_the_tank_markers_through_the_calibrated_lens_give_the_homography_within_a_mm(
    tank_view, checker_result, renderer
):
    calibration = checker_result.calibration  # the chain: the lens as calibrated above
    result = cal.calibrate_tank(tank_view, layout(), calibration, 'camera.yaml')
    assert sorted(result.labels) == sorted(f'marker {i}' for i in MARKERS)
    assert result.missing == []
    assert np.all(result.residuals_mm < 1.0), result.residuals_mm
    errors = grid_error_mm(result, calibration, renderer)
    # the tank's corners lie beyond the board views' 71 % coverage, where the fitted lens
    # (k1 0.7 % off, k2 7 %) is extrapolated: 0.44 mm median, 3.45 mm at worst
    # (bench_calibration)
    assert np.median(errors) < 1.5 and errors.max() < 5.0, (np.median(errors), errors.max())
    # without the lens model the same markers cannot lie on one homography: the barrel
    # distortion shows as millimetres at the markers and centimetres at the tank's corners
    bare = cal.calibrate_tank(tank_view, layout())
    assert bare.residuals_mm.max() > 5.0
    assert grid_error_mm(bare, None, renderer).max() > 30.0


def test_undistorting_points_at_the_image_s_edges_gives_the_pinhole_pixels_back():
    # tank points near the walls and corners through the true camera (cv2.projectPoints)
    # with the lens and without it: undistorting the first gives the second, to 1e-6 px
    # (cv2.undistortPoints's default 5 iterations: 0.11 px off here)
    xs, ys = np.meshgrid(np.linspace(0.05, 2.95, 12), np.linspace(0.05, 1.95, 8))
    tank = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
    rvec, tvec = TANK_POSE
    raw, _ = cv2.projectPoints(tank, rvec, tvec, K, D)
    pinhole, _ = cv2.projectPoints(tank, rvec, tvec, K, np.zeros(5))
    raw, pinhole = raw.reshape(-1, 2), pinhole.reshape(-1, 2)
    inside = (raw[:, 0] > 0) & (raw[:, 0] < SIZE[0]) & (raw[:, 1] > 0) & (raw[:, 1] < SIZE[1])
    assert inside.all()
    got = cal.undistort_points(raw, CameraCalibration(SIZE[0], SIZE[1], K, D))
    assert np.abs(got - pinhole).max() < 1e-6, np.abs(got - pinhole).max()


def test_hand_pairs_and_too_few_points(tank_view, renderer):
    truth = np.array([(0.5, 0.5), (2.5, 0.5), (2.5, 1.5), (0.5, 1.5), (1.5, 1.0)])
    pixels = renderer.project(truth, *TANK_POSE)
    true_lens = CameraCalibration(SIZE[0], SIZE[1], K, D)
    pairs = [(tuple(p), tuple(t)) for p, t in zip(pixels, truth, strict=True)]
    result = cal.calibrate_tank(tank_view, cal.MarkerLayout({}, MARKER_M, pairs), true_lens)
    assert np.all(result.residuals_mm < 0.01)  # exact pixels of the true lens
    two = cal.MarkerLayout({0: MARKERS[0], 1: MARKERS[1], 40: (1.0, 1.0)}, MARKER_M, [])
    with pytest.raises(
        cal.CalibrationError, match=r'2 reference points, a homography needs 4 .* missing \[40\]'
    ):
        cal.calibrate_tank(tank_view, two)
    small = CameraCalibration(640, 480, K, D)
    with pytest.raises(TrackerError, match='is for 640 x 480 px, the camera gives 1280 x 720'):
        cal.calibrate_tank(tank_view, layout(), small)


def test_the_tank_file_feeds_the_tracker_and_conflicts_with_points(tmp_path, tank_view):
    from fish_tracker.node import PARAMETERS, config_from_parameters

    result = cal.calibrate_tank(tank_view, layout())
    path = cal.write_tank(result, tmp_path / 'tank.yaml')
    params = {name: default for name, (default, _, _) in PARAMETERS.items()}
    params.update(marker_distance_m=0.04, marker_radius_m=0.005, tank_length_m=3.0)
    params.update(tank_width_m=2.0, calibration_file=str(path))
    config = config_from_parameters(params)
    # the points as found in the raw frame (the tracker undistorts them with its own lens),
    # in the tracker's pixels: OpenCV's centre of a pixel is at its index, the tracker's at
    # index + 0.5
    assert np.allclose(config.image_points, np.asarray(result.raw_image_points) + 0.5)
    assert np.allclose(config.tank_points, [MARKERS[int(lb.split()[1])] for lb in result.labels])
    params['image_points'] = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0]
    with pytest.raises(TrackerError, match=r'calibration_file \(.*\) and image_points/tank_'):
        config_from_parameters(params)
    (tmp_path / 'other.yaml').write_text('image_width: 640\n')
    params['image_points'] = [0.0]
    params['calibration_file'] = str(tmp_path / 'other.yaml')
    with pytest.raises(TrackerError, match='is not a tank calibration'):
        config_from_parameters(params)


def test_the_marker_sheet_prints_a_marker_at_its_true_size(tmp_path):
    path = cal.write_marker_sheet(layout(), tmp_path / 'sheet.png', dpi=200)
    from PIL import Image

    with Image.open(path) as im:
        dpi = im.info['dpi']
        sheet = np.asarray(im.convert('L'))
    assert dpi[0] == pytest.approx(200, abs=0.1)
    found = cal.find_markers(cv2.cvtColor(sheet, cv2.COLOR_GRAY2BGR))
    assert sorted(found) == sorted(MARKERS)
    side_px = np.linalg.norm(found[0][1] - found[0][0])
    assert side_px / 200 * 25.4 == pytest.approx(MARKER_M * 1e3, abs=0.5)  # mm on paper
    assert (
        cal.write_marker_sheet(layout(), tmp_path / 'sheet.pdf', dpi=72).read_bytes()[:5]
        == b'%PDF-'
    )


# --- the command line -------------------------------------------------------------------


def _write_bag(path, views):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/camera/image_raw', 'sensor_msgs/msg/Image', typestore=ts)
        for i, (_, bgr) in enumerate(views):
            rgb = np.ascontiguousarray(bgr[:, :, ::-1])
            msg = T['sensor_msgs/msg/Image'](
                header=T['std_msgs/msg/Header'](
                    stamp=T['builtin_interfaces/msg/Time'](sec=i, nanosec=0), frame_id='camera'
                ),
                height=rgb.shape[0],
                width=rgb.shape[1],
                encoding='rgb8',
                is_bigendian=0,
                step=rgb.shape[1] * 3,
                data=rgb.reshape(-1),
            )
            w.write(conn, i * 10**9, ts.serialize_cdr(msg, 'sensor_msgs/msg/Image'))
    return path


def test_fish_calibrate_camera_from_images_and_from_a_bag(tmp_path, checker_views, capsys):
    from fish_bringup.cli import main
    from fish_tracker.camera_info import load_calibration

    board, views = checker_views
    folder = tmp_path / 'views'
    folder.mkdir()
    for name, image in views:
        cv2.imwrite(str(folder / f'{name}.png'), image)
    out = tmp_path / 'camera.yaml'
    argv = ['calibrate', 'camera', str(folder), '--board', 'checkerboard:9x6:0.03']
    assert main([*argv, '-o', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'found in 12 of 12 views' in printed and 'view0.png: ' in printed
    assert 'RMS reprojection error 0.' in printed and 'coverage ' in printed
    from_images = load_calibration(out)
    assert from_images.D[0] == pytest.approx(D[0], rel=0.05)
    assert (out.with_suffix('.png')).stat().st_size > 10_000  # the figure
    # the same frames in a bag give the same pixels, so the same calibration
    bag = _write_bag(tmp_path / 'bag', views)
    out2 = tmp_path / 'from_bag.yaml'
    argv[2] = str(bag)
    assert main([*argv, '-o', str(out2), '--every', '1']) == 0
    assert np.allclose(load_calibration(out2).K, from_images.K)
    # never found: one line, exit 2
    blank = tmp_path / 'blank'
    blank.mkdir()
    for i in range(2):
        cv2.imwrite(str(blank / f'{i}.png'), np.full((720, 1280, 3), 90, np.uint8))
    argv[2] = str(blank)
    assert main([*argv, '-o', str(tmp_path / 'x.yaml')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'found in none of the 2 views' in err


def test_fish_calibrate_tank_writes_the_tracker_file_and_prints_residuals(
    tmp_path, tank_view, checker_result, capsys
):
    import yaml

    from fish_bringup.cli import main
    from fish_tracker.camera_info import write_calibration

    frame = tmp_path / 'frame.png'
    cv2.imwrite(str(frame), tank_view)
    markers = tmp_path / 'markers.yaml'
    markers.write_text(
        yaml.safe_dump(
            {'marker_size_m': MARKER_M, 'markers': {k: list(v) for k, v in MARKERS.items()}}
        )
    )
    camera = write_calibration(checker_result.calibration, tmp_path / 'camera.yaml')
    out = tmp_path / 'tank.yaml'
    argv = ['calibrate', 'tank', str(frame), '--markers', str(markers), '-o', str(out)]
    assert main([*argv, '--camera', str(camera)]) == 0
    printed = capsys.readouterr().out
    assert 'marker 0 at x 0.250, y 0.250 m: residual 0.' in printed
    assert f'undistorted with {camera}' in printed
    tank = cal.load_tank(out)
    assert tank.undistorted and len(tank.image_points) == len(MARKERS)
    sheet = tmp_path / 'sheet.png'
    assert (
        main(
            [
                'calibrate',
                'tank',
                '--print-markers',
                '--markers',
                str(markers),
                '-o',
                str(sheet),
                '--dpi',
                '100',
            ]
        )
        == 0
    )
    assert sorted(cal.find_markers(cv2.imread(str(sheet)))) == sorted(MARKERS)
    small = write_calibration(CameraCalibration(640, 480, K, D), tmp_path / 'small.yaml')
    assert main([*argv, '--camera', str(small)]) == 2
    err = capsys.readouterr().err
    assert 'is for 640 x 480 px, the camera gives 1280 x 720' in err and err.count('\n') == 1
