"""The virtual camera's lens, targets and body, against projections worked out here.

A tank point (x, y, z) is seen by a pinhole ``Z`` above the tank's centre, looking down with
the image's u along the tank's x and v against its y: normalised coordinates
``xn = (x - 1.5) / (Z - z)``, ``yn = (1.0 - y) / (Z - z)``, then plumb_bob (written out
below), then ``u = fx xd + cx + 0.5`` (the suite's pixel centres are at half integers, K's at
integers). Only K is taken from the camera (it is what its camera_info publishes).
"""

import math

import numpy as np
import pytest
from scipy import ndimage

from fish_dynamics_sim.camera import CameraConfig, VirtualCamera
from fish_dynamics_sim.errors import CameraError
from fish_msgs_py.robot import PROTOTYPE

W, H, Z = 1280, 720, 2.0
D = dict(k1=-0.25, k2=0.02, p1=0.001, p2=-0.002)


def project(cam, x, y, z=0.0):
    """(u, v) of a tank point through the camera's K and the plumb_bob formula by hand."""
    k1, k2, p1, p2 = D['k1'], D['k2'], D['p1'], D['p2']
    xn, yn = (x - 1.5) / (Z - z), (1.0 - y) / (Z - z)
    r2 = xn * xn + yn * yn
    radial = 1 + k1 * r2 + k2 * r2 * r2
    xd = xn * radial + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
    yd = yn * radial + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
    lens = cam.lens
    return lens.fx * xd + lens.cx + 0.5, lens.fy * yd + lens.cy + 0.5


def red_centroid(frame, near, reach=25):
    """The centroid of the red pixels (weighted by redness) within ``reach`` px of ``near``."""
    u0, v0 = int(near[0]) - reach, int(near[1]) - reach
    patch = frame[v0 : v0 + 2 * reach, u0 : u0 + 2 * reach].astype(float)
    red = np.clip(patch[..., 0] - 0.5 * (patch[..., 1] + patch[..., 2]) - 20, 0, None)
    labels, _ = ndimage.label(red > 0)
    vv, uu = np.mgrid[0 : 2 * reach, 0 : 2 * reach]
    return (
        u0 + 0.5 + (red * uu).sum() / red.sum(),
        v0 + 0.5 + (red * vv).sum() / red.sum(),
    )


def lens_camera(**kwargs):
    return VirtualCamera(CameraConfig(width=W, height=H, camera_height_m=Z, **D, **kwargs), rng=0)


POINTS = [(0.1, 0.1), (2.9, 1.9), (1.5, 1.9), (0.12, 1.0), (1.6, 1.1)]


def test_markers_are_drawn_where_the_plumb_bob_formula_puts_them():
    cam = lens_camera(distractors=[(x, y, 'front') for x, y in POINTS])
    frame = cam.render(-1.0, -1.0, 0.0)  # the fish off the tank: only the red discs
    for x, y in POINTS:
        u, v = project(cam, x, y)
        cu, cv = red_centroid(frame, (u, v))
        # a 24 mm disc is not a point, but its centroid moves by far less than 0.1 px here
        assert math.hypot(cu - u, cv - v) < 0.15, (x, y)
        # and the lens matters there: the pinhole's pixel is far away (but at the centre)
        pinhole = (cam.lens.fx * (x - 1.5) / Z + 640, cam.lens.fy * (1.0 - y) / Z + 360)
        if abs(x - 1.5) > 1:
            assert math.hypot(u - pinhole[0], v - pinhole[1]) > 20


def test_without_a_lens_the_camera_info_is_the_pinhole_of_the_old_mapping():
    cam = VirtualCamera(CameraConfig(width=W, height=H))
    # 1.5 m above the 3 x 2 m tank that spans the image: fx = 1280 * 1.5 / 3, fy = 720 * 1.5 / 2
    assert (cam.lens.fx, cam.lens.fy, cam.lens.cx, cam.lens.cy) == (640.0, 540.0, 639.5, 359.5)
    assert not cam.lens.distorted
    assert cam.to_pixels(1.5, 0.5) == (640.0, 540.0)


def test_a_lens_that_folds_inside_the_tank_is_refused_with_the_height_to_use():
    # k1 = -0.25 folds at r = 1.155; the tank's corners from 1.5 m are at r = 1.80 / 1.5 = 1.20
    with pytest.raises(CameraError, match='raise camera_height_m to at least 1.6'):
        VirtualCamera(CameraConfig(k1=-0.25, camera_height_m=1.5))


def test_vignetting_darkens_the_corners_by_its_fraction():
    cam = VirtualCamera(CameraConfig(width=W, height=H, vignetting=0.4))
    frame = cam.render(-1, -1, 0).astype(float)
    water = np.array(cam.config.water_rgb, dtype=float)
    assert np.allclose(frame[H // 2, W // 2], water, atol=1)
    # the corner pixel's centre is at rho^2 = ((639.5 / 640)^2 + (359.5 / 360)^2) / 2
    rho2 = ((639.5 / 640) ** 2 + (359.5 / 360) ** 2) / 2
    assert np.allclose(frame[0, 0], water * (1 - 0.4 * rho2), atol=1)


def test_the_checkerboard_s_corners_are_where_the_projection_puts_them():
    cv2 = pytest.importorskip('cv2', reason='finding the corners needs opencv-python-headless')
    # 9 x 6 inner corners of 0.12 m at (1.0, 1.1), tilted 25 deg about its x axis (+y raised)
    cam = lens_camera(board='checkerboard:9x6:0.12:1.0:1.1:0:25')
    grey = cv2.cvtColor(cam.render(-1, -1, 0), cv2.COLOR_RGB2GRAY)
    found, corners = cv2.findChessboardCorners(grey, (9, 6))
    assert found
    corners = cv2.cornerSubPix(
        grey,
        corners,
        (5, 5),
        (-1, -1),
        (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4),
    ).reshape(-1, 2)
    t = math.radians(25)
    truth = []  # row by row; OpenCV's order may start at another corner: nearest corners
    for j in range(6):
        for i in range(9):
            a, b = (i - 4) * 0.12, (j - 2.5) * 0.12
            truth.append(project(cam, 1.0 + a, 1.1 + b * math.cos(t), b * math.sin(t)))
    # OpenCV's corners have pixel centres at integers
    gaps = np.hypot(*(corners[None, :, :] + 0.5 - np.array(truth)[:, None, :]).transpose(2, 0, 1))
    assert np.all(np.sort(gaps, axis=1)[:, 1] > 20)  # each corner's nearest one is its own
    assert np.max(gaps.min(axis=1)) < 0.25, np.max(gaps.min(axis=1))


def test_aruco_markers_are_found_with_their_ids_where_the_projection_puts_them():
    cv2 = pytest.importorskip('cv2', reason='ArUco markers need opencv-python-headless')
    markers = ((3, 2.6, 0.4, 0.16), (7, 0.3, 1.7, 0.16), (11, 1.5, 1.0, 0.12))
    cam = lens_camera(aruco=markers)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), params
    )
    corners, ids, _ = detector.detectMarkers(cam.render(-1, -1, 0))
    assert sorted(ids.ravel().tolist()) == [3, 7, 11]
    for c, marker_id in zip(corners, ids.ravel(), strict=True):
        _, x, y, side = next(m for m in markers if m[0] == marker_id)
        # ArUco's first corner is the marker's top-left: tank (x - side/2, y + side/2)
        want = [
            project(cam, x + sx * side / 2, y + sy * side / 2)
            for sx, sy in ((-1, 1), (1, 1), (1, -1), (-1, -1))
        ]
        assert np.max(np.hypot(*(c.reshape(4, 2) + 0.5 - np.array(want)).T)) < 0.6


def test_the_body_is_drawn_at_the_robot_file_s_widths_narrowing_to_the_tail():
    cam = VirtualCamera(CameraConfig(width=W, height=H, body_points=PROTOTYPE.body_markers.points))
    x, y, yaw = 1.5, 1.0, 0.0  # heading +x: the body lies along -x from the head
    frame = cam.render(x, y, yaw, [0.0] * 5)
    grey = list(cam.config.fish_rgb)

    def at(px, py):
        return frame[int((2.0 - py) * H / 2), int(px * W / 3)].tolist()

    # joint_1 at x - 0.0575, then links of 0.08 m: link_2 runs from 1.3625 to 1.2825 m
    assert at(1.32, 1.0) == grey and at(1.32, 1.0 + 0.03) == grey  # 40 mm half-width
    assert at(1.32, 1.0 + 0.05) == list(cam.config.water_rgb)
    # the tail (5 mm half-width) from joint_5 (1.1225 m) to the tip (1.0125 m)
    assert at(1.06, 1.0 + 0.001) == grey  # the pixel spans y = 1.0 .. 1.0028
    assert at(1.06, 1.0 + 0.012) == list(cam.config.water_rgb)
    # without body markers, no body
    plain = VirtualCamera(CameraConfig(width=W, height=H)).render(x, y, yaw, [0.0] * 5)
    assert plain[int(1.0 * H / 2), int(1.32 * W / 3)].tolist() == list(cam.config.water_rgb)


def test_bad_targets_are_refused():
    with pytest.raises(CameraError, match='checkerboard:COLSxROWS:SQUARE_M'):
        VirtualCamera(CameraConfig(board='chessboard:9x6:0.1'))
    with pytest.raises(CameraError, match='id 0..49 of DICT_4X4_50'):
        VirtualCamera(CameraConfig(aruco=((60, 1.0, 1.0, 0.1),)))


def test_cameras_of_one_lens_share_one_read_only_ray_table():
    # the table is seconds of Newton's method at 1280 x 720: a second camera of the same
    # size, height and lens (another board, another seed) reuses it; another lens does not
    def small(**kwargs):
        return VirtualCamera(CameraConfig(width=160, height=90, camera_height_m=Z, **kwargs))

    a, b = small(**D), small(**D, board='checkerboard:4x3:0.1', noise_sigma=1.0)
    assert a._table is b._table
    assert not any(t.flags.writeable for t in (*a._table[:3], *a._table[3], a._table[4]))
    other = small(**{**D, 'k1': -0.2})
    assert other._table is not a._table
    assert not np.allclose(other._table[0], a._table[0])
