"""Calibrating the real camera and the tank: a lens from board views, a homography from
markers (OpenCV's calib3d and aruco; no ROS).

``fish calibrate camera`` (:func:`calibrate_camera`) finds a checkerboard or a ChArUco board
in many views, fits the pinhole and plumb_bob distortion (k1, k2, p1, p2; k3 with
``fit_k3``) with :func:`cv2.calibrateCamera`, and reports the RMS reprojection error, the
error of each view and how much of the image the views cover; too few views or too little
coverage are refused with the reason. ``fish calibrate tank`` (:func:`calibrate_tank`)
finds ArUco markers (``DICT_4X4_50``) laid at known tank positions, or takes pixel/tank
pairs, undistorts the points with the camera's calibration, and fits the homography from
(undistorted) pixels to tank metres, with each point's residual in mm.

Board specifications (``--board``): ``checkerboard:COLSxROWS:SQUARE_M`` counts the
board's *inner corners* (as ROS's camera_calibration ``--size`` does: a board of 10 x 7
squares is ``9x6``); ``charuco:COLSxROWS:SQUARE_M:MARKER_M`` counts its *squares* (as
OpenCV's ``CharucoBoard``), with the ArUco markers of ``DICT_4X4_50`` in the white squares.
"""

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import yaml

from fish_msgs_py.yaml_file import read_yaml, read_yaml_mapping
from fish_tracker.camera_info import CameraCalibration
from fish_tracker.errors import TrackerError

#: Views with a board found that a camera calibration needs, at least (by default).
MIN_VIEWS = 8
#: Fraction of the image's cells (a COVERAGE_GRID) with a board corner in some view needed.
MIN_COVERAGE = 0.5
COVERAGE_GRID = (8, 6)
#: The ArUco dictionary of the tank markers and of ChArUco boards.
DICTIONARY = 'DICT_4X4_50'
#: The fewest ChArUco corners a view must show to be used.
MIN_CHARUCO_CORNERS = 6


class CalibrationError(TrackerError):
    """A calibration that cannot be made: bad input, a board never found, too few views."""


def cv2_module():
    """OpenCV, or a CalibrationError saying how to install it."""
    try:
        import cv2
    except ImportError:
        raise CalibrationError(
            'calibration needs OpenCV: pip install opencv-python-headless (or the '
            "robofish 'camera' extra)"
        ) from None
    return cv2


# --- boards ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Board:
    """A calibration board: ``kind`` checkerboard (cols x rows inner corners) or charuco
    (cols x rows squares), its square and marker sizes, m."""

    kind: str
    cols: int
    rows: int
    square_m: float
    marker_m: float = 0.0

    @classmethod
    def parse(cls, text):
        """The board of ``checkerboard:9x6:0.025`` or ``charuco:7x5:0.04:0.03``."""
        usage = (
            'give --board checkerboard:COLSxROWS:SQUARE_M (inner corners, e.g. '
            'checkerboard:9x6:0.025) or charuco:COLSxROWS:SQUARE_M:MARKER_M (squares, e.g. '
            'charuco:7x5:0.04:0.03)'
        )
        parts = str(text).strip().split(':')
        kind = parts[0].lower()
        n = {'checkerboard': 3, 'charuco': 4}.get(kind)
        size = re.fullmatch(r'(\d+)x(\d+)', parts[1].lower()) if len(parts) > 1 else None
        if n is None or len(parts) != n or size is None:
            raise CalibrationError(f'board {text!r} is not understood: {usage}')
        try:
            lengths = [float(v) for v in parts[2:]]
        except ValueError:
            raise CalibrationError(f'board {text!r}: sizes must be numbers (m); {usage}') from None
        cols, rows = int(size[1]), int(size[2])
        low = 2 if kind == 'checkerboard' else 3
        if cols < low or rows < low:
            raise CalibrationError(
                f'board {text!r}: a {kind} needs at least {low} x {low} '
                f'{"inner corners" if kind == "checkerboard" else "squares"}, received '
                f'{cols} x {rows}'
            )
        if not all(math.isfinite(v) and 0 < v < 10 for v in lengths):
            raise CalibrationError(f'board {text!r}: sizes must be > 0 and < 10 m; {usage}')
        if kind == 'charuco' and lengths[1] >= lengths[0]:
            raise CalibrationError(
                f'board {text!r}: the marker ({lengths[1]:g} m) must be smaller than the '
                f'square ({lengths[0]:g} m)'
            )
        return cls(kind, cols, rows, *lengths)

    def object_points(self):
        """(N, 3) board-frame corners, m, in the order the detector gives them
        (checkerboard; ChArUco corners are indexed by their ids)."""
        if self.kind == 'checkerboard':
            grid = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2)
        else:
            grid = np.mgrid[1 : self.cols, 1 : self.rows].T.reshape(-1, 2)
        return np.column_stack([grid * self.square_m, np.zeros(len(grid))]).astype(np.float32)

    def charuco(self):
        """OpenCV's CharucoBoard of this board."""
        cv2 = cv2_module()
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
        return cv2.aruco.CharucoBoard(
            (self.cols, self.rows), self.square_m, self.marker_m, dictionary
        )

    def __str__(self):
        if self.kind == 'checkerboard':
            return f'checkerboard of {self.cols} x {self.rows} inner corners, {self.square_m} m'
        return (
            f'ChArUco board of {self.cols} x {self.rows} squares, {self.square_m} m, markers '
            f'{self.marker_m} m'
        )


def _gray(image):
    cv2 = cv2_module()
    image = np.asarray(image)
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image


def find_board(board, image):
    """(image points (N, 2), object points (N, 3)) of ``board`` in ``image`` (BGR or mono),
    corners refined to sub-pixel; None when it is not found."""
    cv2 = cv2_module()
    gray = _gray(image)
    if board.kind == 'checkerboard':
        found, corners = cv2.findChessboardCornersSB(
            gray, (board.cols, board.rows), flags=cv2.CALIB_CB_ACCURACY
        )
        if not found:
            found, corners = cv2.findChessboardCorners(
                gray,
                (board.cols, board.rows),
                flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE,
            )
            if not found:
                return None
            criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
            corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria)
        return corners.reshape(-1, 2).astype(np.float64), board.object_points()
    detector = cv2.aruco.CharucoDetector(board.charuco())
    corners, ids, _, _ = detector.detectBoard(gray)
    if ids is None or len(ids) < MIN_CHARUCO_CORNERS:
        return None
    ids = ids.reshape(-1)
    return corners.reshape(-1, 2).astype(np.float64), board.object_points()[ids]


# --- the camera -----------------------------------------------------------------------


@dataclasses.dataclass
class CameraResult:
    """A camera calibration and how good it is.

    Attributes:
        calibration: the :class:`~fish_tracker.camera_info.CameraCalibration`.
        rms_px: RMS reprojection error over every corner of every view, px.
        view_errors_px: {view name: its RMS reprojection error, px}.
        coverage: fraction of the image's cells with a corner in some view.
        skipped: names of the views where the board was not found.
    """

    calibration: CameraCalibration
    rms_px: float
    view_errors_px: dict
    coverage: float
    skipped: list
    views: dict = dataclasses.field(default_factory=dict, repr=False)


def coverage(points, size, grid=COVERAGE_GRID):
    """Fraction of the ``grid`` cells of an image of ``size`` (w, h) holding a point."""
    w, h = size
    hit = np.zeros(grid[::-1], dtype=bool)
    for p in points:
        p = np.asarray(p).reshape(-1, 2)
        i = np.clip((p[:, 0] / w * grid[0]).astype(int), 0, grid[0] - 1)
        j = np.clip((p[:, 1] / h * grid[1]).astype(int), 0, grid[1] - 1)
        hit[j, i] = True
    return float(hit.mean())


def calibrate_camera(
    frames,
    board,
    min_views=MIN_VIEWS,
    min_coverage=MIN_COVERAGE,
    fit_k3=False,
    camera_name='camera',
):
    """Calibrate a camera from views of ``board``.

    Args:
        frames: (name, image) pairs, every image of one size (BGR or mono uint8).
        board: a :class:`Board`.
        min_views: the fewest views with the board found.
        min_coverage: the least fraction of the image the corners must cover (a
            :data:`COVERAGE_GRID` of cells).
        fit_k3: fit k3 too (ROS's camera_calibration fixes it at 0 by default, as here).
        camera_name: the file's camera_name.

    Raises:
        CalibrationError: no frames, frames of two sizes, the board never found, too few
            views, too little coverage (each with what was found and what to do).
    """
    cv2 = cv2_module()
    size, views, skipped, seen = None, {}, [], 0
    for name, image in frames:
        seen += 1
        shape = np.asarray(image).shape[:2][::-1]
        if size is None:
            size = shape
        elif shape != size:
            raise CalibrationError(
                f'{name} is {shape[0]} x {shape[1]} px, the views before it '
                f'{size[0]} x {size[1]}: calibrate views of one camera at one size'
            )
        found = find_board(board, image)
        if found is None:
            skipped.append(name)
        else:
            views[name] = found
    if not seen:
        raise CalibrationError('no image to calibrate with: give images, a video or a bag')
    if not views:
        raise CalibrationError(
            f'the {board} was found in none of the {seen} views: check --board (a '
            'checkerboard counts inner corners: 10 x 7 squares is 9x6), the lighting and focus'
        )
    if len(views) < min_views:
        raise CalibrationError(
            f'the board was found in {len(views)} of {seen} views, {min_views} are needed: '
            'take more views, tilted and over the whole image'
        )
    cover = coverage([p for p, _ in views.values()], size)
    if cover < min_coverage:
        raise CalibrationError(
            f'the views cover {cover:.0%} of the image, {min_coverage:.0%} is needed: move the '
            'board into the corners and along the edges, where the lens distorts most'
        )
    image_points = [p.astype(np.float32).reshape(-1, 1, 2) for p, _ in views.values()]
    object_points = [o.astype(np.float32).reshape(-1, 1, 3) for _, o in views.values()]
    flags = 0 if fit_k3 else cv2.CALIB_FIX_K3
    rms, K, D, rvecs, tvecs = cv2.calibrateCamera(
        object_points, image_points, size, None, None, flags=flags
    )
    errors = {}
    for name, obj, img, r, t in zip(views, object_points, image_points, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(obj, r, t, K, D)
        errors[name] = float(np.sqrt(np.mean(np.sum((proj - img).reshape(-1, 2) ** 2, axis=1))))
    calibration = CameraCalibration(
        int(size[0]), int(size[1]), K, D.reshape(-1)[:5], camera_name=camera_name
    )
    return CameraResult(calibration, float(rms), errors, cover, skipped, views)


#: cv2.undistortPoints's iterations: its default, 5, leaves points near a wide lens's edges off
#: (k1 = -0.25 on 1280 x 720: 0.7 px at the middle of the left edge, 1.6 px near a corner).
UNDISTORT_CRITERIA = (3, 100, 1e-10)  # TERM_CRITERIA_COUNT | TERM_CRITERIA_EPS


def undistort_points(points, calibration):
    """(N, 2) pixels as the lens shows them -> where a pinhole of K would (px), iterated
    until :func:`distort_points` gives the pixels back (:data:`UNDISTORT_CRITERIA`)."""
    cv2 = cv2_module()
    p = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
    out = cv2.undistortPoints(
        p, calibration.K, calibration.D, None, None, calibration.K, UNDISTORT_CRITERIA
    )
    return out.reshape(-1, 2)


def camera_figure(result, image, output):
    """The figure of a camera calibration: a view as taken with the model's image of a
    straight grid (curved by the lens) and its corners, and the view undistorted with the
    same grid straight; written to ``output`` (PNG)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from fish_msgs_py.figures import save_figure

    cv2 = cv2_module()
    c = result.calibration
    w, h = c.width, c.height
    rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if image.ndim == 3 else image
    flat = cv2.undistort(image, c.K, c.D)
    flat = cv2.cvtColor(flat, cv2.COLOR_BGR2RGB) if flat.ndim == 3 else flat
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.6 * h / w * 2))
    lines = []
    for x in np.linspace(0, w, 11):
        lines.append(np.column_stack([np.full(60, x), np.linspace(0, h, 60)]))
    for y in np.linspace(0, h, 7):
        lines.append(np.column_stack([np.linspace(0, w, 60), np.full(60, y)]))
    for ax, img, title in ((axes[0], rgb, 'as taken'), (axes[1], flat, 'undistorted')):
        ax.imshow(img, cmap='gray' if img.ndim == 2 else None)
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    for line in lines:  # a straight grid of the pinhole, drawn where the lens puts it
        axes[0].plot(*distort_points(line, c).T, color='tab:orange', lw=0.7)
        axes[1].plot(*line.T, color='tab:orange', lw=0.7)
    d = c.D
    return save_figure(
        fig,
        output,
        title=f'{c.width} x {c.height}: fx {c.K[0, 0]:.1f} fy {c.K[1, 1]:.1f} px, k1 {d[0]:.4f} '
        f'k2 {d[1]:.4f}; RMS {result.rms_px:.3f} px over {len(result.view_errors_px)} views, '
        f'coverage {result.coverage:.0%}',
    )


def distort_points(points, calibration):
    """(N, 2) pinhole pixels (of K) -> where the lens shows them (px)."""
    cv2 = cv2_module()
    K = calibration.K
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    rays = np.column_stack([(p - K[:2, 2]) / np.diag(K)[:2], np.ones(len(p))])
    out, _ = cv2.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, calibration.D)
    return out.reshape(-1, 2)


# --- the tank -------------------------------------------------------------------------


@dataclasses.dataclass
class MarkerLayout:
    """The tank's reference points: ArUco markers (id -> tank centre, m) of ``size_m``, or
    pixel/tank pairs given by hand."""

    markers: dict
    size_m: float
    pairs: list
    source: str = 'markers.yaml'


def load_markers(path):
    """The :class:`MarkerLayout` of a markers YAML file::

    dictionary: DICT_4X4_50     # the only one read
    marker_size_m: 0.10         # the printed side of a marker's black square
    markers:                    # id: [x, y], the marker's centre in tank, m
      0: [0.25, 0.25]
      1: [2.75, 0.25]
    points:                     # or (and) pixel/tank pairs: [u, v, x, y]
      - [102.5, 640.0, 0.0, 0.0]
    """
    path = Path(path)
    data = read_yaml_mapping(
        path, CalibrationError, 'markers file', 'a mapping with markers and/or points'
    )
    dictionary = data.get('dictionary', DICTIONARY)
    if dictionary != DICTIONARY:
        raise CalibrationError(
            f'{path}: dictionary {dictionary!r} is not read; the tank markers are {DICTIONARY}'
        )
    markers = {}
    for key, xy in (data.get('markers') or {}).items():
        try:
            marker_id, (x, y) = int(key), (float(v) for v in xy)
        except (TypeError, ValueError):
            raise CalibrationError(
                f'{path}: markers.{key} must be an id (0..49) with [x, y] in m, received {xy!r}'
            ) from None
        if not 0 <= marker_id < 50:
            raise CalibrationError(f'{path}: marker id {marker_id} is not in {DICTIONARY} (0..49)')
        markers[marker_id] = (x, y)
    pairs = []
    for i, row in enumerate(data.get('points') or []):
        try:
            u, v, x, y = (float(a) for a in row)
        except (TypeError, ValueError):
            raise CalibrationError(
                f'{path}: points[{i}] must be [u, v, x, y] (px, px, m, m), received {row!r}'
            ) from None
        pairs.append(((u, v), (x, y)))
    size = float(data.get('marker_size_m', 0.10))
    if not 0 < size < 10:
        raise CalibrationError(f'{path}: marker_size_m must be > 0 and < 10 m, received {size}')
    if not markers and not pairs:
        raise CalibrationError(f'{path}: neither markers nor points: give 4 or more')
    return MarkerLayout(markers, size, pairs, str(path))


def find_markers(image):
    """{id: (4, 2) corners, px} of the DICT_4X4_50 markers found in ``image``."""
    cv2 = cv2_module()
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(dictionary, params)
    corners, ids, _ = detector.detectMarkers(_gray(image))
    if ids is None:
        return {}
    return {
        int(i): c.reshape(4, 2).astype(np.float64)
        for i, c in zip(ids.reshape(-1), corners, strict=True)
    }


def _diagonals_meet(c):
    """The centre of a square seen in perspective (through a pinhole): where its diagonals
    cross."""
    p, r = c[0], c[2] - c[0]
    q, s = c[1], c[3] - c[1]
    denom = r[0] * s[1] - r[1] * s[0]
    t = ((q - p)[0] * s[1] - (q - p)[1] * s[0]) / denom
    return p + t * r


def marker_centre(corners, calibration=None):
    """A marker's centre in the raw image (px) from its four corners: where the diagonals
    cross, in the pinhole image of ``calibration`` when given (undistorted, crossed, and
    distorted back), since a lens bends the diagonals (k1 = -0.25: half a pixel off near
    the edges of a 1280 x 720 image when crossed in the raw image)."""
    if calibration is None:
        return _diagonals_meet(corners)
    centre = _diagonals_meet(undistort_points(corners, calibration))
    return distort_points(centre.reshape(1, 2), calibration)[0]


@dataclasses.dataclass
class TankResult:
    """A tank calibration: the homography (undistorted pixels -> tank m when a camera was
    given), the points it was fitted through and each one's residual, mm."""

    matrix: np.ndarray
    labels: list
    image_points: np.ndarray
    raw_image_points: np.ndarray
    tank_points: np.ndarray
    residuals_mm: np.ndarray
    image_size: tuple
    camera_file: str = ''
    missing: list = dataclasses.field(default_factory=list)


def calibrate_tank(image, layout, calibration=None, camera_file=''):
    """The homography from ``image``'s pixels to tank metres through the markers of
    ``layout`` it shows (their centres, undistorted with ``calibration`` when given) and the
    layout's pixel/tank pairs.

    Raises:
        CalibrationError: fewer than 4 points, collinear points, or a calibration for
            another image size.
    """
    from fish_tracker.homography import Homography

    h, w = np.asarray(image).shape[:2]
    if calibration is not None:
        calibration.check_size(w, h, f'the camera calibration {camera_file}'.strip())
    found = find_markers(image) if layout.markers else {}
    labels, raw, tank = [], [], []
    for marker_id, xy in layout.markers.items():
        if marker_id in found:
            labels.append(f'marker {marker_id}')
            raw.append(marker_centre(found[marker_id], calibration))
            tank.append(xy)
    missing = [i for i in layout.markers if i not in found]
    for i, (uv, xy) in enumerate(layout.pairs):
        labels.append(f'point {i}')
        raw.append(uv)
        tank.append(xy)
    if len(raw) < 4:
        seen = ', '.join(str(i) for i in sorted(found)) or 'none'
        raise CalibrationError(
            f'{len(raw)} reference points, a homography needs 4 or more: markers found '
            f'{seen}; of {layout.source}, missing {missing or "none"} (in view? lit? printed at '
            f'{layout.size_m} m?)'
        )
    raw = np.asarray(raw, dtype=float)
    tank = np.asarray(tank, dtype=float)
    points = raw if calibration is None else undistort_points(raw, calibration)
    try:
        H = Homography.from_points(points, tank)
    except TrackerError as exc:
        raise CalibrationError(str(exc)) from None
    residuals = np.linalg.norm(H.to_tank(points) - tank, axis=1) * 1e3
    return TankResult(H.matrix, labels, points, raw, tank, residuals, (w, h), camera_file, missing)


#: The first line of a tank calibration file, so that a wrong file is told apart.
TANK_KIND = 'robofish tank calibration'


def write_tank(result, path):
    """Write a tank calibration (YAML) that the tracker's ``calibration_file`` reads."""
    data = {
        'kind': TANK_KIND,
        'image_width': int(result.image_size[0]),
        'image_height': int(result.image_size[1]),
        'undistorted': bool(result.camera_file),
        'camera_file': result.camera_file,
        'homography': [[float(v) for v in row] for row in result.matrix],
        'image_points': [[float(u), float(v)] for u, v in result.image_points],
        'tank_points': [[float(x), float(y)] for x, y in result.tank_points],
        'raw_image_points': [[float(u), float(v)] for u, v in result.raw_image_points],
        'labels': list(result.labels),
        'residuals_mm': [round(float(r), 4) for r in result.residuals_mm],
    }
    path = Path(path)
    path.write_text(
        '# pixels -> tank metres (fish calibrate tank); image_points are undistorted '
        'when undistorted is true\n' + yaml.safe_dump(data, sort_keys=False)
    )
    return path


@dataclasses.dataclass
class TankCalibration:
    """A tank calibration file as the tracker reads it."""

    image_points: tuple
    tank_points: tuple
    matrix: np.ndarray
    image_size: tuple
    undistorted: bool
    camera_file: str
    #: the points as found in the raw image (``image_points`` when not undistorted)
    raw_image_points: tuple = ()


def load_tank(path):
    """The :class:`TankCalibration` of a file :func:`write_tank` wrote.

    Raises:
        CalibrationError: a missing file, not a tank calibration, a key missing.
    """
    path = Path(path)
    data = read_yaml(path, CalibrationError, 'calibration_file')
    if not isinstance(data, dict) or data.get('kind') != TANK_KIND:
        raise CalibrationError(
            f'calibration_file {path} is not a tank calibration (kind: {TANK_KIND}): make '
            'one with fish calibrate tank'
        )
    try:
        image_points = tuple(tuple(float(v) for v in p) for p in data['image_points'])
        tank_points = tuple(tuple(float(v) for v in p) for p in data['tank_points'])
        matrix = np.asarray(data['homography'], dtype=float).reshape(3, 3)
        size = (int(data['image_width']), int(data['image_height']))
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationError(f'calibration_file {path}: {exc} is missing or bad') from None
    return TankCalibration(
        image_points,
        tank_points,
        matrix,
        size,
        bool(data.get('undistorted', False)),
        str(data.get('camera_file', '')),
        tuple(tuple(float(v) for v in q) for q in data.get('raw_image_points') or image_points),
    )


def marker_sheet(layout, dpi=300, margin_mm=10.0):
    """An image (uint8, white) of the layout's markers at true size for ``dpi``, each with
    a white border of a cell and its id written under it; returns (image, dpi)."""
    cv2 = cv2_module()
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
    px_per_m = dpi / 0.0254
    side = int(round(layout.size_m * px_per_m))
    gap = int(round(margin_mm * 1e-3 * px_per_m))
    ids = sorted(layout.markers) or [0]
    cols = min(len(ids), 2 if layout.size_m > 0.08 else 4)
    rows = math.ceil(len(ids) / cols)
    cell_w, cell_h = side + 2 * gap, side + 3 * gap
    sheet = np.full((rows * cell_h + gap, cols * cell_w), 255, np.uint8)
    for k, marker_id in enumerate(ids):
        r, c = divmod(k, cols)
        y, x = r * cell_h + gap, c * cell_w + gap
        sheet[y : y + side, x : x + side] = cv2.aruco.generateImageMarker(
            dictionary, marker_id, side
        )
        where = layout.markers.get(marker_id)
        label = f'{DICTIONARY} id {marker_id}  {layout.size_m * 1e3:g} mm'
        if where:
            label += f'  at x {where[0]:g} m, y {where[1]:g} m'
        scale = max(gap / 40.0, 0.3)
        cv2.putText(
            sheet,
            label,
            (x, y + side + int(gap * 0.8)),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale * 0.5,
            0,
            max(1, int(scale)),
            cv2.LINE_AA,
        )
    return sheet, dpi


def write_marker_sheet(layout, output, dpi=300):
    """Write the marker sheet as a PNG (with its dpi, so it prints at true size) or a PDF
    page of the sheet's size; return the path."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    sheet, dpi = marker_sheet(layout, dpi)
    output = Path(output)
    if output.suffix.lower() == '.png':
        plt.imsave(output, sheet, cmap='gray', vmin=0, vmax=255, dpi=dpi)
    elif output.suffix.lower() == '.pdf':
        h, w = sheet.shape
        fig = plt.figure(figsize=(w / dpi, h / dpi), dpi=dpi)
        ax = fig.add_axes([0, 0, 1, 1])
        ax.imshow(sheet, cmap='gray', vmin=0, vmax=255, interpolation='nearest')
        ax.axis('off')
        fig.savefig(output, dpi=dpi)
        plt.close(fig)
    else:
        raise CalibrationError(f'the marker sheet is a .png or a .pdf, received {output}')
    return output
