"""A camera's lens: the pinhole matrix and the plumb_bob distortion of ROS's CameraInfo.

One model for the virtual camera (which distorts its frames with it) and the tracker (which
undistorts its marker centroids with it), with no ROS and no OpenCV. The plumb_bob model
(Brown-Conrady, OpenCV's five coefficients ``k1, k2, p1, p2, k3``) maps a normalised
undistorted point ``(x, y)`` (``X / Z``, ``Y / Z`` in the camera frame) to the distorted one::

    r2 = x^2 + y^2,  radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3
    xd = x radial + 2 p1 x y + p2 (r2 + 2 x^2)
    yd = y radial + p1 (r2 + 2 y^2) + 2 p2 x y

and the camera matrix ``K`` maps it to pixels, ``u = fx xd + cx``, ``v = fy yd + cy``.
``K``'s pixels are ROS's and OpenCV's: the centre of pixel (row i, column j) is (j, i). The
suite's pixels (the tracker's, the virtual camera's) have that centre at (j + 0.5, i + 0.5),
so :meth:`Lens.undistort_pixels` and :meth:`Lens.distort_pixels` take and give the suite's
and shift by half a pixel inside. Undistortion inverts the model by Newton's method (the
Jacobian in closed form), vectorised: a point beyond the radius where the radial term
folds back (no undistorted point maps there) comes out NaN.

The calibration file is the YAML of ROS's camera_calibration (and camera_info_manager)::

    image_width: 1280
    image_height: 720
    camera_name: overhead
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
    projection_matrix: {rows: 3, cols: 4, data: [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0]}

The undistorted pixels are those of ``K`` (a monocular camera's ``R`` is the identity and
its ``P`` is ``K`` beside a zero column; they matter for stereo rectification only).
"""

import math
from dataclasses import dataclass

import numpy as np
import yaml

from fish_msgs_py.errors import FishMsgsError
from fish_msgs_py.yaml_file import read_yaml_mapping

#: Undistortions of at most this many points run in floats, point by point.
SMALL = 16
#: The distortion models understood: plumb_bob (4 or 5 coefficients).
MODELS = ('plumb_bob',)


class LensError(FishMsgsError):
    """A lens (camera_info or calibration file) that cannot be used: says what and why."""


@dataclass(frozen=True)
class Lens:
    """A camera's image size, pinhole matrix (ROS pixels) and plumb_bob coefficients.

    Attributes:
        width, height: the image size the calibration was made for, px.
        fx, fy, cx, cy: ``K``'s focal lengths and principal point, px (pixel centres at
            integers, as in ROS and OpenCV).
        k1, k2, p1, p2, k3: the plumb_bob coefficients (all 0: a pinhole).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    def check(self, source='lens'):
        """Refuse a lens that cannot map pixels (a zero focal length, a bad size); self."""
        if not (int(self.width) > 0 and int(self.height) > 0):
            raise LensError(
                f'{source}: the image size must be > 0 px a side, received '
                f'{self.width} x {self.height}'
            )
        for name in ('fx', 'fy'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise LensError(
                    f'{source}: focal length {name} must be > 0 px, received {v}: is the camera '
                    'calibrated? (camera_info K is all zeros when it is not)'
                )
        for name in ('cx', 'cy', 'k1', 'k2', 'p1', 'p2', 'k3'):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise LensError(f'{source}: {name} must be finite, received {v}')
        return self

    # --- the model ------------------------------------------------------------------

    @property
    def coefficients(self):
        """(k1, k2, p1, p2, k3): the camera_info's D."""
        return (self.k1, self.k2, self.p1, self.p2, self.k3)

    @property
    def distorted(self):
        """True when any coefficient is non-zero."""
        return any(c != 0 for c in self.coefficients)

    @property
    def camera_matrix(self):
        """``K``, 3 x 3."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def distort(self, x, y):
        """Normalised undistorted (x, y) -> distorted (xd, yd) (arrays of any one shape)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return xd, yd

    def jacobian(self, x, y):
        """d(xd, yd) / d(x, y) at normalised undistorted points: (a, b, c, d), the rows
        (dxd/dx, dxd/dy), (dyd/dx, dyd/dy), each of the points' shape."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        dradial = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2)  # d radial / d r2
        xy = 2.0 * x * y * dradial
        a = radial + 2.0 * x * x * dradial + 2.0 * self.p1 * y + 6.0 * self.p2 * x
        b = xy + 2.0 * self.p1 * x + 2.0 * self.p2 * y
        d = radial + 2.0 * y * y * dradial + 6.0 * self.p1 * y + 2.0 * self.p2 * x
        return a, b, b, d

    def undistort(self, xd, yd, iterations=30, tolerance=1e-13):
        """Normalised distorted (xd, yd) -> undistorted (x, y), by Newton's method.

        A point the model cannot reach (beyond the fold of a strong radial term) gives NaN.
        """
        xd, yd = np.asarray(xd, dtype=float), np.asarray(yd, dtype=float)
        if not self.distorted:
            return xd.copy(), yd.copy()
        if xd.size <= SMALL:  # a few marker centroids: plain floats beat numpy's overhead
            pairs = [
                self._undistort_one(a, b, iterations, tolerance)
                for a, b in zip(xd.ravel().tolist(), yd.ravel().tolist(), strict=True)
            ]
            x = np.array([p[0] for p in pairs], dtype=float).reshape(xd.shape)
            y = np.array([p[1] for p in pairs], dtype=float).reshape(xd.shape)
            return x, y
        x, y = xd.copy(), yd.copy()
        for _ in range(iterations):
            fx, fy = self.distort(x, y)
            ex, ey = fx - xd, fy - yd
            a, b, c, d = self.jacobian(x, y)
            det = a * d - b * c
            with np.errstate(divide='ignore', invalid='ignore'):
                dx = (d * ex - b * ey) / det
                dy = (a * ey - c * ex) / det
            x, y = x - dx, y - dy
            # (NaN, from a point beyond the fold, fails the test: it stops the loop too)
            if not (np.abs(dx) + np.abs(dy) > tolerance).any():
                break
        fx, fy = self.distort(x, y)
        a, b, c, d = self.jacobian(x, y)
        # the unfolded branch only: the Jacobian positive definite (both eigenvalues > 0)
        bad = ~(np.hypot(fx - xd, fy - yd) <= 1e-9) | ~(a * d - b * c > 0) | ~(a + d > 0)
        if np.any(bad):
            x, y = np.where(bad, np.nan, x), np.where(bad, np.nan, y)
        return x, y

    def _undistort_one(self, xd, yd, iterations=30, tolerance=1e-9):
        """:meth:`undistort` of one point, in floats (the same Newton steps and checks). It
        starts from the radial term undone at the distorted radius, and stops after a step
        below ``tolerance``: Newton's error is then of the order of its square."""
        r2 = xd * xd + yd * yd
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        x, y = (xd / radial, yd / radial) if radial > 0.2 else (xd, yd)
        for _ in range(iterations):
            ex, ey, a, b, d = self._residual(x, y, xd, yd)
            det = a * d - b * b
            if not (math.isfinite(det) and det > 0 and a + d > 0):
                return math.nan, math.nan  # the folded branch, or no point at all
            dx, dy = (d * ex - b * ey) / det, (a * ey - b * ex) / det
            x, y = x - dx, y - dy
            if abs(dx) + abs(dy) <= tolerance:
                break
        ex, ey, a, b, d = self._residual(x, y, xd, yd)
        if math.hypot(ex, ey) <= 1e-9 and a * d - b * b > 0 and a + d > 0:
            return x, y
        return math.nan, math.nan

    def _residual(self, x, y, xd, yd):
        """distort(x, y) - (xd, yd) and the Jacobian's a, b (= c), d, in floats."""
        k1, k2, k3, p1, p2 = self.k1, self.k2, self.k3, self.p1, self.p2
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        ex = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
        ey = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
        a = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
        b = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        d = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
        return ex, ey, a, b, d

    def fold_radius(self, limit=10.0):
        """The smallest normalised radius where the radial term stops growing (d r_d / d r
        <= 0: beyond it the image folds back), or inf when it grows up to ``limit``."""
        r = np.linspace(0.0, limit, 20001)
        r2 = r * r
        slope = 1.0 + r2 * (3.0 * self.k1 + r2 * (5.0 * self.k2 + 7.0 * self.k3 * r2))
        bad = np.nonzero(slope <= 0)[0]
        return float(r[bad[0]]) if bad.size else math.inf

    # --- pixels (the suite's: pixel centres at half integers) -------------------------

    def normalised(self, uv):
        """(N, 2) suite pixels -> (N, 2) normalised distorted coordinates."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        return np.column_stack(
            [(uv[:, 0] - 0.5 - self.cx) / self.fx, (uv[:, 1] - 0.5 - self.cy) / self.fy]
        )

    def pixels(self, xy):
        """(N, 2) normalised coordinates -> (N, 2) suite pixels through ``K``."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack(
            [xy[:, 0] * self.fx + self.cx + 0.5, xy[:, 1] * self.fy + self.cy + 0.5]
        )

    def undistort_pixels(self, uv):
        """Raw image pixels -> undistorted pixels of ``K`` (both the suite's convention).

        ``uv``: (N, 2) or (2,); the result has its shape (NaN where the model cannot reach).
        """
        uv = np.asarray(uv, dtype=float)
        if uv.size <= 2 * SMALL and self.distorted:  # a few centroids: in floats
            out = []
            for u, v in uv.reshape(-1, 2).tolist():
                x, y = self._undistort_one(
                    (u - 0.5 - self.cx) / self.fx, (v - 0.5 - self.cy) / self.fy
                )
                out.append((x * self.fx + self.cx + 0.5, y * self.fy + self.cy + 0.5))
            return np.array(out, dtype=float).reshape(uv.shape)
        n = self.normalised(uv)
        x, y = self.undistort(n[:, 0], n[:, 1])
        return self.pixels(np.column_stack([x, y])).reshape(uv.shape)

    def distort_pixels(self, uv):
        """Undistorted pixels of ``K`` -> raw image pixels (the suite's convention)."""
        uv = np.asarray(uv, dtype=float)
        if uv.size <= 2 * SMALL:  # a few points: in floats
            out = []
            for u, v in uv.reshape(-1, 2).tolist():
                x, y = (u - 0.5 - self.cx) / self.fx, (v - 0.5 - self.cy) / self.fy
                ex, ey, *_ = self._residual(x, y, 0.0, 0.0)
                out.append((ex * self.fx + self.cx + 0.5, ey * self.fy + self.cy + 0.5))
            return np.array(out, dtype=float).reshape(uv.shape)
        n = self.normalised(uv)
        x, y = self.distort(n[:, 0], n[:, 1])
        return self.pixels(np.column_stack([x, y])).reshape(uv.shape)

    # --- camera_info and its file ---------------------------------------------------

    @classmethod
    def from_camera_info(cls, width, height, distortion_model, d, k, source='camera_info'):
        """The lens of a CameraInfo's fields (no message package needed): checked.

        Args:
            width, height: the image size.
            distortion_model: 'plumb_bob' (or '' with no coefficients: a pinhole).
            d: the coefficients (4 or 5 for plumb_bob). k: ``K``, 9 values row-major.
        """
        d = [float(v) for v in d]
        k = [float(v) for v in k]
        model = str(distortion_model)
        if len(k) != 9:
            raise LensError(f'{source}: K has 9 values (3 x 3), received {len(k)}')
        if model == '' and not any(d):
            d = []
        elif model not in MODELS:
            raise LensError(
                f'{source}: distortion_model {model!r} is not supported: use plumb_bob '
                '(k1, k2, p1, p2[, k3])'
            )
        if d and len(d) not in (4, 5):
            raise LensError(
                f'{source}: plumb_bob takes 4 or 5 coefficients (k1, k2, p1, p2[, k3]), '
                f'received {len(d)}'
            )
        d = (d + [0.0] * 5)[:5]
        lens = cls(int(width), int(height), k[0], k[4], k[2], k[5], *d).check(source)
        if k[1] != 0 or k[3] != 0 or k[6:] != [0.0, 0.0, 1.0]:
            raise LensError(
                f'{source}: K must be [fx, 0, cx, 0, fy, cy, 0, 0, 1] (no skew), received {k}'
            )
        return lens

    @classmethod
    def from_file(cls, path):
        """The lens of a camera_calibration YAML file (:func:`read_calibration_file`): checked."""
        f = read_calibration_file(path)
        return cls.from_camera_info(
            f['width'], f['height'], f['distortion_model'], f['d'], f['k'], source=str(path)
        )

    def camera_info_fields(self):
        """The CameraInfo's fields: width, height, distortion_model, d, k, r, p (lists)."""
        k = self.camera_matrix
        return {
            'width': int(self.width),
            'height': int(self.height),
            'distortion_model': 'plumb_bob',
            'd': [float(v) for v in self.coefficients],
            'k': [float(v) for v in k.ravel()],
            'r': [float(v) for v in np.eye(3).ravel()],
            'p': [float(v) for v in np.column_stack([k, np.zeros(3)]).ravel()],
        }

    def to_yaml(self, camera_name='camera'):
        """The camera_calibration YAML text of this lens (what :meth:`from_file` reads)."""
        return yaml.safe_dump(
            calibration_file_data(**self.camera_info_fields(), camera_name=camera_name),
            sort_keys=False,
        )


# --- the camera_calibration file: its one reader and the mapping its writers write --------

#: The keys a camera_calibration file must have.
REQUIRED = ('image_width', 'image_height', 'camera_matrix', 'distortion_coefficients')
#: The matrices' shapes (rows, cols); the coefficients' length depends on the model.
SHAPES = {
    'camera_matrix': (3, 3),
    'distortion_coefficients': None,
    'rectification_matrix': (3, 3),
    'projection_matrix': (3, 4),
}
_REMEDY = "write it with fish calibrate camera (or ROS's camera_calibration)"


def _file_matrix(key, value, problems):
    """The values of one matrix entry ({rows, cols, data} or a bare list), or None with the
    problem added to ``problems``."""
    shape = SHAPES[key]
    need = f'{shape[0]} x {shape[1]}' if shape else '1 x N'
    values = value.get('data') if isinstance(value, dict) else value
    if values is None:
        problems.append(
            f'{key} is missing its data (found {value!r}; expected {{rows, cols, data}})'
        )
        return None
    if not isinstance(values, list):
        problems.append(f'{key}.data must be a list of numbers, found {values!r}')
        return None
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError):
        problems.append(f'{key}.data must hold numbers, found {values!r}')
        return None
    if not all(math.isfinite(v) for v in out):
        problems.append(f'{key}.data must hold finite numbers, found {values!r}')
        return None
    if isinstance(value, dict) and shape is not None:
        rows, cols = value.get('rows'), value.get('cols')
        if (rows, cols) not in (shape, (None, None)):
            problems.append(f'{key} is {rows} x {cols}, a {key} is {need}')
            return None
    if shape is not None and len(out) != shape[0] * shape[1]:
        problems.append(f'{key} has {len(out)} values, {need} need {shape[0] * shape[1]}')
        return None
    return out


def read_calibration_file(path):
    """The fields of a camera_calibration YAML file (the module doc): the suite's one reader
    of it (the tracker's lens, fish-camera's camera_info, fish calibrate tank).

    The matrices may be ``{rows, cols, data}`` mappings (as ROS writes them) or bare lists;
    ``rows`` and ``cols``, when given, must be the matrix's. Only the file's shape is checked
    here: what a lens can be (a focal length > 0, the distortion model) is its reader's.

    Returns:
        dict: ``width``, ``height`` (int), ``camera_name``, ``distortion_model`` (str; default
        'camera' and 'plumb_bob'), ``k`` (9 floats), ``d`` (the coefficients), ``r`` (9;
        default the identity) and ``p`` (12; default ``K`` beside a zero column), the names
        of :meth:`Lens.camera_info_fields`.

    Raises:
        LensError: the file cannot be read, is not YAML or not a mapping, or has fields
            missing or wrong: one message naming the file and every field wrong, with what
            was found, and what to do.
    """
    data = read_yaml_mapping(
        path, LensError, 'camera calibration', 'a camera_calibration mapping (image_width ...)'
    )
    problems = []
    missing = [key for key in REQUIRED if key not in data]
    if missing:
        problems.append(f'missing {", ".join(missing)}')
    out = {}
    for key, name in (('image_width', 'width'), ('image_height', 'height')):
        value = data.get(key)
        if key in data and not (
            isinstance(value, int) and not isinstance(value, bool) and value > 0
        ):
            problems.append(f'{key} must be a whole number of pixels > 0, found {value!r}')
        out[name] = value
    for key, name in zip(SHAPES, 'kdrp', strict=True):
        out[name] = _file_matrix(key, data[key], problems) if key in data else None
    if problems:
        raise LensError(f'camera calibration {path}: {"; ".join(problems)}: {_REMEDY}')
    out['distortion_model'] = str(data.get('distortion_model', 'plumb_bob'))
    out['camera_name'] = str(data.get('camera_name', 'camera'))
    k = out['k']
    if out['r'] is None:
        out['r'] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    if out['p'] is None:
        out['p'] = k[0:3] + [0.0] + k[3:6] + [0.0] + k[6:9] + [0.0]
    return out


def calibration_file_data(
    width, height, k, d, r, p, distortion_model='plumb_bob', camera_name='camera'
):
    """The mapping of a camera_calibration YAML file, in ROS's key order: what
    :meth:`Lens.to_yaml` and fish calibrate camera write (the arguments: the fields
    :func:`read_calibration_file` returns)."""

    def block(rows, values):
        values = [float(v) for v in values]
        return {'rows': rows, 'cols': len(values) // rows, 'data': values}

    return {
        'image_width': int(width),
        'image_height': int(height),
        'camera_name': str(camera_name),
        'camera_matrix': block(3, k),
        'distortion_model': str(distortion_model),
        'distortion_coefficients': block(1, d),
        'rectification_matrix': block(3, r),
        'projection_matrix': block(3, p),
    }
