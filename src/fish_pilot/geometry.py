"""Plane geometry of the pilot: angles, path segments (along- and cross-track), the tank.

Angles are in rad, counter-clockwise from the tank's +x (REP 103, as every heading of the
suite). Cross-track errors follow the marine guidance convention (Fossen): positive when the
point is to the **left** of the path direction.
"""

import math
from dataclasses import dataclass

from fish_msgs_py.units import wrap_angle
from fish_pilot.errors import PilotError

#: ``angle`` wrapped to [-pi, pi): :func:`fish_msgs_py.units.wrap_angle`, the suite's one wrap.
wrap = wrap_angle


#: Rounding allowance at the margin's edge, m (so x = length - margin is inside).
EDGE_M = 1e-9


@dataclass(frozen=True)
class Track:
    """Where a point is against a directed segment a -> b.

    Attributes:
        along: distance along the segment from a to the point's foot, m (< 0 before a).
        cross: signed distance from the segment's line, m (> 0 left of a -> b).
        length: the segment's length, m.
        angle: the segment's direction, rad.
    """

    along: float
    cross: float
    length: float
    angle: float

    @property
    def to_go(self):
        """Distance along the segment still to go, m (< 0 past b)."""
        return self.length - self.along


def track(point, a, b):
    """The :class:`Track` of ``point`` against the segment ``a`` -> ``b`` (a != b)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    length = math.hypot(dx, dy)
    if length == 0.0:
        raise PilotError(f'a segment needs two distinct points, received {a} twice')
    ux, uy = dx / length, dy / length
    px, py = point[0] - a[0], point[1] - a[1]
    return Track(
        along=px * ux + py * uy, cross=-px * uy + py * ux, length=length, angle=math.atan2(dy, dx)
    )


def polyline_length(points):
    """Total length of a polyline, m."""
    return sum(math.dist(p, q) for p, q in zip(points[:-1], points[1:], strict=True))


@dataclass(frozen=True)
class Tank:
    """The tank rectangle in ``tank`` (origin at a corner) and the margin kept from its walls.

    Attributes:
        length: x extent, m.
        width: y extent, m.
        margin: distance from every wall that the fish (its predicted head position) and every
            goal must keep, m.
    """

    length: float
    width: float
    margin: float = 0.0

    def __post_init__(self):
        for name in ('length', 'width', 'margin'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise PilotError(f'tank {name} must be finite and >= 0 m, received {value}')
        if self.length <= 0 or self.width <= 0:
            raise PilotError(f'a tank needs a size > 0, received {self.length} x {self.width} m')
        if 2 * self.margin >= min(self.length, self.width):
            raise PilotError(
                f'a margin of {self.margin:g} m leaves no room in a {self.length:g} x '
                f'{self.width:g} m tank; use a margin under {min(self.length, self.width) / 2:g}'
                ' m'
            )

    @property
    def centre(self):
        return (self.length / 2.0, self.width / 2.0)

    def clearance(self, point):
        """Distance from ``point`` to the nearest wall, m (< 0 outside the tank)."""
        x, y = point
        return min(x, self.length - x, y, self.width - y)

    def allows(self, point):
        """Whether ``point`` is finite and at least ``margin`` from every wall."""
        return all(math.isfinite(v) for v in point) and (
            self.clearance(point) >= self.margin - EDGE_M
        )

    def why_not(self, point, what='the point'):
        """Why ``point`` is refused (a sentence), or None when :meth:`allows` it."""
        if not all(math.isfinite(v) for v in point):
            return f'{what} ({point[0]}, {point[1]}) is not finite'
        if self.allows(point):
            return None
        x0, x1 = self.margin, self.length - self.margin
        y0, y1 = self.margin, self.width - self.margin
        where = (
            'outside the tank'
            if self.clearance(point) < 0
            else (f'within the {self.margin:g} m margin of a wall')
        )
        return (
            f'{what} ({point[0]:.3f}, {point[1]:.3f}) m is {where}: goals must lie in '
            f'x {x0:g}..{x1:g}, y {y0:g}..{y1:g} m of the {self.length:g} x '
            f'{self.width:g} m tank'
        )

    def inward(self, point):
        """The direction (rad) from ``point`` to the tank's centre."""
        cx, cy = self.centre
        return math.atan2(cy - point[1], cx - point[0])
