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
and the joint angles (``render(x, y, yaw, joint_angles)``; without angles none are drawn).
"""

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from fish_dynamics_sim.errors import CameraError
from fish_msgs_py.robot import PROTOTYPE

TANK_SIZE_M = PROTOTYPE.tank.size
ENCODINGS = ('rgb8', 'bgr8', 'mono8')

#: What ``occlude`` may hide.
OCCLUDE = ('', 'front', 'rear', 'both')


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
        if self.noise_sigma < 0 or self.blur_sigma_px < 0:
            raise CameraError('noise_sigma and blur_sigma_px must be >= 0')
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
        return self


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
        self.scale = (c.width / c.tank_size[0], c.height / c.tank_size[1])  # px per m
        u = (np.arange(c.width) + 0.5) / c.width
        self.light = (1.0 - c.lighting_gradient * u).astype(np.float32)  # per column
        water = np.asarray(c.water_rgb, dtype=np.float32)
        self.background = np.clip(self.light[None, :, None] * water, 0, 255).astype(np.float32)[
            0
        ]  # (W, 3): the background is the same down every column
        self._bg_frame = np.broadcast_to(
            np.rint(self.background)[None], (c.height, c.width, 3)
        ).astype(np.uint8)

    def to_pixels(self, x, y):
        """Tank metres -> continuous pixel coordinates (u right, v down)."""
        c = self.config
        return x * self.scale[0], (c.tank_size[1] - y) * self.scale[1]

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

    def render(self, x, y, yaw, joint_angles=None):
        """One frame for head pose (x, y, yaw) in ``tank`` and, when body markers are drawn,
        the joint angles (rad, head to tail): (H, W, 3) or (H, W) uint8."""
        c = self.config
        frame = self._bg_frame.copy()
        front, rear = self.marker_positions(x, y, yaw)
        mono = c.encoding == 'mono8'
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
        if c.body_points and joint_angles is not None:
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
        light = self.light[u0:u1][None, :, None]
        s = c.supersample
        sub = (np.arange(s) + 0.5) / s
        us = (np.arange(u0, u1)[:, None] + sub[None, :]).ravel()
        vs = (np.arange(v0, v1)[:, None] + sub[None, :]).ravel()
        X = us[None, :] / self.scale[0]
        Y = c.tank_size[1] - vs[:, None] / self.scale[1]
        for kind, params, rgb in shapes:
            inside = self._inside(kind, params, X, Y)
            cover = inside.reshape(v1 - v0, s, u1 - u0, s).mean(axis=(1, 3)).astype(np.float32)
            colour = np.asarray(rgb, dtype=np.float32)[None, None, :] * light
            patch += cover[..., None] * (colour - patch)
        if c.blur_sigma_px > 0:
            patch = ndimage.gaussian_filter(
                patch, sigma=(c.blur_sigma_px, c.blur_sigma_px, 0), mode='nearest'
            )
        frame[v0:v1, u0:u1] = np.clip(np.rint(patch), 0, 255).astype(np.uint8)

    def _bbox(self, kind, params):
        reach = max(params[3], params[4]) if kind == 'ellipse' else params[2]
        u, v = self.to_pixels(params[0], params[1])
        ru, rv = reach * self.scale[0] + 1, reach * self.scale[1] + 1
        return int(u - ru), int(math.ceil(u + ru)), int(v - rv), int(math.ceil(v + rv))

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
