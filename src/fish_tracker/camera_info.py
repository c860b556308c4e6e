"""A camera's calibration in the YAML of ROS's camera_calibration (no ROS, no OpenCV).

The file ``fish calibrate camera`` writes and ``fish-camera``'s ``camera_info_file`` reads,
as ROS's ``camera_calibration`` and ``camera_info_manager`` write and read it: its keys are
in :mod:`fish_msgs_py.lens`, whose :func:`~fish_msgs_py.lens.read_calibration_file` is the
suite's one reader of it and :func:`~fish_msgs_py.lens.calibration_file_data` the mapping
its writers write. :class:`CameraCalibration` keeps the matrices as OpenCV takes them (and
the rational_polynomial model too, which the tracker's lens does not undistort).
"""

import dataclasses
from pathlib import Path

import numpy as np
import yaml

from fish_msgs_py.lens import LensError, calibration_file_data, read_calibration_file
from fish_tracker.errors import TrackerError

#: The distortion models read (ROS's names).
MODELS = ('plumb_bob', 'rational_polynomial')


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
    #: what the errors call it (a file's path when read from one)
    source: str = dataclasses.field(default='the calibration', repr=False, compare=False)

    def __post_init__(self):
        self.K = np.asarray(self.K, dtype=float).reshape(3, 3)
        self.D = np.asarray(self.D, dtype=float).reshape(-1)
        self.R = np.asarray(self.R, dtype=float).reshape(3, 3)
        self.P = (
            np.column_stack([self.K, np.zeros(3)])
            if self.P is None
            else np.asarray(self.P, dtype=float).reshape(3, 4)
        )
        self.check(self.source)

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
        return calibration_file_data(
            self.width,
            self.height,
            self.K.flat,
            self.D,
            self.R.flat,
            self.P.flat,
            self.distortion_model,
            self.camera_name,
        )


def load_calibration(path):
    """The :class:`CameraCalibration` of a camera_calibration YAML file (read by
    :func:`fish_msgs_py.lens.read_calibration_file`, the suite's one reader of it).

    Raises:
        CalibrationFileError: a missing or unreadable file, a key missing, a matrix of the
            wrong size, a zero focal length (each naming the file and the key).
    """
    try:
        f = read_calibration_file(path)
    except LensError as exc:
        raise CalibrationFileError(str(exc)) from None
    return CameraCalibration(
        f['width'],
        f['height'],
        f['k'],
        f['d'],
        f['r'],
        f['p'],
        f['distortion_model'],
        f['camera_name'],
        source=f'camera calibration {path}',
    )


def write_calibration(calibration, path):
    """Write ``calibration`` as a camera_calibration YAML file; return the path."""
    path = Path(path)
    path.write_text(yaml.safe_dump(calibration.to_dict(), sort_keys=False))
    return path
