"""Along- and cross-track against hand geometry and a brute-force search; the tank's fence."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fish_pilot.geometry import Tank, polyline_length, track, wrap

SQRT2 = math.sqrt(2.0)


@pytest.mark.parametrize(
    'point, a, b, along, cross',
    [
        # along +x from the origin: y is the cross-track (left = +y)
        ((0.5, 0.2), (0.0, 0.0), (1.0, 0.0), 0.5, 0.2),
        ((0.5, -0.2), (0.0, 0.0), (1.0, 0.0), 0.5, -0.2),
        ((-0.3, 0.1), (0.0, 0.0), (1.0, 0.0), -0.3, 0.1),  # before a
        ((1.7, -0.4), (0.0, 0.0), (1.0, 0.0), 1.7, -0.4),  # past b
        ((0.0, 0.0), (0.0, 0.0), (1.0, 0.0), 0.0, 0.0),  # at a
        ((1.0, 0.0), (0.0, 0.0), (1.0, 0.0), 1.0, 0.0),  # at b
        # along -x: left of the path is -y
        ((1.0, -0.5), (2.0, 0.0), (0.0, 0.0), 1.0, 0.5),
        # along +y from (1, 1): left is -x
        ((0.8, 1.5), (1.0, 1.0), (1.0, 3.0), 0.5, 0.2),
        # diagonal (1, 1) -> (2, 2): (2, 1) is to the right at 1/sqrt2, its foot is at the
        # middle of the segment, 1/sqrt2 along
        ((2.0, 1.0), (1.0, 1.0), (2.0, 2.0), 1 / SQRT2, -1 / SQRT2),
        ((1.0, 2.0), (1.0, 1.0), (2.0, 2.0), 1 / SQRT2, 1 / SQRT2),
        ((3.0, 3.0), (1.0, 1.0), (2.0, 2.0), 2 * SQRT2, 0.0),  # on the line, past b
        ((0.0, 0.0), (1.0, 1.0), (2.0, 2.0), -SQRT2, 0.0),  # on the line, before a
        # the 3-4-5 triangle: a = (0, 0), b = (4, 3); (4, 3) + 5 * left normal (-3/5, 4/5)
        ((1.0, 7.0), (0.0, 0.0), (4.0, 3.0), 5.0, 5.0),
    ],
)
def test_track_gives_the_hand_computed_along_and_cross_track(point, a, b, along, cross):
    tr = track(point, a, b)
    assert tr.along == pytest.approx(along, abs=1e-12)
    assert tr.cross == pytest.approx(cross, abs=1e-12)
    assert tr.length == pytest.approx(math.dist(a, b), abs=1e-12)
    assert tr.to_go == pytest.approx(math.dist(a, b) - along, abs=1e-12)
    assert tr.angle == pytest.approx(math.atan2(b[1] - a[1], b[0] - a[0]), abs=1e-12)


def test_a_segment_of_one_point_is_refused():
    with pytest.raises(ValueError, match='two distinct points'):
        track((0.0, 0.0), (1.0, 1.0), (1.0, 1.0))


def brute_force_track(point, a, b, n=2001, levels=3):
    """The nearest point of the (extended) line by a dense search, refined around the best
    sample ``levels`` times, and the side by rotating the frame so that the segment points
    along +x. Returns (foot along the line, distance, the point in the rotated frame, the
    final search step)."""
    a, b, p = (np.asarray(v, float) for v in (a, b, point))
    d = b - a
    u = d / np.linalg.norm(d)
    # the foot lies within |p - a| of a along the line
    lo, hi = -np.linalg.norm(p - a) - 1e-9, np.linalg.norm(p - a) + 1e-9
    for _ in range(levels):
        s = np.linspace(lo, hi, n)
        i = int(np.argmin(np.linalg.norm(a + np.outer(s, u) - p, axis=1)))
        step = s[1] - s[0]
        lo, hi = s[i] - step, s[i] + step
    foot = s[i]
    angle = math.atan2(d[1], d[0])
    rot = np.array([[math.cos(-angle), -math.sin(-angle)], [math.sin(-angle), math.cos(-angle)]])
    return foot, float(np.linalg.norm(a + foot * u - p)), rot @ (p - a), step


def test_track_agrees_with_a_brute_force_nearest_point_and_a_rotation():
    rng = np.random.default_rng(12)
    checked = 0
    for _ in range(300):
        a, b = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        if np.linalg.norm(b - a) < 0.1:
            continue
        p = rng.uniform(-5, 5, 2)
        tr = track(tuple(p), tuple(a), tuple(b))
        foot, distance, local, step = brute_force_track(p, a, b)
        # a distance is flat at its minimum: the foot is found to sqrt(machine eps) or so
        assert tr.along == pytest.approx(foot, abs=max(step, 1e-6))
        assert abs(tr.cross) == pytest.approx(distance, abs=1e-9)
        # in the rotated frame the segment runs along +x and its left is +y
        assert tr.along == pytest.approx(local[0], abs=1e-9)
        assert tr.cross == pytest.approx(local[1], abs=1e-9)
        checked += 1
    assert checked > 250


def test_polyline_length_sums_the_segments():
    assert polyline_length([(0, 0), (3, 4), (3, 6)]) == pytest.approx(7.0)
    assert polyline_length([(1, 1)]) == 0.0


@pytest.mark.parametrize(
    'angle, expected',
    [
        (0.0, 0.0),
        (math.pi / 2, math.pi / 2),
        (3 * math.pi / 2, -math.pi / 2),
        (-3 * math.pi / 2, math.pi / 2),
        (2 * math.pi, 0.0),
        (7.0, 7.0 - 2 * math.pi),
        (-7.0, -7.0 + 2 * math.pi),
        (101 * math.pi + 0.5, -math.pi + 0.5),
    ],
)
def test_wrap_gives_the_hand_wrapped_angle(angle, expected):
    assert wrap(angle) == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize('angle', [math.pi, -math.pi, 3 * math.pi, -5 * math.pi])
def test_wrap_of_a_half_turn_is_a_half_turn_either_way(angle):
    assert abs(wrap(angle)) == pytest.approx(math.pi, abs=1e-9)


@pytest.mark.fuzz
@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
def test_wrap_stays_in_range_and_differs_by_whole_turns(angle):
    w = wrap(angle)
    assert -math.pi <= w <= math.pi
    turns = (angle - w) / (2 * math.pi)
    assert turns == pytest.approx(round(turns), abs=1e-9)


TANK = Tank(3.0, 2.0, margin=0.3)


@pytest.mark.parametrize(
    'point, clearance',
    [
        ((1.5, 1.0), 1.0),
        ((0.1, 1.0), 0.1),
        ((2.8, 1.0), 0.2),
        ((1.5, 0.05), 0.05),
        ((1.5, 1.9), 0.1),
        ((0.2, 0.1), 0.1),
        ((-0.5, 1.0), -0.5),
        ((1.0, 2.4), -0.4),
        ((3.0, 2.0), 0.0),
    ],
)
def test_clearance_is_the_distance_to_the_nearest_wall(point, clearance):
    assert TANK.clearance(point) == pytest.approx(clearance, abs=1e-12)


@pytest.mark.parametrize(
    'point, allowed, words',
    [
        ((1.5, 1.0), True, None),
        ((0.3, 0.3), True, None),  # exactly on the margin's edge
        ((2.69, 1.69), True, None),
        ((0.29, 1.0), False, 'within the 0.3 m margin'),
        ((1.5, 1.75), False, 'within the 0.3 m margin'),
        ((3.5, 1.0), False, 'outside the tank'),
        ((1.0, -0.01), False, 'outside the tank'),
        ((math.nan, 1.0), False, 'not finite'),
        ((1.0, math.inf), False, 'not finite'),
    ],
)
def test_allows_and_why_not_agree_and_name_the_reason(point, allowed, words):
    assert TANK.allows(point) is allowed
    why = TANK.why_not(point, 'the goal')
    if allowed:
        assert why is None
    else:
        assert words in why
        assert why.startswith('the goal')
    if allowed or words != 'not finite':
        # the message (when there is one) gives the allowed box
        assert why is None or 'x 0.3..2.7, y 0.3..1.7 m' in why


@pytest.mark.parametrize('margin', [1.0, 1.5, 5.0])
def test_a_margin_that_leaves_no_room_is_refused(margin):
    with pytest.raises(ValueError, match='leaves no room'):
        Tank(3.0, 2.0, margin=margin)


@pytest.mark.parametrize('size', [(0.0, 2.0), (3.0, -1.0), (math.nan, 2.0)])
def test_a_tank_without_a_size_is_refused(size):
    with pytest.raises(ValueError, match='tank'):
        Tank(*size)


def test_inward_points_at_the_centre():
    assert TANK.inward((2.5, 1.0)) == pytest.approx(math.pi)
    assert TANK.inward((1.5, 0.2)) == pytest.approx(math.pi / 2)
    assert TANK.inward((0.5, 0.0)) == pytest.approx(math.atan2(1.0, 1.0))
