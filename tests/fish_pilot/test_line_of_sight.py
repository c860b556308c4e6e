"""(Integral) line-of-sight guidance: the closed form, the integral, and a point mass in a
cross current."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fish_pilot.control import LineOfSight
from fish_pilot.geometry import Track, track, wrap

DT = 0.1  # s


def on(angle, cross, along=0.0, length=10.0):
    return Track(along=along, cross=cross, length=length, angle=angle)


@pytest.mark.fuzz
@given(
    st.floats(min_value=-math.pi, max_value=math.pi),
    st.floats(min_value=-5.0, max_value=5.0),
    st.floats(min_value=0.05, max_value=5.0),
)
def test_proportional_los_steers_alpha_minus_atan_e_over_delta(alpha, e, delta):
    los = LineOfSight(lookahead=delta, sigma=0.0, integral_limit=0.5)
    assert los.heading(on(alpha, e), DT) == pytest.approx(alpha - math.atan(e / delta), abs=1e-12)
    assert los.y_int == 0.0


@pytest.mark.parametrize(
    'e, delta, off',
    [
        (0.0, 1.0, 0.0),
        (1.0, 1.0, -math.pi / 4),
        (-1.0, 1.0, math.pi / 4),
        (math.sqrt(3), 1.0, -math.pi / 3),
    ],
)
def test_proportional_los_at_hand_picked_points(e, delta, off):
    # left of the path (e > 0) it steers right of the path direction, by 45 deg at e = Delta
    los = LineOfSight(lookahead=delta, sigma=0.0, integral_limit=0.5)
    assert los.heading(on(0.7, e), DT) == pytest.approx(0.7 + off, abs=1e-12)


@pytest.mark.parametrize('e', [0.2, -0.2])
def test_the_integral_grows_with_the_sign_that_steers_back(e):
    los = LineOfSight(lookahead=1.0, sigma=2.0, integral_limit=10.0)
    plain = -math.atan(e / 1.0)
    previous = plain
    for _ in range(20):
        off = los.heading(on(0.0, e), DT)
        # left of the path (e > 0): ever further right; right of it: ever further left
        assert math.copysign(1, e) * (off - previous) < 0
        previous = off
    assert math.copysign(1, e) * los.y_int > 0
    # y_int' = Delta e / ((e + sigma y_int)^2 + Delta^2) <= e / Delta: 20 steps at most 20 e dt
    assert abs(los.y_int) <= 20 * abs(e) * DT + 1e-12


@pytest.mark.parametrize('sigma, limit', [(2.0, 0.3), (8.0, 0.5), (0.5, 0.1)])
def test_the_integral_is_bounded_by_integral_limit_over_sigma(sigma, limit):
    los = LineOfSight(lookahead=1.0, sigma=sigma, integral_limit=limit)
    for _ in range(5000):
        los.heading(on(0.0, 3.0), DT)
    assert los.y_int == pytest.approx(limit / sigma, rel=1e-12)
    # the crab angle is then bounded: at e = 0 the steer is atan(limit / Delta) off the path
    assert los.heading(on(0.0, 0.0), 0.0) == pytest.approx(-math.atan(limit / 1.0))
    los.reset()
    assert los.y_int == 0.0


def follow_line(sigma, current, speed=0.2, lookahead=1.635, limit=0.5, alpha=0.0, duration=300.0):
    """A point mass at ``speed`` whose heading is the LOS heading (tracked perfectly), pushed
    by ``current`` (m/s, tank frame), following the line through (0, 0) at angle ``alpha``.
    Euler with 10 substeps per 10 Hz guidance step. Returns [(t, cross-track error)]."""
    los = LineOfSight(lookahead=lookahead, sigma=sigma, integral_limit=limit)
    a = (0.0, 0.0)
    b = (1000.0 * math.cos(alpha), 1000.0 * math.sin(alpha))
    x, y, t, out = 0.0, 0.0, 0.0, []
    sub = 10
    while t < duration:
        psi = los.heading(track((x, y), a, b), DT)
        for _ in range(sub):
            x += DT / sub * (speed * math.cos(psi) + current[0])
            y += DT / sub * (speed * math.sin(psi) + current[1])
        t += DT
        out.append((t, track((x, y), a, b).cross))
    return out


# Steady state of proportional LOS (sigma = 0) in a current with a component Vc across the
# path (to its left): the cross-track rate is e' = U sin(psi - alpha) + Vc, and the guidance
# sets psi - alpha = -atan(e / Delta). At rest e' = 0, so sin(atan(e / Delta)) = Vc / U:
#     e = Delta tan(asin(Vc / U)) = Delta Vc / sqrt(U^2 - Vc^2).
# With integral LOS the rest point needs y_int' = 0, hence e = 0, and the integral holds the
# crab angle: sigma y_int = Delta tan(asin(Vc / U)), which must be under integral_limit; if
# the limit is smaller, the integral stops there and e = Delta tan(asin(Vc / U)) - limit.
@pytest.mark.parametrize(
    'alpha, current',
    [(0.0, (0.0, 0.02)), (0.0, (0.0, -0.03)), (0.6, (0.01, 0.015)), (2.5, (-0.02, 0.0))],
)
def test_in_a_cross_current_plain_los_keeps_the_closed_form_offset_and_ilos_removes_it(
    alpha, current
):
    speed, delta = 0.2, 1.635
    across = -current[0] * math.sin(alpha) + current[1] * math.cos(alpha)
    offset = delta * math.tan(math.asin(across / speed))
    assert abs(offset) > 0.05
    plain = follow_line(0.0, current, speed, delta, alpha=alpha, duration=200.0)
    assert plain[-1][1] == pytest.approx(offset, abs=1e-4)
    ilos = follow_line(8.0, current, speed, delta, alpha=alpha, duration=300.0)
    late = [abs(e) for t, e in ilos if t > 250.0]
    assert max(late) < 1e-3


def test_an_integral_limit_below_the_needed_crab_leaves_the_rest_of_the_offset():
    speed, delta, current, limit = 0.2, 1.635, (0.0, 0.02), 0.1
    needed = delta * math.tan(math.asin(current[1] / speed))
    assert needed > limit
    run = follow_line(8.0, current, speed, delta, limit=limit, duration=300.0)
    assert run[-1][1] == pytest.approx(needed - limit, abs=1e-4)


def test_the_los_heading_points_at_a_point_delta_ahead_on_the_path():
    # the geometric meaning: from a point e to the left, the heading alpha - atan(e / Delta)
    # aims at the path point Delta ahead of the foot
    los = LineOfSight(lookahead=0.8, sigma=0.0, integral_limit=0.5)
    a, b = (1.0, 1.0), (2.0, 1.5)
    p = (1.3, 1.6)
    tr = track(p, a, b)
    u = ((b[0] - a[0]) / tr.length, (b[1] - a[1]) / tr.length)
    aim = (a[0] + (tr.along + 0.8) * u[0], a[1] + (tr.along + 0.8) * u[1])
    bearing = math.atan2(aim[1] - p[1], aim[0] - p[0])
    assert wrap(los.heading(tr, DT) - bearing) == pytest.approx(0.0, abs=1e-12)
