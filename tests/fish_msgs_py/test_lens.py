"""The lens model: plumb_bob written out by hand here, its inversion, camera_info and its file."""

import math

import numpy as np
import pytest

from fish_msgs_py.lens import Lens, LensError, calibration_file_data, read_calibration_file

LENS = Lens(1280, 720, 910.0, 768.0, 639.5, 359.5, -0.25, 0.04, 0.002, -0.0015, 0.01)


def plumb_bob(x, y, k1, k2, p1, p2, k3):
    """The distortion of ROS's camera_info docs and OpenCV's, one point at a time."""
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    return (
        x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
        y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
    )


def test_the_distortion_is_plumb_bob_and_undistortion_inverts_it():
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-0.75, 0.75, 500), rng.uniform(-0.45, 0.45, 500)
    truth = np.array([plumb_bob(a, b, *LENS.coefficients) for a, b in zip(x, y, strict=True)])
    xd, yd = LENS.distort(x, y)
    assert np.allclose(np.column_stack([xd, yd]), truth, atol=1e-14)
    xu, yu = LENS.undistort(truth[:, 0], truth[:, 1])
    assert np.max(np.hypot(xu - x, yu - y)) < 1e-12
    # in pixels (the suite's: pixel centres at half integers; K's at integers)
    ideal = np.column_stack([910.0 * x + 640.0, 768.0 * y + 360.0])
    raw = np.column_stack([910.0 * truth[:, 0] + 640.0, 768.0 * truth[:, 1] + 360.0])
    assert np.allclose(LENS.distort_pixels(ideal), raw, atol=1e-9)
    assert np.allclose(LENS.undistort_pixels(raw), ideal, atol=1e-8)
    # a few points (the tracker's centroids) take a path of plain floats: the same answers
    for k in (1, 2, 5):
        assert np.allclose(LENS.distort_pixels(ideal[:k]), raw[:k], atol=1e-9)
        assert np.allclose(LENS.undistort_pixels(raw[:k]), ideal[:k], atol=1e-8)
    assert LENS.undistort_pixels(raw[0]).shape == (2,)


def test_undistortion_agrees_with_opencv():
    cv2 = pytest.importorskip('cv2', reason='the comparison needs opencv-python-headless')
    rng = np.random.default_rng(4)
    raw = np.column_stack([rng.uniform(40, 1240, 300), rng.uniform(30, 690, 300)])
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    ours = LENS.undistort_pixels(raw)
    # OpenCV's pixels have their centres at integers: half a pixel off the suite's
    theirs = cv2.undistortPoints(
        (raw - 0.5).reshape(-1, 1, 2),
        LENS.camera_matrix,
        np.array(LENS.coefficients),
        R=None,
        P=LENS.camera_matrix,
        criteria=criteria,
    ).reshape(-1, 2)
    assert np.max(np.abs(ours - (theirs + 0.5))) < 1e-6


def test_a_point_beyond_the_fold_is_nan_not_a_wrong_point():
    lens = Lens(1280, 720, 640.0, 640.0, 639.5, 359.5, k1=-0.25)
    # r_d = r (1 - 0.25 r^2) peaks at r = 1 / sqrt(0.75): r_d = 0.7698
    assert lens.fold_radius() == pytest.approx(1 / math.sqrt(0.75), abs=1e-3)
    x, _ = lens.undistort(np.array([0.5, 0.76, 0.78]), np.zeros(3))
    assert x[0] == pytest.approx(0.5392, abs=1e-4)  # 0.5392 (1 - 0.25 * 0.5392^2) = 0.5
    assert np.isfinite(x[1]) and x[1] < 1 / math.sqrt(0.75)
    assert np.isnan(x[2])


def test_camera_info_and_its_yaml_file(tmp_path):
    f = LENS.camera_info_fields()
    assert f['k'] == [910.0, 0.0, 639.5, 0.0, 768.0, 359.5, 0.0, 0.0, 1.0]
    assert f['p'][:4] == [910.0, 0.0, 639.5, 0.0] and f['r'][::4] == [1.0, 1.0, 1.0]
    back = Lens.from_camera_info(f['width'], f['height'], f['distortion_model'], f['d'], f['k'])
    assert back == LENS
    path = tmp_path / 'camera.yaml'
    path.write_text(LENS.to_yaml('overhead'))
    assert Lens.from_file(path) == LENS
    text = path.read_text()
    for key in ('image_width: 1280', 'distortion_model: plumb_bob', 'projection_matrix'):
        assert key in text
    # four coefficients (no k3) are plumb_bob too
    four = Lens.from_camera_info(1280, 720, 'plumb_bob', [-0.2, 0.01, 0, 0], f['k'])
    assert four.k1 == -0.2 and four.k3 == 0.0


@pytest.mark.parametrize(
    'args, match',
    [
        ((1280, 720, 'plumb_bob', [0] * 5, [0.0] * 9), 'focal length fx must be > 0 px'),
        ((1280, 720, 'equidistant', [0.1] * 4, [500, 0, 640, 0, 500, 360, 0, 0, 1]), 'plumb_bob'),
        ((1280, 720, 'plumb_bob', [0.1] * 3, [500, 0, 640, 0, 500, 360, 0, 0, 1]), '4 or 5'),
        ((0, 720, 'plumb_bob', [0.1] * 5, [500, 0, 640, 0, 500, 360, 0, 0, 1]), 'size'),
        ((1280, 720, 'plumb_bob', [0.1] * 5, [500, 3, 640, 0, 500, 360, 0, 0, 1]), 'no skew'),
    ],
)
def test_a_camera_info_that_cannot_map_pixels_is_refused(args, match):
    with pytest.raises(LensError, match=match):
        Lens.from_camera_info(*args)


def test_a_bad_calibration_file_is_named(tmp_path):
    path = tmp_path / 'camera.yaml'
    path.write_text('image_width: 1280\ncamera_matrix: {rows: 3, cols: 3, data: [1, 2]}\n')
    with pytest.raises(LensError, match='missing image_height, distortion_coefficients'):
        Lens.from_file(path)
    with pytest.raises(LensError, match='cannot read'):
        Lens.from_file(tmp_path / 'nothing.yaml')


#: A camera_calibration file typed in by hand: its K, D, R and P as ROS writes them.
HAND_FILE = """\
image_width: 640
image_height: 480
camera_name: bench
camera_matrix: {rows: 3, cols: 3, data: [500, 0, 319.5, 0, 510, 239.5, 0, 0, 1]}
distortion_model: plumb_bob
distortion_coefficients: {rows: 1, cols: 5, data: [-0.2, 0.03, 0.001, -0.002, 0]}
rectification_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
projection_matrix: {rows: 3, cols: 4, data: [500, 0, 319.5, 0, 0, 510, 239.5, 0, 0, 0, 1, 0]}
"""


def test_the_one_reader_gives_the_files_fields_and_fills_r_and_p_as_ros_does(tmp_path):
    path = tmp_path / 'camera.yaml'
    path.write_text(HAND_FILE)
    f = read_calibration_file(path)
    assert (f['width'], f['height'], f['camera_name']) == (640, 480, 'bench')
    assert f['k'] == [500, 0, 319.5, 0, 510, 239.5, 0, 0, 1]
    assert f['d'] == [-0.2, 0.03, 0.001, -0.002, 0]
    # bare lists (no rows/cols), and no R nor P: the identity and K beside a zero column
    path.write_text(
        'image_width: 640\nimage_height: 480\n'
        'camera_matrix: [500, 0, 319.5, 0, 510, 239.5, 0, 0, 1]\n'
        'distortion_coefficients: [-0.2, 0.03, 0.001, -0.002]\n'
    )
    f = read_calibration_file(path)
    assert (f['distortion_model'], f['camera_name']) == ('plumb_bob', 'camera')
    assert f['r'] == [1, 0, 0, 0, 1, 0, 0, 0, 1]
    assert f['p'] == [500, 0, 319.5, 0, 0, 510, 239.5, 0, 0, 0, 1, 0]
    lens = Lens.from_file(path)
    assert (lens.fx, lens.fy, lens.cx, lens.cy, lens.k1, lens.k3) == (
        500,
        510,
        319.5,
        239.5,
        -0.2,
        0,
    )


@pytest.mark.parametrize(
    'text, wrong',
    [
        (
            '- 1\n- 2\n',
            'expected a camera_calibration mapping (image_width ...); the file holds a list',
        ),
        ('', 'the file holds nothing'),
        (
            HAND_FILE.replace('cols: 3, data: [500', 'cols: 4, data: [500'),
            'camera_matrix is 3 x 4, a camera_matrix is 3 x 3',
        ),
        (
            HAND_FILE.replace('image_height: 480', 'image_height: 480.5'),
            'image_height must be a whole number of pixels > 0, found 480.5',
        ),
        (
            HAND_FILE.replace('[-0.2, 0.03', '[x, 0.03'),
            "distortion_coefficients.data must hold numbers, found ['x', 0.03",
        ),
        (
            HAND_FILE.replace('0, 1, 0]}', '0, 1]}'),
            'projection_matrix has 11 values, 3 x 4 need 12',
        ),
        (
            HAND_FILE.replace(
                'camera_matrix: {rows: 3, cols: 3, data: [500, 0, 319.5, 0, 510, 239.5, 0, 0, 1]}',
                'camera_matrix: {rows: 3, cols: 3, data: .nan}',
            ),
            'camera_matrix.data must be a list of numbers, found nan',
        ),
        (
            HAND_FILE.replace('data: [500, 0, 319.5', 'data: [.inf, 0, 319.5'),
            'camera_matrix.data must hold finite numbers, found [inf, 0, 319.5',
        ),
    ],
)
def test_a_bad_calibration_file_gets_one_error_naming_file_field_finding_and_remedy(
    tmp_path, text, wrong
):
    path = tmp_path / 'camera.yaml'
    path.write_text(text)
    with pytest.raises(LensError) as info:
        read_calibration_file(path)
    message = str(info.value)
    assert message.startswith(f'camera calibration {path}: ') and '\n' not in message
    assert wrong in message
    with pytest.raises(LensError) as again:
        Lens.from_file(path)
    assert str(again.value) == message


def test_every_problem_of_a_file_is_in_its_one_error(tmp_path):
    path = tmp_path / 'camera.yaml'
    path.write_text('image_width: 0\ncamera_matrix: {rows: 3, cols: 3}\n')
    with pytest.raises(LensError) as info:
        read_calibration_file(path)
    assert str(info.value) == (
        f'camera calibration {path}: missing image_height, distortion_coefficients; '
        'image_width must be a whole number of pixels > 0, found 0; camera_matrix is missing '
        "its data (found {'rows': 3, 'cols': 3}; expected {rows, cols, data}): write it with "
        "fish calibrate camera (or ROS's camera_calibration)"
    )


def test_the_written_mapping_reads_back_field_for_field(tmp_path):
    path = tmp_path / 'camera.yaml'
    path.write_text(LENS.to_yaml(camera_name='overhead'))
    f = read_calibration_file(path)
    written = LENS.camera_info_fields()
    assert {k: f[k] for k in written} == written and f['camera_name'] == 'overhead'
    assert calibration_file_data(**f)['projection_matrix']['cols'] == 4
