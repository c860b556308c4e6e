"""Body kinematics for CFD (`fish_cpg.kinematics`): the midline against the chain fit and the
curve written out here, velocities against differences of positions, the periodicity of a
steady cycle, the outline's area, and bad requests refused with the limit."""

import math

import numpy as np
import pytest

from fish_cpg.chain import fit_chain
from fish_cpg.kinematics import (
    MAX_POINTS,
    KinematicsError,
    check_request,
    gait_kinematics,
    joint_points,
)
from fish_cpg.oscillator import Oscillator
from fish_msgs_py.gait import PRESETS
from fish_msgs_py.robot import load_robot

ROBOT = load_robot(None)  # lengths 0.115, 0.08 x 4, 0.11: all multiples of 5 mm


def h(x, b, m, phi, g):
    """Eq. 7, written out again for the check."""
    return (g.c0 + g.c1 * x + g.c2 * x**2) * (b + m * np.cos(phi - g.k * x))


def joints_on_grid_points():
    """A point count that puts a midline point on every joint: spacing 5 mm."""
    total = sum(ROBOT.lengths_m)
    n = round(total / 0.005)
    assert math.isclose(n * 0.005, total)
    return n + 1, np.round(np.cumsum([0.0, *ROBOT.lengths_m]) / 0.005).astype(int)


@pytest.mark.parametrize(
    'name',
    [
        'cruising_straight',
        'cruising_turn',
        'c_turn',
        'small_radius_turn',
        's_turn',
        'c_turn_stationary',
    ],
)
def test_the_midline_passes_through_the_chain_fits_joints_which_lie_on_the_curve(name):
    gait = PRESETS[name]
    points, joint_index = joints_on_grid_points()
    data = gait_kinematics(gait, ROBOT, points=points, steps_per_cycle=40)
    # the same states from a fresh oscillator, the chain fit called directly
    osc = Oscillator(B=gait.B, M=gait.M, omega=gait.omega, R=gait.R, k_b=gait.k_b, k_m=gait.k_m)
    osc.settle()
    b, m, phi = osc.sample(data['t'])
    n_all = len(ROBOT.driven_link_lengths_m)
    n_driven = gait.driven_joints or n_all
    drv = np.array(ROBOT.driven_link_lengths_m[n_all - n_driven :])
    L = drv.sum()
    fit = fit_chain(b, m, phi, gait.k, gait.c0, gait.c1, gait.c2, drv / L)
    mid = data['position'][:, joint_index]  # (S, nose + joints + tail, 2)
    head = ROBOT.head_length_m
    first = n_all - n_driven + 1  # index of the fit's p_0 (the first driven joint)
    x_joint = head / 2 - head - sum(ROBOT.driven_link_lengths_m[: n_all - n_driven])
    # undriven part: straight along -x
    expected_fixed = head / 2 - np.concatenate(
        [[0.0], head + np.cumsum([0.0, *ROBOT.driven_link_lengths_m[: n_all - n_driven]])]
    )
    np.testing.assert_allclose(
        mid[:, : first + 1, 0],
        np.broadcast_to(expected_fixed, mid[:, : first + 1, 0].shape),
        atol=1e-15,
    )
    np.testing.assert_allclose(mid[:, : first + 1, 1], 0.0, atol=1e-15)
    # driven part: fish_head is the curve frame turned by 180 degrees, scaled by L
    np.testing.assert_allclose(mid[:, first:, 0], x_joint - fit.x * L, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mid[:, first:, 1], -(fit.y - fit.y[:, :1]) * L, rtol=0, atol=1e-12)
    # and back in the curve frame every joint is on eq. 7
    X = (x_joint - mid[:, first:, 0]) / L
    y = h(0.0, b, m, phi, gait)[:, None] - mid[:, first:, 1] / L
    np.testing.assert_allclose(
        y, h(X, b[:, None], m[:, None], phi[:, None], gait), rtol=0, atol=1e-12
    )
    # every link keeps its length
    seg = np.linalg.norm(np.diff(mid, axis=1), axis=-1)
    np.testing.assert_allclose(seg, np.broadcast_to(ROBOT.lengths_m, seg.shape), atol=1e-12)
    # the exported joint points are those
    np.testing.assert_allclose(data['joint_position'], mid, rtol=0, atol=1e-15)


def test_points_between_joints_lie_on_their_straight_link():
    gait = PRESETS['s_turn']
    data = gait_kinematics(gait, ROBOT, points=37, steps_per_cycle=20)
    ends = np.cumsum([0.0, *ROBOT.lengths_m])
    jp = data['joint_position']
    for i, s in enumerate(data['s']):
        link = min(np.searchsorted(ends, s, side='right') - 1, len(ROBOT.lengths_m) - 1)
        a, b = jp[:, link], jp[:, link + 1]
        d = (b - a) / ROBOT.lengths_m[link]
        off = data['position'][:, i] - a
        along = np.sum(off * d, axis=-1)
        across = off[:, 0] * d[:, 1] - off[:, 1] * d[:, 0]
        np.testing.assert_allclose(along, s - ends[link], atol=1e-12)
        np.testing.assert_allclose(across, 0.0, atol=1e-12)


@pytest.mark.parametrize('name', ['cruising_straight', 'c_turn', 's_turn'])
@pytest.mark.parametrize('settled', [True, False])
def test_velocities_match_central_differences_of_positions(name, settled):
    gait = PRESETS[name]
    # away from sin(phi) = 0, where phi' jumps when R != 1
    t = np.array([0.05, 0.13, 0.31, 0.47, 0.66, 0.83]) * gait.period + (0 if settled else 0.4)
    eps = 1e-6
    now = joint_points(gait, ROBOT, t, settled=settled)
    assert np.all(np.abs(np.sin(now['phi'])) > 0.05)
    ahead = joint_points(gait, ROBOT, t + eps, settled=settled)['position']
    behind = joint_points(gait, ROBOT, t - eps, settled=settled)['position']
    fd = (ahead - behind) / (2 * eps)
    scale = np.abs(now['velocity']).max()
    assert scale > 0.05  # the body does move
    np.testing.assert_allclose(now['velocity'], fd, rtol=0, atol=1e-7 * max(scale, 1))


def test_midline_velocities_between_joints_match_differences_too():
    gait = PRESETS['cruising_turn']
    eps = 1e-6
    a = gait_kinematics(gait, ROBOT, points=23, steps_per_cycle=10, phase=0.3)
    b = gait_kinematics(
        gait, ROBOT, points=23, steps_per_cycle=10, phase=0.3 + eps * gait.omega
    )  # R = 1: a phase shift is a time shift
    fd = (b['position'] - a['position']) / eps
    np.testing.assert_allclose(a['velocity'], fd, rtol=0, atol=3e-5)


@pytest.mark.parametrize('name', list(PRESETS))
def test_a_cycle_of_a_steady_gait_is_periodic(name):
    data = gait_kinematics(PRESETS[name], ROBOT, points=51, steps_per_cycle=64, cycles=1)
    for key in ('position', 'velocity', 'outline', 'joint_targets'):
        np.testing.assert_allclose(data[key][-1], data[key][0], rtol=0, atol=1e-12)
    two = gait_kinematics(PRESETS[name], ROBOT, points=51, steps_per_cycle=64, cycles=2)
    np.testing.assert_allclose(two['position'][64:], two['position'][:65], rtol=0, atol=1e-12)


def test_the_outline_of_a_straight_body_is_its_links_rectangles_counter_clockwise():
    straight = PRESETS['cruising_straight'].replace(M=0.0)
    data = gait_kinematics(straight, ROBOT, points=11, steps_per_cycle=4)
    poly = data['outline'][0]
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    widths = np.array(ROBOT.width_m)
    assert area == pytest.approx(np.sum(2 * widths * np.array(ROBOT.lengths_m)), rel=1e-12)
    assert poly[0] == pytest.approx([ROBOT.head_length_m / 2, widths[0]])


def test_the_outline_of_a_bent_body_holds_every_midline_point_inside():
    from matplotlib.path import Path

    data = gait_kinematics(PRESETS['c_turn_stationary'], ROBOT, points=60, steps_per_cycle=20)
    for poly, mid in zip(data['outline'], data['position'], strict=True):
        x, y = poly[:, 0], poly[:, 1]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # counter-clockwise
        assert Path(poly).contains_points(mid[1:-1]).all()


@pytest.mark.parametrize('points', [0, 1, -5, MAX_POINTS + 1, 10**9, 2.5])
def test_a_point_count_outside_the_limits_is_refused_with_them(points):
    with pytest.raises(KinematicsError, match=f'from 2 .* to {MAX_POINTS}'):
        check_request(points, 10)


def test_an_export_too_big_for_one_file_is_refused_with_its_size():
    with pytest.raises(KinematicsError, match='80,080,000 numbers'):
        gait_kinematics(PRESETS['c_turn'], ROBOT, points=10_000, steps_per_cycle=1000)
