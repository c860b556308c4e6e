"""The head tracker: two markers -> the head's pose, velocity and yaw rate, frame by frame.

Per frame (:meth:`Tracker.process`):

1. **Region of interest.** After a good frame, the markers are searched first in a box
   around their last pixel positions (``roi_margin_px`` around both), at full resolution.
2. **Full-frame search** when the region finds no valid pair (or there is no last pose):
   the colour thresholds run on every ``stride``-th pixel, each coarse component is
   refined at full resolution in its neighbourhood.
3. **Pair choice.** Among the front-colour and rear-colour candidates, the pair whose
   distance in the tank is within ``distance_tolerance`` of ``marker_distance_m`` and
   nearest to it (and, when there is a last pose, near it) wins; extra blobs of a marker's
   colour that break the distance constraint are ignored.
4. **Pose.** The position is the midpoint of the two markers (``position: midpoint``, the
   head centre when the markers sit symmetrically about it, as on the prototype and in the
   virtual camera) or the front marker (``position: front``); the heading points from the
   rear marker to the front one. An alpha-beta filter gives velocity and yaw rate; the pose
   itself is the frame's measurement, unfiltered.
5. **State.** ``tracking`` when a pair is found, else ``lost`` with the reason (which marker
   is missing, or no pair at the marker distance); the next good frame recovers.
6. **Body markers** (``body``, a :class:`~fish_tracker.body.BodyConfig`; None: none, and
   nothing of the above changes). With the head found, the blobs of the body colour are
   searched at full resolution in a box around the last frame's body markers (when all were
   found), else in the box the body can reach from the head; ordered head to tail along the
   chain and turned into joint angles and the midline by :mod:`fish_tracker.body`. A frame
   whose markers cannot be ordered gives no joints (``body_state`` says why), never a
   guessed order.

**The lens** (``lens``, a :class:`fish_msgs_py.lens.Lens`, or :meth:`Tracker.set_lens` at run
time; None: a pinhole): the marker centroids, found in the raw frame, are undistorted before
the homography (:class:`~fish_tracker.homography.LensHomography`); the frame itself never is,
so a frame costs what it did. The calibration points (``image_points``, or the image corners)
are raw pixels too, undistorted alike. A lens for another image size than the frames' is
refused with both sizes (:attr:`Tracker.lens_error`), and the one in use kept.

mono8 frames carry no colour: the markers are then the bright blobs (value >=
``mono_threshold``), and the larger blob is the front marker (make the front marker the
bigger one on a monochrome rig).
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np

from fish_msgs_py.robot import PROTOTYPE
from fish_tracker.body import BodyConfig, OrderError, measure
from fish_tracker.detect import (
    GREEN,
    RED,
    BlobLimits,
    MarkerColour,
    bright_mask,
    colour_masks,
    components,
    find_blobs,
)
from fish_tracker.errors import TrackerError
from fish_tracker.homography import (
    TANK_SIZE_M,
    Homography,
    LensHomography,
    default_image_points,
    default_tank_points,
)

POSITIONS = ('midpoint', 'front')
_COARSE = BlobLimits(min_area=1.0, max_area=1e12, min_fill=0.0, max_aspect=1e12)


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of the tracker (see the module doc); lengths in m, pixels in px."""

    front: MarkerColour = RED
    rear: MarkerColour = GREEN
    limits: BlobLimits = field(default_factory=BlobLimits)
    marker_distance_m: float = PROTOTYPE.markers.distance_m
    marker_radius_m: float = PROTOTYPE.markers.radius_m
    distance_tolerance: float = 0.3
    position: str = 'midpoint'
    roi_margin_px: float = 40.0
    coarse_stride: int = 0  # 0: from the marker's size in pixels
    mono_threshold: float = 0.55
    filter_alpha: float = 0.7
    filter_beta: float = 0.25
    filter_reset_s: float = 0.5
    image_points: tuple | None = None  # None: the image corners
    tank_points: tuple | None = None  # None: the tank's corners
    tank_size: tuple = TANK_SIZE_M  # for the default calibration, m
    body: BodyConfig | None = None  # the body markers; None: none
    lens: object = None  # a fish_msgs_py.lens.Lens: marker centroids undistorted; None: none

    def check(self):
        self.front.check('front marker')
        self.rear.check('rear marker')
        if not (self.marker_distance_m > 0 and math.isfinite(self.marker_distance_m)):
            raise TrackerError(f'marker_distance_m must be > 0, received {self.marker_distance_m}')
        if not 0 < self.distance_tolerance < 1:
            raise TrackerError(
                f'distance_tolerance is a fraction 0..1 of the marker '
                f'distance, received {self.distance_tolerance}'
            )
        if self.position not in POSITIONS:
            raise TrackerError(
                f'position must be one of {", ".join(POSITIONS)}, received {self.position!r}'
            )
        if not 0 <= self.coarse_stride <= 16:
            raise TrackerError(
                f'coarse_stride must be 0 (auto) .. 16, received {self.coarse_stride}'
            )
        if (self.image_points is None) != (self.tank_points is None):
            raise TrackerError('give both image_points and tank_points, or neither')
        if self.body is not None:
            self.body.check((self.front, self.rear))
        return self


@dataclass
class TrackResult:
    """What one frame gave. Angles in rad (CCW, tank frame), lengths in m, times in s."""

    found: bool
    state: str
    reason: str = ''
    x: float = math.nan
    y: float = math.nan
    yaw: float = math.nan
    vx: float = math.nan
    vy: float = math.nan
    yaw_rate: float = math.nan
    confidence: float = 0.0
    front_px: tuple | None = None
    rear_px: tuple | None = None
    search: str = ''
    candidates: tuple = (0, 0)
    processing_s: float = 0.0
    stamp: float = 0.0
    #: body markers (when configured): joint angles (n_joints,) rad, NaN where unmeasured,
    #: or None when the frame gave no body (no head, mono, or the markers not orderable)
    joint_angles: np.ndarray | None = None
    body_points: np.ndarray | None = None  # (count, 2) in tank, NaN where missing
    midline: np.ndarray | None = None  # the same points in fish_head
    head_centre: tuple | None = None  # the origin of fish_head in tank (the markers' middle)
    body_state: str = ''  # '' (no body markers), 'measured', or why not
    body_missing: int = 0  # markers missing from the ordered chain
    body_candidates: int = 0  # blobs of the body colour searched
    markers_tank: tuple | None = None  # the front and rear markers in tank, m


class AlphaBeta:
    """An alpha-beta filter of one coordinate (position and rate)."""

    def __init__(self, alpha, beta):
        self.alpha, self.beta = alpha, beta
        self.value = self.rate = None

    def update(self, measured, dt):
        if self.value is None or dt <= 0:
            self.value, self.rate = measured, 0.0 if self.rate is None else self.rate
            return self.value, self.rate
        predicted = self.value + self.rate * dt
        residual = measured - predicted
        self.value = predicted + self.alpha * residual
        self.rate = self.rate + self.beta * residual / dt
        return self.value, self.rate

    def reset(self):
        self.value = self.rate = None


class Tracker:
    """Frame-by-frame head tracker (see the module doc).

    Args:
        config: a :class:`TrackerConfig`.
    """

    def __init__(self, config=None):
        self.config = (config or TrackerConfig()).check()
        self._homography = None
        self._size = None
        self._last = None  # (front_px, rear_px, mid_tank) of the last good frame
        self._last_stamp = None
        self._yaw_unwrapped = None
        self._filters = [
            AlphaBeta(self.config.filter_alpha, self.config.filter_beta) for _ in range(3)
        ]
        self.frames = 0
        self.found = 0
        self.lost = 0
        self.last_reason = ''
        # body markers: frames measured, frames not orderable, markers and joints missing
        self.body_measured = 0
        self.body_unordered = 0
        self.body_markers_missing = 0
        self.body_joints_unmeasured = 0
        self.last_body_reason = ''
        self._last_body_px = None  # (count, 2) pixels of the last complete body
        self.lens = self.config.lens
        self.lens_error = ''  # why the last lens was refused ('' when none was)
        self._frame_size = None  # (width, height) of the last frame

    # --- the lens ----------------------------------------------------------------------

    def set_lens(self, lens):
        """Undistort the marker centroids with ``lens`` (a checked
        :class:`fish_msgs_py.lens.Lens`; None: none) from the next frame on.

        Raises:
            TrackerError: a lens for another image size than the frames' (the one in use
                is kept).
        """
        if lens is not None and self._frame_size is not None:
            self._check_lens_size(lens, *self._frame_size)
        self.lens, self.lens_error = lens, ''
        self._size = None  # the homography again, through this lens

    @staticmethod
    def _check_lens_size(lens, width, height):
        if (int(lens.width), int(lens.height)) != (width, height):
            raise TrackerError(
                f'the camera calibration is for {lens.width} x {lens.height} px, the frames '
                f'are {width} x {height} px: calibrate the camera at the resolution it '
                'streams (or set the camera to the calibrated one)'
            )

    # --- calibration -------------------------------------------------------------------

    def homography(self, width, height):
        """The pixel -> tank mapping for frames of this size: a :class:`Homography`, or,
        with a lens, a :class:`LensHomography` (the calibration points, raw image pixels
        like the markers', undistorted first)."""
        if self._size != (width, height):
            c = self.config
            if self.lens is not None:
                try:
                    self._check_lens_size(self.lens, width, height)
                except TrackerError as exc:  # a lens set before the first frame
                    self.lens, self.lens_error = None, str(exc)
            if c.image_points is None:
                image_points = default_image_points(width, height)
                tank_points = default_tank_points(c.tank_size)
            else:
                image_points, tank_points = c.image_points, c.tank_points
            if self.lens is None:
                self._homography = Homography.from_points(image_points, tank_points)
            else:
                try:
                    self._homography = LensHomography.from_points(
                        image_points, tank_points, self.lens
                    )
                except TrackerError as exc:
                    if c.image_points is not None:
                        raise
                    raise TrackerError(
                        f'{exc}; they are the default calibration (the image corners onto '
                        "the tank's): give image_points and tank_points of the tank seen "
                        'in the image'
                    ) from None
            self._size = (width, height)
            self._last = None
            self._last_body_px = None
        return self._homography

    def stride(self, width, height):
        if self.config.coarse_stride:
            return self.config.coarse_stride
        H = self.homography(width, height)
        centre = H.to_tank([width / 2, height / 2])
        diameter_px = 2 * self.config.marker_radius_m * H.pixels_per_metre(centre)
        # at least two coarse samples across a marker
        return int(np.clip(diameter_px // 2.5, 1, 4))

    # --- per frame ---------------------------------------------------------------------

    def process(self, image, kind='colour', timestamp=None):
        """Track one frame.

        Args:
            image: (H, W, 3) uint8 RGB (``kind='colour'``) or (H, W) uint8 (``'mono'``).
            timestamp: the frame's time, s (default: 1/30 s after the last frame).

        Returns:
            a :class:`TrackResult`.
        """
        start = time.perf_counter()
        image = np.asarray(image)
        if kind == 'colour' and (image.ndim != 3 or image.shape[2] != 3):
            raise TrackerError(f'a colour frame is (H, W, 3), received shape {image.shape}')
        if kind == 'mono' and image.ndim != 2:
            raise TrackerError(f'a mono frame is (H, W), received shape {image.shape}')
        if kind not in ('colour', 'mono'):
            raise TrackerError(f"kind is 'colour' or 'mono', received {kind!r}")
        if timestamp is None:
            timestamp = (self._last_stamp or 0.0) + 1 / 30
        h, w = image.shape[:2]
        self._frame_size = (w, h)
        H = self.homography(w, h)
        self.frames += 1
        result = None
        if self._last is not None:
            result = self._search_roi(image, kind, H)
        if result is None or not result.found:
            result = self._search_full(image, kind, H)
        result.stamp = float(timestamp)
        if self.config.body is not None:
            self._measure_body(image, kind, H, result)
        self._finish(result, timestamp)
        result.processing_s = time.perf_counter() - start
        return result

    def _search_roi(self, image, kind, H):
        front, rear, _ = self._last
        m = self.config.roi_margin_px
        h, w = image.shape[:2]
        u0 = int(max(min(front[0], rear[0]) - m, 0))
        u1 = int(min(max(front[0], rear[0]) + m, w))
        v0 = int(max(min(front[1], rear[1]) - m, 0))
        v1 = int(min(max(front[1], rear[1]) + m, h))
        if u1 - u0 < 2 or v1 - v0 < 2:
            return None
        patch = image[v0:v1, u0:u1]
        fronts, rears = self._candidates(patch, kind, (v0, u0), image.shape[:2])
        result = self._pair(fronts, rears, H)
        result.search = 'roi'
        return result

    def _search_full(self, image, kind, H):
        h, w = image.shape[:2]
        s = self.stride(w, h)
        coarse = image[::s, ::s]
        pad = s + 3
        found = ([], [])
        for which, mask in enumerate(self._masks(coarse, kind)):
            _, slices = components(mask)
            for sl in slices:
                if sl is None:
                    continue
                r0, r1 = max(sl[0].start * s - pad, 0), min(sl[0].stop * s + pad, h)
                c0, c1 = max(sl[1].start * s - pad, 0), min(sl[1].stop * s + pad, w)
                patch = image[r0:r1, c0:c1]
                blobs = self._candidates(patch, kind, (r0, c0), image.shape[:2])[which]
                for b in blobs:  # a blob found from two coarse components counts once
                    if all(abs(b.u - o.u) > 1 or abs(b.v - o.v) > 1 for o in found[which]):
                        found[which].append(b)
        result = self._pair(found[0], None if kind == 'mono' else found[1], H)
        result.search = 'full'
        return result

    def _masks(self, image, kind):
        if kind == 'mono':
            mask = bright_mask(image, self.config.mono_threshold)
            return (mask, np.zeros_like(mask))
        return tuple(colour_masks(image, (self.config.front, self.config.rear)))

    def _candidates(self, patch, kind, offset, frame_shape):
        limits = self.config.limits
        front_mask, rear_mask = self._masks(patch, kind)
        fronts = find_blobs(patch, front_mask, limits, offset, frame_shape=frame_shape)
        rears = (
            find_blobs(patch, rear_mask, limits, offset, frame_shape=frame_shape)
            if kind == 'colour'
            else None
        )
        return fronts, rears

    def _pair(self, fronts, rears, H):
        c = self.config
        mono = rears is None
        if mono:
            pairs = [(a, b) for i, a in enumerate(fronts) for b in fronts[i + 1 :]]
            pairs = [(a, b) if a.area >= b.area else (b, a) for a, b in pairs]
            counts = (len(fronts), len(fronts))
        else:
            pairs = [(f, r) for f in fronts for r in rears]
            counts = (len(fronts), len(rears))
        if not pairs:
            if mono:
                reason = f'{len(fronts)} bright blob(s): need two markers'
            elif not fronts and not rears:
                reason = 'neither marker found'
            elif not fronts:
                reason = 'front marker not found (occluded or out of its colour range?)'
            else:
                reason = 'rear marker not found (occluded or out of its colour range?)'
            return TrackResult(False, 'lost', reason, candidates=counts)
        best, best_score = None, math.inf
        # every candidate to the tank at once (one undistortion through a lens, not one a pair)
        blobs = list({id(b): b for pair in pairs for b in pair}.values())
        tank = dict(
            zip((id(b) for b in blobs), H.to_tank(np.array([b.uv for b in blobs])), strict=True)
        )
        for f, r in pairs:
            pf, pr = tank[id(f)], tank[id(r)]
            d = float(np.linalg.norm(pf - pr))
            rel = abs(d - c.marker_distance_m) / c.marker_distance_m
            if rel > c.distance_tolerance:
                continue
            score = rel
            if self._last is not None:
                mid = 0.5 * (pf + pr)
                score += 0.5 * float(np.linalg.norm(mid - self._last[2])) / c.marker_distance_m
            if score < best_score:
                best, best_score = (f, r, pf, pr, rel), score
        if best is None:
            return TrackResult(
                False,
                'lost',
                f'no pair of markers {c.marker_distance_m:g} m '
                f'(+/- {c.distance_tolerance:.0%}) apart among '
                f'{counts[0]} front and {counts[1]} rear candidates',
                candidates=counts,
            )
        f, r, pf, pr, rel = best
        yaw = math.atan2(pf[1] - pr[1], pf[0] - pr[0])
        pos = 0.5 * (pf + pr) if c.position == 'midpoint' else pf
        return TrackResult(
            True,
            'tracking',
            x=float(pos[0]),
            y=float(pos[1]),
            yaw=yaw,
            confidence=float(max(0.0, 1.0 - rel / c.distance_tolerance)),
            front_px=(f.u, f.v),
            rear_px=(r.u, r.v),
            candidates=counts,
            markers_tank=(pf, pr),
        )

    # --- body markers ----------------------------------------------------------------

    def _measure_body(self, image, kind, H, result):
        c = self.config.body
        if kind == 'mono' or not result.found:
            result.body_state = (
                'mono frame: no colour for the body markers' if kind == 'mono' else 'no head pose'
            )
            self._last_body_px = None
            return
        pf, pr = result.markers_tank
        x, y = 0.5 * (pf + pr)
        yaw = result.yaw
        result.head_centre = (float(x), float(y))
        boxes = [self._body_box(H, image.shape, x, y, result)]
        if boxes[0] is not None:
            boxes.append(None)  # the region first, then the whole reach when it falls short
        bodies, reason = [], ''
        for box in boxes:
            box = box or self._body_reach_box(H, image.shape, x, y)
            pts = self._body_candidates(image, H, box, result)
            result.body_candidates = len(pts)
            try:
                bodies.append(measure(pts, x, y, yaw, c))
            except OrderError as exc:
                reason = f'body markers not ordered: {exc}'
                continue
            if bodies[-1].missing == 0:
                break
        if not bodies:
            self.body_unordered += 1
            self.last_body_reason = result.body_state = reason
            self._last_body_px = None
            return
        body = min(bodies, key=lambda b: b.missing)
        result.joint_angles, result.body_points, result.midline = (
            body.joint_angles,
            body.points,
            body.midline,
        )
        result.body_missing = body.missing
        unmeasured = len(c.joint_names) - body.measured_joints
        self.body_measured += 1
        self.body_markers_missing += body.missing
        self.body_joints_unmeasured += unmeasured
        if body.missing:
            result.body_state = (
                f'{body.missing} of {c.count} body markers missing: '
                f'{unmeasured} joint(s) unmeasured'
            )
            self.last_body_reason = result.body_state
            self._last_body_px = None
        else:
            result.body_state = 'measured'
            self._last_body_px = H.to_image(body.points)

    def _body_box(self, H, shape, x, y, result):
        if self._last_body_px is None:
            return None
        m = self.config.roi_margin_px
        px = np.vstack([self._last_body_px, [result.front_px, result.rear_px]])
        return self._clip_box(px.min(axis=0) - m, px.max(axis=0) + m, shape)

    def _body_reach_box(self, H, shape, x, y):
        c = self.config.body
        reach = (c.first_offset_m + sum(c.spacings_m[: c.count - 1])) * (
            1 + c.spacing_tolerance
        ) + 2 * c.radius_m
        corners = H.to_image(
            np.array(
                [
                    [x - reach, y - reach],
                    [x + reach, y - reach],
                    [x + reach, y + reach],
                    [x - reach, y + reach],
                ]
            )
        )
        return self._clip_box(corners.min(axis=0), corners.max(axis=0), shape)

    @staticmethod
    def _clip_box(lo, hi, shape):
        h, w = shape[:2]
        return (
            int(max(lo[0], 0)),
            int(min(np.ceil(hi[0]), w)),
            int(max(lo[1], 0)),
            int(min(np.ceil(hi[1]), h)),
        )

    def _body_candidates(self, image, H, box, result):
        u0, u1, v0, v1 = box
        if u1 - u0 < 2 or v1 - v0 < 2:
            return np.empty((0, 2))
        patch = image[v0:v1, u0:u1]
        c = self.config
        mask = colour_masks(patch, [c.body.colour])[0]
        # the head markers' pixels are no background of a body marker beside them (only the
        # one at joint_1 can be): their colours are masked around the head alone
        exclude = np.zeros_like(mask)
        head = np.array([result.front_px, result.rear_px]) - (u0, v0)
        reach = c.marker_radius_m * H.pixels_per_metre(result.markers_tank[1])
        hu0, hv0 = np.maximum(np.floor(head.min(axis=0) - reach - 4), 0).astype(int)
        hu1, hv1 = np.minimum(np.ceil(head.max(axis=0) + reach + 4), (u1 - u0, v1 - v0)).astype(
            int
        )
        if hu1 > hu0 and hv1 > hv0:
            front, rear = colour_masks(patch[hv0:hv1, hu0:hu1], [c.front, c.rear])
            exclude[hv0:hv1, hu0:hu1] = front | rear
        blobs = find_blobs(
            patch,
            mask,
            self._body_limits(H, image.shape),
            (v0, u0),
            frame_shape=image.shape[:2],
            exclude=exclude,
        )
        if not blobs:
            return np.empty((0, 2))
        return H.to_tank(np.array([b.uv for b in blobs])).reshape(-1, 2)

    def _body_limits(self, H, shape):
        key = (id(H), shape[:2])
        if getattr(self, '_body_limits_key', None) != key:
            h, w = shape[:2]
            r_px = self.config.body.radius_m * H.pixels_per_metre(H.to_tank([w / 2, h / 2]))
            area = math.pi * r_px * r_px
            base = self.config.limits
            self._body_limits_cache = BlobLimits(
                max(1.0, 0.25 * area), 4.0 * area + 20.0, base.min_fill, base.max_aspect
            )
            self._body_limits_key = key
        return self._body_limits_cache

    def _finish(self, result, timestamp):
        dt = None if self._last_stamp is None else timestamp - self._last_stamp
        if not result.found:
            self.lost += 1
            self.last_reason = result.reason
            if dt is not None and dt > self.config.filter_reset_s:
                for f in self._filters:
                    f.reset()
            return
        self.found += 1
        if dt is None or dt > self.config.filter_reset_s or self._yaw_unwrapped is None:
            for f in self._filters:
                f.reset()
            self._yaw_unwrapped = result.yaw
            dt = 0.0
        else:
            self._yaw_unwrapped += (result.yaw - self._yaw_unwrapped + math.pi) % (
                2 * math.pi
            ) - math.pi
        (_, result.vx), (_, result.vy), (_, result.yaw_rate) = (
            f.update(v, dt)
            for f, v in zip(self._filters, (result.x, result.y, self._yaw_unwrapped), strict=True)
        )
        mid = np.array([result.x, result.y])
        if self.config.position == 'front':
            mid = mid - 0.5 * self.config.marker_distance_m * np.array(
                [math.cos(result.yaw), math.sin(result.yaw)]
            )
        self._last = (result.front_px, result.rear_px, mid)
        self._last_stamp = timestamp
