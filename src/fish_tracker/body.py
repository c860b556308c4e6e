"""Body markers: ordering them head to tail along the chain, and the measured joint angles.

Besides the two head markers, the fish may carry up to N markers of a third colour on its
midline at the chain points of the robot description (``body_markers.points``: ``joint_1``
.. ``joint_n`` and ``tail_tip``, a run from ``joint_1``). This module works in tank metres
on the blobs' centres; :class:`~fish_tracker.tracker.Tracker` finds the blobs.

**Ordering** (:func:`order_markers`): a nearest-neighbour chain from the head, where the link
lengths are the expected spacing. The first marker sits at ``joint_1``, which the head pose
places (half the head behind its centre); each next marker is searched on the ring of its
link's length (within ``spacing_tolerance``) around the previous one, turned from the
previous link by at most ``max_joint_angle``. A marker with no candidate on its ring is
missing: the chain steps over it (the next one is then searched at the distance of two
links). Two missing in a row look like one missing with the rest shifted by a link, which
then leaves another marker missing at the end: so a step over a missing marker is kept only
when it is the frame's one missing marker, else every marker behind the step counts as
missing. A ring that holds two candidates cannot be ordered: the frame gives no joints
(:class:`OrderError`), never a guessed order. A blob on no ring (off the body) is ignored.

**Joint angles** (:func:`joint_angles`): link k runs from chain point k to k + 1 (the head
link backwards from its centre); joint k is the turn from the link ahead of it to the link
behind it, counter-clockwise positive (:mod:`fish_msgs_py.contract`: a positive angle swings
the tail to the fish's right). A joint's angle needs both links at it: the marker on the
joint and its two neighbours (for ``joint_1``: the head pose, its marker and the next one).
So a missing marker inside the chain leaves three joints unmeasured (the one it sits on and
the two beside it), the tail tip's one joint (the last), and the others are measured.
"""

import math
from dataclasses import dataclass

import numpy as np

from fish_msgs_py.robot import PROTOTYPE, RobotError
from fish_msgs_py.units import wrap_angle
from fish_tracker.detect import GREEN, RED, MarkerColour
from fish_tracker.errors import TrackerError

#: Default body marker colour: blue (the water's hue is about 206 degrees, but it is grey:
#: saturation about 0.27).
BLUE = MarkerColour(215.0, 265.0, 0.55, 0.25)


class OrderError(TrackerError):
    """The body markers of a frame cannot be ordered along the chain (the message says why)."""


@dataclass(frozen=True)
class BodyConfig:
    """The body markers the tracker looks for (lengths m, angles rad).

    Attributes:
        count: markers, at the first ``count`` chain points (``joint_1`` first).
        spacings_m: the ``count - 1`` distances between neighbouring markers (link lengths).
        first_offset_m: ``joint_1`` behind the head's centre (half the head's length).
        joint_names: the robot's joints, head to tail (the measured joint states' names).
    """

    colour: MarkerColour = BLUE
    count: int = PROTOTYPE.body_markers.count
    spacings_m: tuple = PROTOTYPE.driven_link_lengths_m
    first_offset_m: float = 0.5 * PROTOTYPE.head_length_m
    radius_m: float = PROTOTYPE.body_markers.radius_m
    joint_names: tuple = PROTOTYPE.joints
    spacing_tolerance: float = 0.2
    max_joint_angle: float = 1.5
    max_body_turn: float = math.pi  # the links' summed turn from the head's line, at most

    def check(self, head_colours=(RED, GREEN)):
        """Refuse a bad setting with the reason; ``head_colours``: (front, rear)."""
        self.colour.check('body marker')
        for name, colour in zip(('front', 'rear'), head_colours, strict=True):
            if hue_ranges_overlap(self.colour, colour):
                raise TrackerError(
                    f'the body marker colour (hue {self.colour.hue_min:g}..'
                    f"{self.colour.hue_max:g} deg) overlaps the {name} head marker's (hue "
                    f'{colour.hue_min:g}..{colour.hue_max:g} deg): a pixel would count for '
                    'both; give the body markers a colour of their own'
                )
        n_joints = len(self.joint_names)
        if not 2 <= self.count <= n_joints + 1:
            raise TrackerError(
                f'body markers: {self.count} do not fit a robot of {n_joints} '
                f'joints (2 .. {n_joints + 1}: one per joint and the tail tip)'
            )
        if len(self.spacings_m) < self.count - 1 or not all(
            s > 0 and math.isfinite(s) for s in self.spacings_m
        ):
            raise TrackerError(
                f'body markers: {self.count} markers need {self.count - 1} link '
                f'lengths > 0, received {self.spacings_m}'
            )
        if not 0 < self.spacing_tolerance < 0.5:
            raise TrackerError(
                f'body spacing_tolerance is a fraction 0..0.5 of a link length, '
                f'received {self.spacing_tolerance}'
            )
        if not 0 < self.max_joint_angle < math.pi:
            raise TrackerError(
                f'body max_joint_angle must be 0..pi rad, received {self.max_joint_angle}'
            )
        return self

    @classmethod
    def from_robot(cls, robot, count=None, **kwargs):
        """The body markers of a robot description; ``count`` (default: the robot's) must be
        the robot's count or 0 (then None is returned: no body markers)."""
        have = robot.body_markers.count
        count = have if count is None else int(count)
        if count == 0:
            return None
        if count != have:
            points = ', '.join(robot.body_markers.points) or 'none'
            raise TrackerError(
                f'body_markers = {count} does not fit the robot {robot.name}: its '
                f'{robot.n_joints} joints carry {have} body markers in its file '
                f'({points}; one per joint and the tail tip would be {robot.n_joints + 1}); '
                f'give {have}, or 0 for none'
                + (' (describe them under body_markers in the robot file)' if not have else '')
            )
        try:
            return cls(
                count=count,
                spacings_m=tuple(robot.driven_link_lengths_m),
                first_offset_m=0.5 * robot.head_length_m,
                radius_m=robot.body_markers.radius_m,
                joint_names=tuple(robot.joints),
                **kwargs,
            )
        except RobotError as exc:
            raise TrackerError(str(exc)) from None


#: ``body_markers``, the count of markers to find (the node's parameter, ``fish track``'s
#: ``--body-markers``).
BODY_MARKERS_HELP = (
    'body markers to find: 0 for none (default: the tracker as light as '
    "before), or the robot file's count (the prototype's 6: one per joint "
    'and the tail tip)'
)

#: The settings of the body markers, as the tracker node's parameters and ``fish track``'s
#: options (``--body-hue-min`` ...) name them: name -> (default, description, (low, high)).
BODY_PARAMETERS = {
    'body_hue_min': (BLUE.hue_min, 'body marker hue range start [deg]', (0, 360)),
    'body_hue_max': (BLUE.hue_max, 'body marker hue range end [deg]', (0, 360)),
    'body_sat_min': (BLUE.sat_min, 'body marker lowest saturation (0..1)', (0, 1)),
    'body_val_min': (BLUE.val_min, 'body marker lowest value (0..1)', (0, 1)),
    'body_spacing_tolerance': (
        BodyConfig.spacing_tolerance,
        'accepted relative error of the distance between neighbouring body markers',
        (0.01, 0.49),
    ),
    'body_max_joint_angle': (
        BodyConfig.max_joint_angle,
        'largest joint angle the body marker chain accepts [rad]',
        (0.05, 3.1),
    ),
}


def body_config(robot, count, values=None):
    """The :class:`BodyConfig` of ``count`` markers (0: None, no body markers) on ``robot``,
    with the settings ``values`` ({name of :data:`BODY_PARAMETERS`: value}; a name not
    given takes its default), or TrackerError naming what does not fit."""
    values = {name: spec[0] for name, spec in BODY_PARAMETERS.items()} | dict(values or {})
    return BodyConfig.from_robot(
        robot,
        count,
        colour=MarkerColour(
            values['body_hue_min'],
            values['body_hue_max'],
            values['body_sat_min'],
            values['body_val_min'],
        ),
        spacing_tolerance=values['body_spacing_tolerance'],
        max_joint_angle=values['body_max_joint_angle'],
    )


def hue_ranges_overlap(a, b):
    """Whether two colours' hue ranges (degrees, wrapping when min > max) share a hue."""

    def arcs(c):
        if c.hue_min <= c.hue_max:
            return [(c.hue_min, c.hue_max)]
        return [(c.hue_min, 360.0), (0.0, c.hue_max)]

    return any(lo1 <= hi2 and lo2 <= hi1 for lo1, hi1 in arcs(a) for lo2, hi2 in arcs(b))


def anchor(x, y, yaw, first_offset_m):
    """Where the head pose puts ``joint_1``: ``first_offset_m`` behind the head's centre."""
    return np.array([x - first_offset_m * math.cos(yaw), y - first_offset_m * math.sin(yaw)])


def order_markers(candidates, x, y, yaw, config):
    """Order body-marker candidates head to tail along the chain (see the module doc).

    Args:
        candidates: (M, 2) blob centres in tank, m (any order).
        x: the head's x (the centre of the head) in tank, m.
        y: the head's y in tank, m.
        yaw: the head's heading in tank, rad.
        config: a :class:`BodyConfig`.

    Returns:
        (count,) int array: the candidate index of each marker, -1 where it is missing.

    Raises:
        OrderError: a marker's ring holds more than one candidate (the reason names it).
    """
    pts = np.asarray(candidates, dtype=float).reshape(-1, 2)
    tol, turn = config.spacing_tolerance, config.max_joint_angle
    s = config.spacings_m
    order = np.full(config.count, -1, dtype=int)
    used = np.zeros(len(pts), dtype=bool)
    start = anchor(x, y, yaw, config.first_offset_m)
    # the first marker: on joint_1, within the tolerance of the first link length
    near = np.flatnonzero(np.hypot(*(pts - start).T) <= tol * s[0]) if len(pts) else []
    if len(near) > 1:
        raise OrderError(
            f'{len(near)} body-marker blobs at joint_1 (within '
            f'{tol * s[0] * 1e3:.0f} mm of where the head puts it)'
        )
    # the last placed marker: index, position, direction of the link into it (None: unknown);
    # a missing first marker is stood in for by the head's estimate of joint_1
    last_i, last_p, last_dir, last_wide = 0, start, yaw + math.pi, False
    stepped = None  # the marker placed over a missing one
    total_turn = 0.0  # of the last placed link from the head's line, rad
    if len(near) == 1:
        order[0], used[near[0]] = near[0], True
        last_p = pts[near[0]]
    for i in range(1, config.count):
        gap = i - last_i  # links from the last placed marker to this one
        if gap > 2:
            break  # two missing in a row: the rest cannot be placed
        free = np.flatnonzero(~used)
        d = pts[free] - last_p
        dist = np.hypot(d[:, 0], d[:, 1])
        bearing = np.arctan2(d[:, 1], d[:, 0])
        if gap == 1:
            lo, hi, max_turn = (1 - tol) * s[i - 1], (1 + tol) * s[i - 1], turn
        else:  # over a missing marker: the chord of two links, each turned by <= turn
            a, b = s[i - 2], s[i - 1]
            lo = (1 - tol) * math.sqrt(max(a * a + b * b + 2 * a * b * math.cos(turn), 0.0))
            hi, max_turn = (1 + tol) * (a + b), 2 * turn
        ok = (dist >= lo) & (dist <= hi)
        # not back near a marker placed before the last one (a body does not cross itself)
        for k in np.flatnonzero(order[: max(last_i, 0)] >= 0):
            ok &= np.hypot(*(pts[free] - pts[order[k]]).T) > (1 - tol) * min(s)
        if last_dir is not None:
            turned = wrap_angle(bearing - last_dir)
            ok &= np.abs(turned) <= (max_turn + turn if last_wide else max_turn)
            # the body does not fold back on itself: the links turn at most by
            # max_body_turn from the head's line, in sum (a curled tail walked backwards
            # could otherwise pass every ring)
            ok &= np.abs(total_turn + turned) <= config.max_body_turn
        hits = np.flatnonzero(ok)
        if len(hits) > 1:
            raise OrderError(
                f'{len(hits)} body-marker blobs fit marker {i + 1} of '
                f'{config.count} ({lo * 1e3:.0f}..{hi * 1e3:.0f} mm from marker '
                f'{last_i + 1})'
            )
        if len(hits) == 1:
            order[i] = free[hits[0]]
            used[order[i]] = True
            total_turn += float(wrap_angle(bearing[hits[0]] - last_dir))
            # over a gap the chord's direction stands in for the link's, with a wider gate
            last_dir, last_wide = float(bearing[hits[0]]), gap == 2
            if gap == 2 and stepped is None:
                stepped = i
            last_i, last_p = i, pts[order[i]]
    if stepped is not None and (order < 0).sum() > 1:
        # A step over one missing marker is as consistent with two missing and the rest
        # shifted by one (equal links look alike); that leaves another marker missing at the
        # end, so with more than one missing nothing behind the step is trusted.
        order[stepped:] = -1
    return order


def joint_angles(points, yaw, n_joints):
    """Measured joint angles (n_joints,) from the body markers' tank points, rad; NaN where a
    joint's two links are not both known.

    Args:
        points: (count, 2) tank positions of the markers at chain points 0 .. count - 1
            (``joint_1`` first), NaN where missing.
        yaw: the head's heading in tank, rad (the head link points back along yaw + pi).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    d = np.diff(p, axis=0)
    theta = np.concatenate([[yaw + math.pi], np.arctan2(d[:, 1], d[:, 0])])
    alpha = np.full(n_joints, np.nan)
    k = min(n_joints, len(theta) - 1)
    alpha[:k] = wrap_angle(np.diff(theta)[:k])
    return alpha


def midline(points, x, y, yaw):
    """Tank points (N, 2) into ``fish_head`` (origin at the head's centre, x forward), m."""
    p = np.asarray(points, dtype=float).reshape(-1, 2) - (x, y)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack([c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]])


@dataclass
class BodyMeasurement:
    """One frame's body: markers in tank (NaN where missing), angles, the midline."""

    points: np.ndarray
    joint_angles: np.ndarray
    midline: np.ndarray
    missing: int

    @property
    def measured_joints(self):
        return int(np.isfinite(self.joint_angles).sum())


def measure(candidates, x, y, yaw, config):
    """Order the candidates and measure the body (raises :class:`OrderError`)."""
    pts = np.asarray(candidates, dtype=float).reshape(-1, 2)
    order = order_markers(pts, x, y, yaw, config)
    points = np.full((config.count, 2), np.nan)
    points[order >= 0] = pts[order[order >= 0]]
    return BodyMeasurement(
        points,
        joint_angles(points, yaw, len(config.joint_names)),
        midline(points, x, y, yaw),
        int((order < 0).sum()),
    )
