"""The virtual overhead camera: the tank from above with the two head markers.

It stands in for the paper's overhead camera (30 Hz, 1.5 m above a 3.0 x 2.0 m tank):
it renders water, the dark head and the two markers at the simulated head pose, and can
add what a real rig has: sensor noise, blur, a lighting gradient, an occluded marker and
distractor blobs of a marker's colour. The view is the tracker's default calibration: the
image corners are the tank corners, the tank's x to the right of the image and y up it
(pixel (u, v) with u = x / 3.0 * W, v = (2.0 - y) / 2.0 * H; pixel centres at half
integers). It does not import the tracker.

Markers sit on the head's axis, ``marker_distance_m / 2`` ahead of and behind the centre of
the head (the origin of ``fish_head``): the front one red, the rear one green. Body markers
(``body_points``: chain point names, ``joint_1`` .. ``joint_n`` and ``tail_tip``; blue by
default) sit on the midline at those points of the link chain laid out from the head pose
and the joint angles (``render(x, y, yaw, joint_angles)``; without angles none are drawn);
under them the fish's body is drawn (``body_outline``), grey, at the robot file's widths: a
tapered capsule per link, each link's half-width at its front joint, the head's at the head's
centre and the tail's constant to the tail tip (the prototype: 40 mm to ``joint_4``, down to
the 5 mm tail fin at ``joint_5``).

**A lens** (:class:`fish_msgs_py.lens.Lens`, the plumb_bob model): with any of ``k1, k2, p1,
p2, k3`` set, the camera is a pinhole ``camera_height_m`` above the tank's centre looking
straight down, its focal lengths the pinhole mapping above scaled by the largest factor at
which the distorted tank still fits in the image. For every output pixel the undistorted ray
is found once, at start (Newton's method over the whole pixel grid, with each pixel's
Jacobian for the supersamples): a table, so a frame costs what it did, and one shared by
every camera of the same size, height and lens in a process (:func:`ray_table`). Pixels beyond the
radius where the radial term folds back see nothing (black). ``vignetting`` darkens the image
towards its corners (that fraction of the brightness lost at the corners, quadratic in the
distance from the centre). :attr:`VirtualCamera.lens` is the true lens, what the camera_info
says (without distortion: the pinhole of the default mapping).

**Targets on the water plane**, drawn once at start into the background: a checkerboard
(``board``: ``checkerboard:COLSxROWS:SQUARE_M[:X:Y[:YAW_DEG[:TILT_DEG]]]``, OpenCV's pattern
size of inner corners, centred at X, Y (default the tank's centre), turned by YAW and tilted
by TILT about its own x axis, with a white margin of one square) and ArUco markers (``aruco``:
(id, x, y, side_m) each, OpenCV's ``DICT_4X4_50`` bitmaps with a white quiet zone of one
cell; they need OpenCV).
"""

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from fish_dynamics_sim.errors import CameraError
from fish_msgs_py.lens import Lens, LensError
from fish_msgs_py.robot import PROTOTYPE

TANK_SIZE_M = PROTOTYPE.tank.size
ENCODINGS = ('rgb8', 'bgr8', 'mono8')

#: What ``occlude`` may hide.
OCCLUDE = ('', 'front', 'rear', 'both')
#: The checkerboard's and the ArUco markers' colours (RGB).
BLACK_RGB, WHITE_RGB = (20, 20, 20), (235, 235, 235)
#: OpenCV's ArUco dictionary of the markers drawn.
ARUCO_DICTIONARY = 'DICT_4X4_50'


@dataclass(frozen=True)
class Board:
    """A checkerboard: ``cols`` x ``rows`` inner corners (OpenCV's pattern size), squares of
    ``square_m``, centred at (x, y) on the water plane, turned by ``yaw_deg`` and tilted by
    ``tilt_deg`` about its own x axis (its +y edge raised)."""

    cols: int
    rows: int
    square_m: float
    x: float
    y: float
    yaw_deg: float = 0.0
    tilt_deg: float = 0.0

    @classmethod
    def parse(cls, text, tank_size=TANK_SIZE_M):
        """``checkerboard:COLSxROWS:SQUARE_M[:X:Y[:YAW_DEG[:TILT_DEG]]]`` -> a Board."""
        parts = str(text).split(':')
        usage = (
            'a board is checkerboard:COLSxROWS:SQUARE_M[:X:Y[:YAW_DEG[:TILT_DEG]]] (inner '
            'corners, m, deg), e.g. checkerboard:9x6:0.12'
        )
        if parts[0] != 'checkerboard' or len(parts) not in (3, 5, 6, 7):
            raise CameraError(f'camera board {text!r}: {usage}')
        try:
            cols, rows = (int(v) for v in parts[1].lower().split('x'))
            values = [float(v) for v in parts[2:]]
        except ValueError:
            raise CameraError(f'camera board {text!r}: {usage}') from None
        square = values[0]
        x, y = values[1:3] if len(values) >= 3 else (0.5 * tank_size[0], 0.5 * tank_size[1])
        board = cls(cols, rows, square, x, y, *values[3:])
        if not (2 <= cols <= 64 and 2 <= rows <= 64):
            raise CameraError(f'camera board {text!r}: 2..64 inner corners a side; {usage}')
        if not 0 < square <= 1.0:
            raise CameraError(f'camera board {text!r}: the square is 0..1 m, received {square}')
        if not abs(board.tilt_deg) < 80:
            raise CameraError(f'camera board {text!r}: the tilt is -80..80 deg')
        return board

    def axes(self):
        """Centre, x axis and y axis of the board in tank coordinates (3-vectors)."""
        yaw, tilt = math.radians(self.yaw_deg), math.radians(self.tilt_deg)
        e1 = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        e2 = math.cos(tilt) * np.array([-math.sin(yaw), math.cos(yaw), 0.0]) + math.sin(
            tilt
        ) * np.array([0.0, 0.0, 1.0])
        return np.array([self.x, self.y, 0.0]), e1, e2

    def corners(self):
        """The inner corners in tank coordinates, (rows * cols, 3): row by row, each row
        along the board's x axis, the rows along its y axis (board frame, from -x, -y)."""
        c, e1, e2 = self.axes()
        a = (np.arange(self.cols) - 0.5 * (self.cols - 1)) * self.square_m
        b = (np.arange(self.rows) - 0.5 * (self.rows - 1)) * self.square_m
        aa, bb = np.meshgrid(a, b)
        return c + aa.reshape(-1, 1) * e1 + bb.reshape(-1, 1) * e2


@dataclass
class CameraConfig:
    """What the virtual camera sees and how (colours RGB 0..255, lengths m, pixels px)."""

    width: int = 640
    height: int = 480
    tank_size: tuple = TANK_SIZE_M
    encoding: str = 'rgb8'
    marker_distance_m: float = PROTOTYPE.markers.distance_m
    marker_radius_m: float = PROTOTYPE.markers.radius_m
    front_rgb: tuple = (225, 45, 40)
    rear_rgb: tuple = (40, 190, 75)
    water_rgb: tuple = (95, 115, 130)
    head_rgb: tuple = (70, 72, 78)
    head_semi_axes_m: tuple = (0.5 * PROTOTYPE.head_length_m, 0.02)  # half the head; half
    # its width
    noise_sigma: float = 0.0  # per channel, in 0..255 units
    blur_sigma_px: float = 0.0
    lighting_gradient: float = 0.0  # brightness falls by this fraction from left to right
    occlude: str = ''  # '', 'front', 'rear' or 'both'
    distractors: list = field(default_factory=list)  # [(x, y, 'front'|'rear'), ...]
    supersample: int = 4
    body_points: tuple = ()  # chain point names to draw body markers at; () none
    body_rgb: tuple = (45, 60, 225)
    body_marker_radius_m: float = PROTOTYPE.body_markers.radius_m
    head_length_m: float = PROTOTYPE.head_length_m
    link_lengths_m: tuple = PROTOTYPE.driven_link_lengths_m
    joint_names: tuple = PROTOTYPE.joints
    body_outline: bool = True  # the body under the body markers (when they are drawn)
    fish_rgb: tuple = (160, 160, 160)  # mono8: drawn as (110, 110, 110), below the marker
    # threshold
    link_widths_m: tuple = PROTOTYPE.width_m  # half-widths, head first
    # the lens: plumb_bob coefficients, the camera's height above the water, vignetting
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0
    camera_height_m: float = 1.5
    vignetting: float = 0.0  # brightness lost at the image corners (fraction)
    board: str = ''  # '' or checkerboard:COLSxROWS:SQUARE_M[:X:Y[:YAW_DEG[:TILT_DEG]]]
    aruco: tuple = ()  # ((id, x, y, side_m), ...)

    @property
    def distorted(self):
        return any(v != 0 for v in (self.k1, self.k2, self.p1, self.p2, self.k3))

    def check(self):
        if self.encoding not in ENCODINGS:
            raise CameraError(
                f'camera encoding must be one of {", ".join(ENCODINGS)}, '
                f'received {self.encoding!r}'
            )
        if self.occlude not in OCCLUDE:
            raise CameraError(
                f"camera occlude must be '', 'front', 'rear' or 'both', received {self.occlude!r}"
            )
        if not (16 <= self.width <= 8192 and 16 <= self.height <= 8192):
            raise CameraError(
                f'camera size must be 16..8192 px a side, received {self.width} x {self.height}'
            )
        if not 0 <= self.lighting_gradient < 1:
            raise CameraError(f'lighting_gradient must be 0..1, received {self.lighting_gradient}')
        if not 0 <= self.vignetting < 1:
            raise CameraError(
                f'camera vignetting is the fraction of brightness lost at the image corners, '
                f'0..1, received {self.vignetting}'
            )
        if self.noise_sigma < 0 or self.blur_sigma_px < 0:
            raise CameraError('noise_sigma and blur_sigma_px must be >= 0')
        if not 0.1 <= self.camera_height_m <= 100:
            raise CameraError(
                f'camera_height_m must be 0.1..100 m, received {self.camera_height_m}'
            )
        for name in ('k1', 'k2', 'p1', 'p2', 'k3'):
            v = getattr(self, name)
            if not (math.isfinite(v) and abs(v) <= 10):
                raise CameraError(f'camera lens {name} must be -10..10, received {v}')
        known = tuple(self.joint_names) + ('tail_tip',)
        unknown = [p for p in self.body_points if p not in known]
        if unknown:
            raise CameraError(
                f'camera body marker points {unknown} are not chain points; '
                f'known: {", ".join(known)}'
            )
        if self.body_points and not 0 < self.body_marker_radius_m < 0.5:
            raise CameraError(
                f'camera body marker radius must be 0..0.5 m, received {self.body_marker_radius_m}'
            )
        if len(self.body_rgb) != 3 or not all(0 <= v <= 255 for v in self.body_rgb):
            raise CameraError(
                f'camera body marker colour is three values 0..255, received {list(self.body_rgb)}'
            )
        if len(self.link_widths_m) != len(self.link_lengths_m) + 1:
            raise CameraError(
                f'camera link_widths_m: one half-width per link, head first '
                f'({len(self.link_lengths_m) + 1}), received {len(self.link_widths_m)}'
            )
        if self.board:
            Board.parse(self.board, self.tank_size)
        for marker in self.aruco:
            if len(marker) != 4 or not 0 <= int(marker[0]) < 50 or not 0 < marker[3] <= 2:
                raise CameraError(
                    f'camera ArUco marker {list(marker)}: (id 0..49 of {ARUCO_DICTIONARY}, x, '
                    'y, side 0..2 m)'
                )
        return self


def lens_for(c):
    """The true lens of a config: K of the pinhole ``camera_height_m`` above the tank's
    centre, scaled (with distortion) so that the distorted tank just fits the image."""
    length, breadth = c.tank_size
    z = c.camera_height_m
    fx, fy = c.width * z / length, c.height * z / breadth
    base = Lens(c.width, c.height, fx, fy, 0.5 * c.width - 0.5, 0.5 * c.height - 0.5)
    if not c.distorted:
        return base
    lens = Lens(c.width, c.height, fx, fy, base.cx, base.cy, c.k1, c.k2, c.p1, c.p2, c.k3)
    corner = math.hypot(0.5 * length, 0.5 * breadth) / z  # the tank's corners, normalised
    fold = lens.fold_radius(limit=2 * corner)
    if fold <= corner * 1.02:
        raise CameraError(
            f'camera lens k1={c.k1:g}, k2={c.k2:g}, k3={c.k3:g} folds the image back at a '
            f'normalised radius of {fold:.3f}, within the tank, whose corners are at '
            f'{corner:.3f} with camera_height_m = {z:g}: raise camera_height_m to at least '
            f'{math.hypot(0.5 * length, 0.5 * breadth) / fold * 1.03:.2f} m, or weaken the lens'
        )
    t = np.linspace(0.0, 1.0, 401)
    edge_x = np.concatenate([t * length, np.full_like(t, length), t * length, np.zeros_like(t)])
    edge_y = np.concatenate([np.zeros_like(t), t * breadth, np.full_like(t, breadth), t * breadth])
    xd, yd = lens.distort((edge_x - 0.5 * length) / z, (0.5 * breadth - edge_y) / z)
    scale = min(
        0.5 * c.width / (fx * np.max(np.abs(xd))), 0.5 * c.height / (fy * np.max(np.abs(yd)))
    )
    return Lens(c.width, c.height, scale * fx, scale * fy, base.cx, base.cy, *lens.coefficients)


def aruco_bitmap(marker_id, dictionary=ARUCO_DICTIONARY):
    """The 6 x 6 cells (4 x 4 bits and the black border) of an ArUco marker, True = white."""
    try:
        import cv2
    except ImportError:
        raise CameraError(
            'drawing ArUco markers needs OpenCV: pip install opencv-python-headless (the '
            "suite's [camera] extra)"
        ) from None
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    return cv2.aruco.generateImageMarker(d, int(marker_id), 6, borderBits=1) > 127


@functools.lru_cache(maxsize=2)
def ray_table(width, height, tank_size, camera_height_m, lens):
    """The lens camera's ray table (see :meth:`VirtualCamera._ray_table`), computed once per
    process for each (size, tank, height, lens): Newton's method over every pixel takes
    seconds at 1280 x 720, the table is the same for every camera of that lens (a new board
    or ArUco layout, a new noise seed). The arrays are read-only."""
    length, breadth = tank_size
    z = camera_height_m
    jj, ii = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    xn, yn = lens.undistort((jj - lens.cx) / lens.fx, (ii - lens.cy) / lens.fy)
    dark = ~np.isfinite(xn)
    xn, yn = np.where(dark, 0.0, xn), np.where(dark, 0.0, yn)
    a, b, cc, d = lens.jacobian(xn, yn)
    det = a * d - b * cc
    det = np.where(dark | (det == 0), 1.0, det)
    # d(xn, yn)/d(u, v) = J^-1 diag(1/fx, 1/fy); tank x = L/2 + z xn, y = B/2 - z yn
    dxdu, dxdv = z * d / det / lens.fx, -z * b / det / lens.fy
    dydu, dydv = z * cc / det / lens.fx, -z * a / det / lens.fy
    x = 0.5 * length + z * xn
    y = 0.5 * breadth - z * yn
    f32 = np.float32
    table = (
        x.astype(f32),
        y.astype(f32),
        np.stack([dxdu, dxdv, dydu, dydv]).astype(f32),
        (xn, yn),
        dark,
    )
    for array in (*table[:3], *table[3], table[4]):
        array.setflags(write=False)
    return table


class VirtualCamera:
    """Renders frames of the tank (see the module doc).

    Args:
        config: a :class:`CameraConfig`.
        rng: a ``numpy.random.Generator`` or a seed (for the noise).
    """

    def __init__(self, config=None, rng=None):
        self.config = (config or CameraConfig()).check()
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        c = self.config
        try:
            self.lens = lens_for(c)
        except LensError as exc:
            raise CameraError(str(exc)) from None
        self.scale = (c.width / c.tank_size[0], c.height / c.tank_size[1])  # px per m
        u = (np.arange(c.width) + 0.5) / c.width
        light = np.broadcast_to((1.0 - c.lighting_gradient * u)[None, :], (c.height, c.width))
        light = light.astype(np.float32)
        if c.vignetting > 0:
            du = (np.arange(c.width) + 0.5 - 0.5 * c.width) / (0.5 * c.width)
            dv = (np.arange(c.height) + 0.5 - 0.5 * c.height) / (0.5 * c.height)
            rho2 = (du[None, :] ** 2 + dv[:, None] ** 2) / 2.0  # 1 at the corners
            light = light * (1.0 - c.vignetting * rho2).astype(np.float32)
        self._table = self._ray_table() if c.distorted else None
        if self._table is not None:
            light = np.where(self._table[4], 0.0, light).astype(np.float32)
        self.light = light  # (H, W): the gradient, the vignetting, black beyond the lens
        water = np.asarray(c.water_rgb, dtype=np.float32)
        self._bg_frame = np.clip(np.rint(light[..., None] * water), 0, 255).astype(np.uint8)
        self._draw_targets()

    # --- geometry -----------------------------------------------------------------------

    def _ray_table(self):
        """Per pixel centre: the tank point its ray meets on the water plane and that
        point's derivatives by u and v (float32), and where no ray comes (the fold). Shared,
        read-only, by every camera of the same size, tank, height and lens (see
        :func:`ray_table`)."""
        c = self.config
        return ray_table(c.width, c.height, tuple(c.tank_size), c.camera_height_m, self.lens)

    def project(self, xyz):
        """(N, 3) tank points (z up from the water plane) -> (N, 2) image pixels."""
        c, lens = self.config, self.lens
        p = np.asarray(xyz, dtype=float).reshape(-1, 3)
        depth = c.camera_height_m - p[:, 2]
        xn = (p[:, 0] - 0.5 * c.tank_size[0]) / depth
        yn = (0.5 * c.tank_size[1] - p[:, 1]) / depth
        xd, yd = lens.distort(xn, yn)
        return np.column_stack([lens.fx * xd + lens.cx + 0.5, lens.fy * yd + lens.cy + 0.5])

    def to_pixels(self, x, y):
        """Tank metres (water plane) -> continuous pixel coordinates (u right, v down)."""
        c = self.config
        if self._table is None:
            return x * self.scale[0], (c.tank_size[1] - y) * self.scale[1]
        scalar = np.ndim(x) == 0 and np.ndim(y) == 0
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        uv = self.project(np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)]))
        if scalar:
            return float(uv[0, 0]), float(uv[0, 1])
        return uv[:, 0].reshape(x.shape), uv[:, 1].reshape(x.shape)

    def marker_positions(self, x, y, yaw):
        """Tank positions of the front and rear markers for head pose (x, y, yaw)."""
        half = 0.5 * self.config.marker_distance_m
        d = np.array([math.cos(yaw), math.sin(yaw)])
        return np.array([x, y]) + half * d, np.array([x, y]) - half * d

    def chain_points(self, x, y, yaw, joint_angles):
        """{chain point name: tank (x, y)} of the joints and the tail tip (contract's sign)."""
        c = self.config
        theta = yaw + math.pi
        p = np.array([x, y]) + 0.5 * c.head_length_m * np.array([math.cos(theta), math.sin(theta)])
        out = {}
        names = tuple(c.joint_names) + ('tail_tip',)
        for name, length, alpha in zip(
            names, tuple(c.link_lengths_m) + (0.0,), tuple(joint_angles) + (0.0,), strict=True
        ):
            out[name] = p
            theta += alpha
            p = p + length * np.array([math.cos(theta), math.sin(theta)])
        return out

    def body_capsules(self, x, y, yaw, joint_angles):
        """The body's outline as tapered capsules (x0, y0, r0, x1, y1, r1), head to tail:
        from the head's centre at the head's half-width, each link from its front joint at
        its own half-width to the next joint at the next link's, the last link constant."""
        c = self.config
        chain = self.chain_points(x, y, yaw, joint_angles)
        nodes = [np.array([x, y])] + [chain[n] for n in tuple(c.joint_names) + ('tail_tip',)]
        w = tuple(c.link_widths_m)
        radii = list(w) + [w[-1]]
        return [(*nodes[k], radii[k], *nodes[k + 1], radii[k + 1]) for k in range(len(nodes) - 1)]

    # --- frames ---------------------------------------------------------------------------

    def render(self, x, y, yaw, joint_angles=None):
        """One frame for head pose (x, y, yaw) in ``tank`` and, when body markers are drawn,
        the joint angles (rad, head to tail): (H, W, 3) or (H, W) uint8."""
        c = self.config
        frame = self._bg_frame.copy()
        front, rear = self.marker_positions(x, y, yaw)
        mono = c.encoding == 'mono8'
        body = c.body_points and joint_angles is not None
        if body and c.body_outline:
            self._draw(
                frame, [('capsules', self.body_capsules(x, y, yaw, joint_angles), c.fish_rgb)]
            )
        shapes = [('ellipse', (x, y, yaw) + tuple(c.head_semi_axes_m), c.head_rgb)]
        marker_rgb = {
            'front': (250, 250, 250) if mono else c.front_rgb,
            'rear': (250, 250, 250) if mono else c.rear_rgb,
        }
        # on a monochrome rig the front marker is the bigger one (the tracker's rule)
        radius = {'front': c.marker_radius_m * (1.4 if mono else 1.0), 'rear': c.marker_radius_m}
        for name, pos in (('front', front), ('rear', rear)):
            if c.occlude not in (name, 'both'):
                shapes.append(('disc', (pos[0], pos[1], radius[name]), marker_rgb[name]))
        self._draw(frame, shapes)
        if body:
            points = self.chain_points(x, y, yaw, joint_angles)
            rgb = (160, 160, 160) if mono else c.body_rgb
            for name in c.body_points:  # one small patch each, not one over the whole body
                self._draw(
                    frame,
                    [('disc', (points[name][0], points[name][1], c.body_marker_radius_m), rgb)],
                )
        for dx, dy, which in c.distractors:
            self._draw(frame, [('disc', (dx, dy, radius[which]), marker_rgb[which])])
        if c.noise_sigma > 0:
            noise = self.rng.standard_normal(frame.shape, dtype=np.float32)
            noise *= c.noise_sigma
            noise += frame
            frame = np.clip(noise, 0, 255, out=noise).astype(np.uint8)
        if mono:
            return np.clip(
                frame.astype(np.float32) @ np.array([0.299, 0.587, 0.114], dtype=np.float32),
                0,
                255,
            ).astype(np.uint8)
        if c.encoding == 'bgr8':
            return np.ascontiguousarray(frame[:, :, ::-1])
        return frame

    def _grid(self, u0, u1, v0, v1):
        """Tank x, y of the supersamples of pixels [u0, u1) x [v0, v1): broadcastable
        arrays (a row and a column without a lens), (rows * s, columns * s)."""
        c = self.config
        s = c.supersample
        sub = (np.arange(s) + 0.5) / s
        if self._table is None:
            us = (np.arange(u0, u1)[:, None] + sub[None, :]).ravel()
            vs = (np.arange(v0, v1)[:, None] + sub[None, :]).ravel()
            return us[None, :] / self.scale[0], c.tank_size[1] - vs[:, None] / self.scale[1]
        x, y, j = self._table[0], self._table[1], self._table[2]
        d = (sub - 0.5).astype(np.float32)
        nv, nu = v1 - v0, u1 - u0
        sl = (slice(v0, v1), slice(u0, u1))

        def expand(base, du, dv):
            out = (
                base[sl][:, None, :, None]
                + du[sl][:, None, :, None] * d[None, None, None, :]
                + dv[sl][:, None, :, None] * d[None, :, None, None]
            )
            return out.reshape(nv * s, nu * s)

        return expand(x, j[0], j[1]), expand(y, j[2], j[3])

    def _draw(self, frame, shapes):
        """Blend anti-aliased shapes into one patch of ``frame`` (lit, then blurred)."""
        c = self.config
        boxes = [self._bbox(kind, params) for kind, params, _ in shapes]
        margin = int(math.ceil(3 * c.blur_sigma_px)) + 2
        u0 = max(min(b[0] for b in boxes) - margin, 0)
        u1 = min(max(b[1] for b in boxes) + margin, c.width)
        v0 = max(min(b[2] for b in boxes) - margin, 0)
        v1 = min(max(b[3] for b in boxes) + margin, c.height)
        if u1 <= u0 or v1 <= v0:
            return
        patch = frame[v0:v1, u0:u1].astype(np.float32)
        light = self.light[v0:v1, u0:u1, None]
        s = c.supersample
        X, Y = self._grid(u0, u1, v0, v1)
        for kind, params, rgb in shapes:
            if kind == 'capsules':
                inside = self._inside_capsules(params, X, Y, (u0, u1, v0, v1))
            else:
                inside = self._inside(kind, params, X, Y)
            cover = inside.reshape(v1 - v0, s, u1 - u0, s).mean(axis=(1, 3)).astype(np.float32)
            colour = np.asarray(rgb, dtype=np.float32)[None, None, :] * light
            patch += cover[..., None] * (colour - patch)
        if c.blur_sigma_px > 0:
            patch = ndimage.gaussian_filter(
                patch, sigma=(c.blur_sigma_px, c.blur_sigma_px, 0), mode='nearest'
            )
        frame[v0:v1, u0:u1] = np.clip(np.rint(patch), 0, 255).astype(np.uint8)

    def _inside_capsules(self, capsules, X, Y, box):
        """The union of tapered capsules on the supersample grid, each tested only within
        its own pixel box."""
        u0, u1, v0, v1 = box
        s = self.config.supersample
        shape = ((v1 - v0) * s, (u1 - u0) * s)
        X, Y = np.broadcast_to(X, shape), np.broadcast_to(Y, shape)
        inside = np.zeros(shape, dtype=bool)
        for cap in capsules:
            bu0, bu1, bv0, bv1 = self._bbox('capsule', cap)
            r0, r1 = max(bv0 - v0, 0) * s, max(min(bv1 - v0, v1 - v0), 0) * s
            c0, c1 = max(bu0 - u0, 0) * s, max(min(bu1 - u0, u1 - u0), 0) * s
            if r1 <= r0 or c1 <= c0:
                continue
            px, py = X[r0:r1, c0:c1], Y[r0:r1, c0:c1]
            ax, ay, ra, bx, by, rb = cap
            dx, dy = bx - ax, by - ay
            t = np.clip(((px - ax) * dx + (py - ay) * dy) / max(dx * dx + dy * dy, 1e-12), 0, 1)
            ex, ey = px - ax - t * dx, py - ay - t * dy
            r = ra + t * (rb - ra)
            inside[r0:r1, c0:c1] |= ex * ex + ey * ey <= r * r
        return inside

    def _bbox(self, kind, params):
        if kind == 'capsules':
            boxes = [self._bbox('capsule', p) for p in params]
            return (
                min(b[0] for b in boxes),
                max(b[1] for b in boxes),
                min(b[2] for b in boxes),
                max(b[3] for b in boxes),
            )
        if kind == 'capsule':
            ax, ay, ra, bx, by, rb = params
            r = max(ra, rb)
            xs = np.array([min(ax, bx) - r, max(ax, bx) + r])
            ys = np.array([min(ay, by) - r, max(ay, by) + r])
        else:
            reach = max(params[3], params[4]) if kind == 'ellipse' else params[2]
            xs = np.array([params[0] - reach, params[0] + reach])
            ys = np.array([params[1] - reach, params[1] + reach])
        if self._table is None:
            us, vs = self.to_pixels(xs, ys)
            ru = rv = 1
        else:  # the distorted box's corners and edge midpoints
            gx, gy = np.meshgrid(np.linspace(*xs, 3), np.linspace(*ys, 3))
            us, vs = self.to_pixels(gx.ravel(), gy.ravel())
            ru = rv = 2
        return (
            int(math.floor(np.min(us))) - ru,
            int(math.ceil(np.max(us))) + ru,
            int(math.floor(np.min(vs))) - rv,
            int(math.ceil(np.max(vs))) + rv,
        )

    @staticmethod
    def _inside(kind, params, X, Y):
        if kind == 'disc':
            x, y, r = params
            return (X - x) ** 2 + (Y - y) ** 2 <= r * r
        x, y, yaw, a, b = params
        ca, sa = math.cos(yaw), math.sin(yaw)
        dx, dy = X - x, Y - y
        along, across = dx * ca + dy * sa, -dx * sa + dy * ca
        return (along / a) ** 2 + (across / b) ** 2 <= 1.0

    # --- targets on the water plane (drawn once, into the background) --------------------

    def board(self):
        """The :class:`Board` drawn, or None."""
        c = self.config
        return Board.parse(c.board, c.tank_size) if c.board else None

    def _draw_targets(self):
        c = self.config
        planes = []  # (centre, e1, e2, [(half_a, half_b, cells or None), ...])
        board = self.board()
        if board is not None:
            centre, e1, e2 = board.axes()
            cells = np.indices((board.rows + 1, board.cols + 1)).sum(axis=0) % 2 == 1
            half = (
                0.5 * (board.cols + 3) * board.square_m,
                0.5 * (board.rows + 3) * board.square_m,
            )
            inner = (
                0.5 * (board.cols + 1) * board.square_m,
                0.5 * (board.rows + 1) * board.square_m,
            )
            planes.append((centre, e1, e2, half, inner, cells))
        for marker_id, mx, my, side in c.aruco:
            cells = aruco_bitmap(marker_id)[::-1]  # row 0 at the board's -y (the image bottom)
            e1, e2 = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
            half = (side * 8 / 12, side * 8 / 12)
            planes.append((np.array([mx, my, 0.0]), e1, e2, half, (side / 2, side / 2), cells))
        if not planes:
            return
        frame = self._bg_frame.astype(np.float32)
        for centre, e1, e2, half, inner, cells in planes:
            self._draw_plane(frame, centre, e1, e2, half, inner, cells)
        if c.blur_sigma_px > 0:
            frame = ndimage.gaussian_filter(
                frame, sigma=(c.blur_sigma_px, c.blur_sigma_px, 0), mode='nearest'
            )
        self._bg_frame = np.clip(np.rint(frame), 0, 255).astype(np.uint8)

    def _plane_coords(self, u0, u1, v0, v1, centre, e1, e2):
        """The board coordinates (a, b) where the supersamples' rays meet a plane."""
        c = self.config
        length, breadth = c.tank_size
        s = c.supersample
        if self._table is None:
            X, Y = self._grid(u0, u1, v0, v1)
            X, Y = np.broadcast_arrays(X, Y)
            # the rays through the water-plane points, from the camera
            xn = (X - 0.5 * length) / c.camera_height_m
            yn = (0.5 * breadth - Y) / c.camera_height_m
        else:
            xn0, yn0 = self._table[3]
            jac = self.lens.jacobian(xn0[v0:v1, u0:u1], yn0[v0:v1, u0:u1])
            a, b, cc, dd = jac
            det = np.where(a * dd - b * cc == 0, 1.0, a * dd - b * cc)
            lens = self.lens
            d = (np.arange(s) + 0.5) / s - 0.5
            nv, nu = v1 - v0, u1 - u0

            def expand(base, du, dv):
                out = (
                    base[:, None, :, None]
                    + du[:, None, :, None] * d[None, None, None, :]
                    + dv[:, None, :, None] * d[None, :, None, None]
                )
                return out.reshape(nv * s, nu * s)

            xn = expand(xn0[v0:v1, u0:u1], dd / det / lens.fx, -b / det / lens.fy)
            yn = expand(yn0[v0:v1, u0:u1], -cc / det / lens.fx, a / det / lens.fy)
        origin = np.array([0.5 * length, 0.5 * breadth, c.camera_height_m])
        normal = np.cross(e1, e2)
        ray = np.stack([xn, -yn, -np.ones_like(xn)], axis=-1)
        lam = float(normal @ (centre - origin)) / (ray @ normal)
        hit = origin + lam[..., None] * ray - centre
        return hit @ e1, hit @ e2

    def _draw_plane(self, frame, centre, e1, e2, half, inner, cells):
        """A white rectangle (half-sides ``half``) holding a grid of black and white cells
        (True: white) over ``inner``, blended into ``frame`` in bands of rows."""
        c = self.config
        s = c.supersample
        corners = [
            centre + sa * half[0] * e1 + sb * half[1] * e2 for sa in (-1, 1) for sb in (-1, 1)
        ]
        uv = self.project(np.array(corners))
        u0 = max(int(np.floor(uv[:, 0].min())) - 3, 0)
        u1 = min(int(np.ceil(uv[:, 0].max())) + 3, c.width)
        v0 = max(int(np.floor(uv[:, 1].min())) - 3, 0)
        v1 = min(int(np.ceil(uv[:, 1].max())) + 3, c.height)
        rows, cols = cells.shape
        white = np.asarray(WHITE_RGB, dtype=np.float32)
        black = np.asarray(BLACK_RGB, dtype=np.float32)
        for b0 in range(v0, v1, 32):
            b1 = min(b0 + 32, v1)
            a, b = self._plane_coords(u0, u1, b0, b1, centre, e1, e2)
            on = (np.abs(a) <= half[0]) & (np.abs(b) <= half[1])
            ci = np.floor((a + inner[0]) / (2 * inner[0]) * cols).astype(int)
            ri = np.floor((b + inner[1]) / (2 * inner[1]) * rows).astype(int)
            grid = (ci >= 0) & (ci < cols) & (ri >= 0) & (ri < rows)
            dark = grid & ~cells[np.clip(ri, 0, rows - 1), np.clip(ci, 0, cols - 1)]
            shape = (b1 - b0, s, u1 - u0, s)
            cover_on = on.reshape(shape).mean(axis=(1, 3))[..., None]
            cover_dark = (on & dark).reshape(shape).mean(axis=(1, 3))[..., None]
            light = self.light[b0:b1, u0:u1, None]
            patch = frame[b0:b1, u0:u1]
            patch += cover_on * (white * light - patch) + cover_dark * (black - white) * light
