"""Pixels <-> tank metres through a plane homography (the water surface ignored).

Pixel coordinates are continuous: pixel (row i, column j) covers [j, j + 1] x [i, i + 1],
so its centre is (j + 0.5, i + 0.5) and the image corners are (0, 0) and (W, H). Tank
coordinates are the ``tank`` frame's x, y in metres (x along the long side, y to the left,
origin at a corner, REP 103).

The homography maps the image plane onto the tank's floor plane (or the plane of the
markers, which is what a calibration with targets at marker height gives). Refraction at
the water surface is ignored: with the camera 1.5 m above the water and the markers just
below the surface, as in the paper, the error is small near the optical axis and grows
towards the tank's edges; calibrate with points at marker depth to absorb most of it.
"""

import numpy as np

from fish_msgs_py.robot import PROTOTYPE
from fish_tracker.errors import TrackerError

#: The paper's tank: 3.0 x 2.0 m (length x width), from the prototype's robot file.
TANK_SIZE_M = PROTOTYPE.tank.size


def _normaliser(points):
    c = points.mean(axis=0)
    d = np.sqrt(((points - c) ** 2).sum(axis=1)).mean()
    s = np.sqrt(2) / d if d > 0 else 1.0
    return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])


class Homography:
    """A 3 x 3 homography from image pixels to tank metres, and its inverse."""

    def __init__(self, matrix):
        matrix = np.asarray(matrix, dtype=float)
        if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
            raise TrackerError(f'a homography is a finite 3 x 3 matrix, received {matrix!r}')
        if abs(np.linalg.det(matrix)) < 1e-15:
            raise TrackerError('the homography is singular: are the points collinear?')
        self.matrix = matrix / matrix[2, 2]
        self.inverse = np.linalg.inv(self.matrix)

    @classmethod
    def from_points(cls, image_points, tank_points):
        """The least-squares homography (normalised DLT) through >= 4 point pairs.

        Args:
            image_points: (N, 2) pixels. tank_points: (N, 2) metres.
        """
        src = np.asarray(image_points, dtype=float).reshape(-1, 2)
        dst = np.asarray(tank_points, dtype=float).reshape(-1, 2)
        if src.shape != dst.shape:
            raise TrackerError(f'{len(src)} image points for {len(dst)} tank points')
        if len(src) < 4:
            raise TrackerError(f'a homography needs at least 4 point pairs, received {len(src)}')
        if not (np.all(np.isfinite(src)) and np.all(np.isfinite(dst))):
            raise TrackerError('calibration points must be finite')
        ts, td = _normaliser(src), _normaliser(dst)
        s = (ts @ np.column_stack([src, np.ones(len(src))]).T).T
        d = (td @ np.column_stack([dst, np.ones(len(dst))]).T).T
        rows = []
        for (x, y, _), (u, v, _) in zip(s, d, strict=True):
            rows.append([-x, -y, -1, 0, 0, 0, u * x, u * y, u])
            rows.append([0, 0, 0, -x, -y, -1, v * x, v * y, v])
        _, sv, vt = np.linalg.svd(np.asarray(rows))
        if sv[-2] < 1e-10 * sv[0]:
            raise TrackerError(
                'the calibration points do not fix a homography (three or '
                'more of them are collinear?)'
            )
        h = vt[-1].reshape(3, 3)
        return cls(np.linalg.inv(td) @ h @ ts)

    @classmethod
    def default(cls, width, height, tank_size=TANK_SIZE_M):
        """Image corners onto tank corners: the image's top edge at the tank's far side.

        The top-left pixel corner (0, 0) maps to tank (0, width_of_tank), (W, 0) to
        (length, width), (W, H) to (length, 0) and (0, H) to the origin: an overhead camera
        looking down with the tank's x to the right of the image and y up it.
        """
        return cls.from_points(default_image_points(width, height), default_tank_points(tank_size))

    def to_tank(self, uv):
        """(N, 2) or (2,) pixels -> tank metres."""
        return _apply(self.matrix, uv)

    def to_image(self, xy):
        """(N, 2) or (2,) tank metres -> pixels."""
        return _apply(self.inverse, xy)

    def pixels_per_metre(self, xy):
        """Local scale at tank point ``xy``: the mean of the two axes' pixels per metre."""
        return _pixels_per_metre(self, xy)


class LensHomography:
    """Raw image pixels <-> tank metres through a lens and a homography of its undistorted
    pixels: only the points are undistorted (:meth:`fish_msgs_py.lens.Lens.undistort_pixels`),
    never the frame. The same methods as :class:`Homography`.

    Args:
        homography: a :class:`Homography` from undistorted pixels (``K``'s) to tank metres.
        lens: a :class:`fish_msgs_py.lens.Lens`.
    """

    def __init__(self, homography, lens):
        self.homography, self.lens = homography, lens
        self.matrix = homography.matrix

    @classmethod
    def from_points(cls, image_points, tank_points, lens):
        """The homography through raw image points (undistorted here) and tank points."""
        raw = np.asarray(image_points, dtype=float).reshape(-1, 2)
        ideal = lens.undistort_pixels(raw)
        bad = ~np.isfinite(ideal).all(axis=1)
        if bad.any():
            raise TrackerError(
                f'calibration image points {raw[bad].tolist()} lie beyond what the lens model '
                'can undistort (its radial term folds back there): check the camera_info'
            )
        return cls(Homography.from_points(ideal, tank_points), lens)

    def to_tank(self, uv):
        """(N, 2) or (2,) raw pixels -> tank metres (NaN where the lens cannot reach)."""
        return self.homography.to_tank(self.lens.undistort_pixels(uv))

    def to_image(self, xy):
        """(N, 2) or (2,) tank metres -> raw pixels."""
        return self.lens.distort_pixels(self.homography.to_image(xy))

    def pixels_per_metre(self, xy):
        """Local scale at tank point ``xy`` in the raw image (see :class:`Homography`)."""
        return _pixels_per_metre(self, xy)


def _pixels_per_metre(mapping, xy):
    xy = np.asarray(xy, dtype=float)
    e = 1e-3
    p = mapping.to_image(np.array([xy, xy + [e, 0], xy + [0, e]]))
    return 0.5 * (np.linalg.norm(p[1] - p[0]) + np.linalg.norm(p[2] - p[0])) / e


def default_image_points(width, height):
    return [(0.0, 0.0), (float(width), 0.0), (float(width), float(height)), (0.0, float(height))]


def default_tank_points(tank_size=TANK_SIZE_M):
    length, breadth = tank_size
    return [(0.0, breadth), (length, breadth), (length, 0.0), (0.0, 0.0)]


def _apply(matrix, points):
    points = np.asarray(points, dtype=float)
    single = points.ndim == 1
    p = points.reshape(-1, 2)
    q = np.column_stack([p, np.ones(len(p))]) @ matrix.T
    out = q[:, :2] / q[:, 2:3]
    return out[0] if single else out
