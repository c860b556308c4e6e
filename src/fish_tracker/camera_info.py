"""A camera's calibration in the YAML of ROS's camera_calibration (no ROS, no OpenCV).

The file ``fish calibrate camera`` writes and ``fish-camera``'s ``camera_info_file`` reads,
as ROS's ``camera_calibration`` and ``camera_info_manager`` write and read it::

    image_width: 1280
    image_height: 720
    camera_name: overhead
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
    projection_matrix: {rows: 3, cols: 4, data: [fx', 0, cx', 0, 0, fy', cy', 0, 0, 0, 1, 0]}
"""

import dataclasses
from pathlib import Path

import numpy as np
import yaml

from fish_tracker.errors import TrackerError

#: The distortion models read (ROS's names).
MODELS = ('plumb_bob', 'rational_polynomial')
_SHAPES = {
    'camera_matrix': (3, 3),
    'rectification_matrix': (3, 3),
    'projection_matrix': (3, 4),
}


class CalibrationFileError(TrackerError):
    """A camera calibration file that cannot be read, or that does not fit the camera."""


@dataclasses.dataclass
class CameraCalibration:
    """A camera's intrinsics: image size (px), K (3 x 3), D (plumb_bob: k1 k2 p1 p2 k3),
    R (3 x 3), P (3 x 4), the model's name and the camera's."""

    width: int
    height: int
    K: np.ndarray
    D: np.ndarray
    R: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(3))
    P: np.ndarray = None
    distortion_model: str = 'plumb_bob'
    camera_name: str = 'camera'

    def __post_init__(self):
        self.K = np.asarray(self.K, dtype=float).reshape(3, 3)
        self.D = np.asarray(self.D, dtype=float).reshape(-1)
        self.R = np.asarray(self.R, dtype=float).reshape(3, 3)
        self.P = (
            np.column_stack([self.K, np.zeros(3)])
            if self.P is None
            else np.asarray(self.P, dtype=float).reshape(3, 4)
        )
        self.check()

    def check(self, source='the calibration'):
        """Refuse a calibration no camera can have (a zero focal length, a size of 0)."""
        if self.width <= 0 or self.height <= 0:
            raise CalibrationFileError(
                f'{source}: image_width and image_height must be > 0, received '
                f'{self.width} x {self.height}'
            )
        for name, m in (('K', self.K), ('D', self.D), ('R', self.R), ('P', self.P)):
            if not np.all(np.isfinite(m)):
                raise CalibrationFileError(f'{source}: {name} has a value that is not finite')
        fx, fy = self.K[0, 0], self.K[1, 1]
        if fx <= 0 or fy <= 0:
            raise CalibrationFileError(
                f'{source}: camera_matrix has focal lengths fx = {fx:g}, fy = {fy:g}; both '
                'must be > 0 px: calibrate the camera (fish calibrate camera)'
            )
        if self.P[0, 0] <= 0 or self.P[1, 1] <= 0:
            raise CalibrationFileError(
                f'{source}: projection_matrix has focal lengths {self.P[0, 0]:g}, '
                f'{self.P[1, 1]:g}; both must be > 0 px'
            )
        if self.distortion_model not in MODELS:
            raise CalibrationFileError(
                f'{source}: distortion_model {self.distortion_model!r} is not read; '
                f'known: {", ".join(MODELS)}'
            )

    def check_size(self, width, height, source='the calibration'):
        """Refuse frames of another size than the calibration's (naming both sizes)."""
        if (int(width), int(height)) != (self.width, self.height):
            raise CalibrationFileError(
                f'{source} is for {self.width} x {self.height} px, the camera gives '
                f'{int(width)} x {int(height)}: calibrate at this size, or set width and '
                f'height to {self.width} and {self.height}'
            )

    def to_dict(self):
        """The file's mapping (ROS camera_calibration's keys, in its order)."""

        def matrix(m):
            m = np.atleast_2d(m)
            return {'rows': m.shape[0], 'cols': m.shape[1], 'data': [float(v) for v in m.flat]}

        return {
            'image_width': int(self.width),
            'image_height': int(self.height),
            'camera_name': self.camera_name,
            'camera_matrix': matrix(self.K),
            'distortion_model': self.distortion_model,
            'distortion_coefficients': matrix(self.D.reshape(1, -1)),
            'rectification_matrix': matrix(self.R),
            'projection_matrix': matrix(self.P),
        }


def _matrix(data, key, path, shape=None):
    entry = data.get(key)
    if not isinstance(entry, dict) or 'data' not in entry:
        raise CalibrationFileError(f'{path}: {key} is missing (a mapping with rows, cols, data)')
    try:
        values = np.asarray(entry['data'], dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise CalibrationFileError(f'{path}: {key}.data is not a list of numbers') from None
    rows, cols = entry.get('rows'), entry.get('cols')
    if shape is not None and (rows, cols) not in (shape, (None, None)):
        raise CalibrationFileError(
            f'{path}: {key} is {rows} x {cols}, a {key} is {shape[0]} x {shape[1]}'
        )
    expected = shape[0] * shape[1] if shape else None
    if expected is not None and values.size != expected:
        raise CalibrationFileError(
            f'{path}: {key}.data has {values.size} values, {shape[0]} x {shape[1]} need {expected}'
        )
    return values.reshape(shape) if shape else values


def load_calibration(path):
    """The :class:`CameraCalibration` of a camera_calibration YAML file.

    Raises:
        CalibrationFileError: a missing or unreadable file, a key missing, a matrix of the
            wrong size, a zero focal length (each naming the file and the key).
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise CalibrationFileError(f'camera calibration {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise CalibrationFileError(f'camera calibration {path} is not YAML: {exc}') from None
    if not isinstance(data, dict):
        raise CalibrationFileError(f'{path}: not a camera_calibration file (a YAML mapping)')
    for key in ('image_width', 'image_height'):
        if not isinstance(data.get(key), int):
            raise CalibrationFileError(f'{path}: {key} is missing or not a whole number')
    K = _matrix(data, 'camera_matrix', path, _SHAPES['camera_matrix'])
    D = _matrix(data, 'distortion_coefficients', path)
    R = (
        _matrix(data, 'rectification_matrix', path, _SHAPES['rectification_matrix'])
        if 'rectification_matrix' in data
        else np.eye(3)
    )
    P = (
        _matrix(data, 'projection_matrix', path, _SHAPES['projection_matrix'])
        if 'projection_matrix' in data
        else None
    )
    calibration = CameraCalibration.__new__(CameraCalibration)
    calibration.width, calibration.height = data['image_width'], data['image_height']
    calibration.K, calibration.D, calibration.R = K, D, R
    calibration.P = np.column_stack([K, np.zeros(3)]) if P is None else P
    calibration.distortion_model = str(data.get('distortion_model', 'plumb_bob'))
    calibration.camera_name = str(data.get('camera_name', 'camera'))
    calibration.check(f'camera calibration {path}')
    return calibration


def write_calibration(calibration, path):
    """Write ``calibration`` as a camera_calibration YAML file; return the path."""
    path = Path(path)
    path.write_text(yaml.safe_dump(calibration.to_dict(), sort_keys=False))
    return path
