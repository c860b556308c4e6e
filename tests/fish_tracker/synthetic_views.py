"""Views of a flat target through a known camera (K, plumb_bob D), drawn by the tests
themselves: the exact image a real lens would give of a board or a marker sheet.

Each output pixel is traced back: the lens undone (cv2.undistortPoints, for the camera once),
the ray met with the target's plane (a homography), the flat target image sampled there.
The view is drawn 3 x larger and averaged down (INTER_AREA), so that an edge's position
within a pixel shows in its grey levels, then blurred slightly, as a real lens and sensor do.
"""

import cv2
import numpy as np

SUPER = 3


def camera(width=1280, height=720, f=700.0, k1=-0.25, k2=0.06, p1=0.0, p2=0.0):
    K = np.array(
        [[f, 0, (width - 1) / 2 + 3.2], [0, f * 1.002, (height - 1) / 2 - 2.1], [0, 0, 1]]
    )
    return K, np.array([k1, k2, p1, p2, 0.0]), (width, height)


class Renderer:
    """Draws views of a flat target for one camera."""

    def __init__(self, K, D, size):
        self.K, self.D, self.size = K, D, size
        w, h = size[0] * SUPER, size[1] * SUPER
        Ks = K.copy()
        Ks[:2] *= SUPER
        Ks[0, 2] = SUPER * K[0, 2] + (SUPER - 1) / 2  # pixel centres of the 3 x grid
        Ks[1, 2] = SUPER * K[1, 2] + (SUPER - 1) / 2
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        pts = np.column_stack([u.ravel(), v.ravel()]).reshape(-1, 1, 2)
        rays = cv2.undistortPoints(pts, Ks, D).reshape(-1, 2)
        self.rays = rays.astype(np.float32)
        self.super_size = (w, h)

    def view(self, target, px_per_m, origin_m, rvec, tvec, background=90, blur=0.6):
        """The view of ``target`` (a flat uint8 image, ``px_per_m``, its pixel (0, 0)'s
        centre at board point ``origin_m``) at pose (rvec, tvec) of the board in the camera."""
        R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))
        H = np.column_stack([R[:, 0], R[:, 1], np.asarray(tvec, dtype=np.float64)])
        # the ray (x, y, 1) meets the board at board point inv(H) (x, y, 1), in target pixels
        A = (
            np.diag([px_per_m, px_per_m, 1.0])
            @ np.array([[1, 0, -origin_m[0]], [0, 1, -origin_m[1]], [0, 0, 1]])
            @ np.linalg.inv(H)
        )
        w, h = self.super_size
        maps = cv2.perspectiveTransform(self.rays.reshape(h, w, 2), A)
        ahead = self.rays @ A[2, :2].astype(np.float32) + np.float32(A[2, 2]) > 0
        maps[~ahead.reshape(h, w)] = -1e6
        big = cv2.remap(
            target,
            maps,
            None,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=background,
        )
        small = cv2.resize(big, self.size, interpolation=cv2.INTER_AREA)
        if blur:
            small = cv2.GaussianBlur(small, (0, 0), blur)
        return cv2.cvtColor(small, cv2.COLOR_GRAY2BGR)

    def project(self, points_m, rvec, tvec):
        """Where board points (N, 2) m appear, px (the lens included)."""
        p = np.column_stack([points_m, np.zeros(len(points_m))]).astype(np.float64)
        out, _ = cv2.projectPoints(
            p, np.asarray(rvec, float), np.asarray(tvec, float), self.K, self.D
        )
        return out.reshape(-1, 2)


def checkerboard_image(cols, rows, square_m, px_per_m):
    """A flat checkerboard of (cols + 1) x (rows + 1) squares (cols x rows inner corners)
    with a white border of one square; returns (image, its pixel (0, 0) centre in m):
    board point (0, 0) is the first inner corner."""
    s = int(round(square_m * px_per_m))
    img = np.full(((rows + 3) * s, (cols + 3) * s), 255, np.uint8)
    for j in range(rows + 1):
        for i in range(cols + 1):
            if (i + j) % 2 == 0:
                img[(j + 1) * s : (j + 2) * s, (i + 1) * s : (i + 2) * s] = 0
    # pixel k's centre is at (k + 0.5) / px_per_m from the image's edge, 2 squares before
    # the first inner corner
    origin = -2 * square_m + 0.5 / px_per_m
    return img, (origin, origin)


def charuco_image(board, px_per_m):
    """The ChArUco board flat (OpenCV's own drawing), pixel (0, 0)'s centre in m."""
    cols, rows = board.getChessboardSize()
    sq = board.getSquareLength()
    size = (int(round(cols * sq * px_per_m)), int(round(rows * sq * px_per_m)))
    img = board.generateImage(size, marginSize=0, borderBits=1)
    pad = int(round(sq * px_per_m / 2))  # a white margin around, as printed
    img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    return img, (-pad / px_per_m + 0.5 / px_per_m, -pad / px_per_m + 0.5 / px_per_m)


def poses(K, size, board_wh, n=14, distance=(0.55, 0.85), seed=3):
    """``n`` board poses spread over the image (its corners and edges too), tilted up to
    35 degrees, at the given distances: (rvec, tvec) of the board's origin."""
    rng = np.random.default_rng(seed)
    w, h = size
    targets = [(u, v) for v in (0.22, 0.5, 0.78) for u in (0.2, 0.5, 0.8)]
    targets += [(0.3, 0.3), (0.7, 0.7), (0.3, 0.7), (0.7, 0.3), (0.5, 0.5)]
    out = []
    for k in range(n):
        u, v = targets[k % len(targets)]
        z = rng.uniform(*distance)
        tilt = np.radians(rng.uniform(-35, 35, size=2))
        spin = np.radians(rng.uniform(-20, 20))
        R, _ = cv2.Rodrigues(np.array([tilt[0], tilt[1], 0.0]))
        Rz, _ = cv2.Rodrigues(np.array([0.0, 0.0, spin]))
        R = R @ Rz
        centre = np.array([(u * w - K[0, 2]) / K[0, 0] * z, (v * h - K[1, 2]) / K[1, 1] * z, z])
        t = centre - R @ np.array([board_wh[0] / 2, board_wh[1] / 2, 0.0])
        out.append((cv2.Rodrigues(R)[0].ravel(), t))
    return out
