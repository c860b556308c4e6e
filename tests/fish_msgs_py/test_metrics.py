"""Swimming metrics on synthetic trajectories with known answers."""

import math

import numpy as np
import pytest

from fish_msgs_py import metrics
from fish_msgs_py.metrics import (
    angular_impulse_per_cycle,
    first_contact,
    fit_circle,
    metrics_window,
    swimming_metrics,
    whole_cycles,
)


def circle_run(radius, omega, period=1.0, duration=20.0, wobble=0.0):
    t = np.arange(0, duration + 1e-9, 0.01)
    ang = omega * t
    cm = np.column_stack([1.5 + radius * np.sin(ang), 1.0 - radius * np.cos(ang)])
    cm += wobble * np.sin(2 * np.pi * t / period)[:, None] * np.array([[0.3, 1.0]])
    return t, cm, ang


def test_a_circle_at_known_radius_and_rate_is_measured_back():
    t, cm, heading = circle_run(0.4, math.radians(12))
    m = swimming_metrics(t, cm, heading, 1.0)
    assert m['turning_radius_m'] == pytest.approx(0.4, rel=1e-6)
    assert m['mean_yaw_rate_deg_s'] == pytest.approx(12.0, rel=1e-9)
    chord = 2 * 0.4 * math.sin(math.radians(12) / 2)  # CM sampled once per cycle
    assert m['mean_speed_m_s'] == pytest.approx(chord, rel=1e-9)
    assert m['cycles'] == 10 and m['window_s'] == [10.0, 20.0]


def test_sampling_once_per_cycle_removes_the_in_cycle_wobble():
    t, cm, heading = circle_run(0.4, math.radians(12), wobble=0.02)
    m = swimming_metrics(t, cm, heading, 1.0)
    assert m['turning_radius_m'] == pytest.approx(0.4, rel=1e-6)


def test_a_straight_run_has_no_turning_radius():
    t = np.arange(0, 10.001, 0.01)
    cm = np.column_stack([0.1 * t, np.full_like(t, 1.0)])
    m = swimming_metrics(t, cm, np.zeros_like(t), 1.0)
    assert m['turning_radius_m'] is None
    assert m['mean_speed_m_s'] == pytest.approx(0.1)


def test_cycles_are_counted_from_zero_and_too_short_a_run_is_refused():
    np.testing.assert_allclose(whole_cycles(np.linspace(0, 4.3, 50), 0.5), [2.5, 3.0, 3.5, 4.0])
    with pytest.raises(ValueError, match='no whole cycle'):
        swimming_metrics(np.linspace(0, 1.5, 20), np.zeros((20, 2)), np.zeros(20), 1.0)


def test_fit_circle_needs_three_points_and_finds_the_centre():
    with pytest.raises(ValueError, match='at least 3'):
        fit_circle([[0, 0], [1, 1]])
    a = np.linspace(0.3, 2.0, 7)
    cx, cy, r = fit_circle(np.column_stack([2 + 0.7 * np.cos(a), -1 + 0.7 * np.sin(a)]))
    assert (cx, cy, r) == pytest.approx((2, -1, 0.7), abs=1e-9)


def test_angular_impulse_is_the_change_of_momentum_per_cycle():
    t = np.linspace(0, 3, 301)
    starts, impulse = angular_impulse_per_cycle(t, 0.5 * t**2, 1.0)
    np.testing.assert_allclose(starts, [0, 1, 2])
    np.testing.assert_allclose(impulse, [0.5, 1.5, 2.5])


@pytest.mark.parametrize('angle', [0.0, 0.7, -2.5])
def test_the_tail_beat_amplitude_is_the_peak_to_peak_across_the_swimming_direction(angle):
    # a fish swimming at 0.1 m/s along ``angle``, its tail tip 0.3 m behind the CM and
    # beating +-0.04 m across (with a slow sway along, which must not count)
    t = np.linspace(0.0, 10.0, 10001)
    d = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-d[1], d[0]])
    cm = np.outer(0.1 * t, d)
    beat = 0.04 * np.sin(2 * math.pi * t) + 0.01
    along = -0.3 + 0.01 * np.cos(4 * math.pi * t)
    tail = cm + np.outer(along, d) + np.outer(beat, n)
    amplitude = metrics.tail_beat_amplitude(t, tail, cm, 1.0)
    assert amplitude == pytest.approx(0.08, rel=1e-4)


def test_a_fish_on_the_spot_is_measured_across_its_own_axis():
    t = np.linspace(0.0, 6.0, 6001)
    cm = np.zeros((t.size, 2))
    tail = np.column_stack([np.full(t.size, -0.4), 0.05 * np.sin(2 * math.pi * t)])
    assert metrics.tail_beat_amplitude(t, tail, cm, 1.0) == pytest.approx(0.1, rel=1e-4)


def test_strouhal_cost_of_transport_and_slip_ratio_by_hand():
    assert metrics.strouhal(1.5, 0.08, 0.2) == pytest.approx(0.6)
    assert metrics.strouhal(1.5, 0.08, 0.0) is None
    t = np.linspace(0.0, 4.0, 401)
    power = np.full(t.size, 0.3)  # W
    cot = metrics.cost_of_transport(t, power, 0.8, 0.15, start=2.0)
    assert cot == pytest.approx(0.3 / (0.8 * 9.80665 * 0.15))
    # V = 2 pi f L / k: a wave of k = pi over 0.4 m at 1 Hz runs at 0.8 m/s
    assert metrics.slip_ratio(0.2, 1.0, math.pi, 0.4) == pytest.approx(0.25)
    assert metrics.slip_ratio(0.2, 1.0, 0.0, 0.4) is None


def test_the_metrics_window_without_contact_is_the_last_half():
    t = np.linspace(0.0, 16.0, 1601)
    w = metrics_window(t, 1.0)
    assert w.as_dict() == {
        'start_s': 8.0,
        'end_s': 16.0,
        'cycles': 8,
        'first_wall_contact_s': None,
        'reason': 'no wall contact: metrics over 8.0-16.0 s (8 cycles), the '
        'whole cycles of the last half of the run',
    }


def test_the_metrics_window_ends_at_the_last_whole_cycle_before_a_contact():
    t = np.linspace(0.0, 16.0, 1601)
    w = metrics_window(t, 1.0, contact_s=11.2)
    np.testing.assert_allclose(w.bounds, [8.0, 9.0, 10.0, 11.0])
    assert w.reason.startswith(
        'the fish touched a wall at 11.20 s: metrics over 8.0-11.0 s (3 cycles)'
    )
    np.testing.assert_allclose(
        metrics_window(t, 0.5, contact_s=9.0).bounds, [8.0, 8.5, 9.0]
    )  # a cycle ending at the contact counts


@pytest.mark.parametrize(
    'contact, words',
    [
        (5.0, 'before the metrics window of the last half of the run starts at 8.0 s'),
        (8.7, 'before a whole cycle of 1 s of the last half of the run (from 8.0 s) was swum'),
    ],
)
def test_a_contact_before_a_whole_cycle_leaves_the_window_empty_and_says_why(contact, words):
    w = metrics_window(np.linspace(0.0, 16.0, 1601), 1.0, contact_s=contact)
    assert w.empty and w.cycles == 0 and w.start_s is None and w.end_s is None
    assert w.first_wall_contact_s == contact and words in w.reason and 'no metrics' in w.reason


def test_the_first_contact_is_the_first_sample_within_a_millimetre_of_a_wall():
    t = np.arange(6) * 0.5
    clearance = np.array(
        [[0.3, 0.2], [0.1, 0.05], [0.02, 0.0015], [0.01, 0.0005], [0.2, -0.01], [0.3, 0.3]]
    )
    assert first_contact(t, clearance) == 1.5
    assert first_contact(t, clearance + 1.0) is None
