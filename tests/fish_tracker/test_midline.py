"""The midline comparison's core (`fish_tracker.midline`) against signals whose lag, ratio
and error are known by construction or in closed form."""

import math

import numpy as np
import pytest

from fish_tracker.midline import (
    MidlineError,
    analysis_window,
    chain_points,
    compare_motion,
    fit_time_offset,
    fundamental,
    lag_and_ratio,
    periodic_samples,
)

F = 1.3  # Hz
T = 1.0 / F


def commanded(t):
    """A periodic, not sinusoidal joint command (harmonics as an R != 1 gait has)."""
    w = 2 * math.pi * F * t
    return 0.4 * np.cos(w + 0.3) + 0.08 * np.cos(2 * w - 1.0) + 0.03 * np.sin(3 * w) + 0.05


@pytest.mark.parametrize(
    'lag, ratio', [(0.020, 1.0), (0.0, 0.7), (0.123, 0.45), (-0.05, 1.2), (0.37 * T, 0.9)]
)
def test_a_delayed_scaled_copy_gives_back_its_lag_and_ratio(lag, ratio):
    # even samples over whole cycles, on two clocks (about 50 Hz and 97 Hz)
    t_c = 6 * T * np.arange(231) / 231
    t_m = 6 * T * np.arange(448) / 448 + 0.0013
    got_lag, got_ratio = lag_and_ratio(t_c, commanded(t_c), t_m, ratio * commanded(t_m - lag), F)
    assert got_lag == pytest.approx(lag, abs=1e-12)
    assert got_ratio == pytest.approx(ratio, rel=1e-12)


def test_the_fundamental_of_a_sampled_cosine_is_exact_over_whole_cycles():
    t = np.arange(400) / 400 * 4 * T
    amp, phase, mean = fundamental(t, 0.3 + 0.7 * np.cos(2 * math.pi * F * t - 0.9), F)
    assert (amp, phase, mean) == pytest.approx((0.7, 0.9, 0.3), abs=1e-12)


def rate_limited(target, t, v):
    """Brute force: the output moves towards the target at most v rad/s."""
    out = np.empty_like(target)
    out[0] = target[0]
    dt = t[1] - t[0]
    for i in range(1, t.size):
        out[i] = out[i - 1] + np.clip(target[i] - out[i - 1], -v * dt, v * dt)
    return out


@pytest.mark.parametrize('v', [0.5, 1.0, 1.5])
def test_a_slew_rate_limited_sine_falls_to_the_triangles_fundamental(v):
    A, w = 0.5, 2 * math.pi * F  # A w = 4.08 rad/s; v < 0.537 A w: a triangle
    assert v < 0.537 * A * w
    t = np.arange(0, 12 * T, 1e-4)
    target = A * np.sin(w * t)
    out = rate_limited(target, t, v)
    keep = t >= 6 * T  # the start-up is over
    # closed form: a triangle of amplitude pi v / (2 w), whose fundamental is 8 / pi^2 of it
    expected = (8 / math.pi**2) * (math.pi * v / (2 * w)) / A
    _, ratio = lag_and_ratio(t[keep], target[keep], t[keep], out[keep], F)
    assert ratio == pytest.approx(expected, rel=2e-3)


def test_chain_points_of_a_straight_and_a_bent_chain():
    lengths = np.array([0.08, 0.08, 0.11])
    straight = chain_points(np.zeros((1, 3)), lengths)[0]
    assert straight == pytest.approx(
        np.column_stack([np.cumsum([0, 0.08, 0.08, 0.11]) / 0.27, np.zeros(4)]), abs=1e-15
    )
    bent = chain_points(np.array([[0.0, math.pi / 2, 0.0]]), lengths)[0]
    u = lengths / lengths.sum()
    assert bent[-1] == pytest.approx([u[0], u[1] + u[2]], abs=1e-15)  # +y: the fish's right


def test_compare_motion_reports_an_offset_as_the_rms_error_and_the_midlines_apart():
    t_c = np.arange(0, 5 * T, 0.02)
    cmd = np.column_stack([commanded(t_c), 0.5 * commanded(t_c)])
    t_m = t_c  # at the commanded stamps, so that interpolating the command is exact
    meas = np.column_stack([commanded(t_m) + 0.01, 0.5 * commanded(t_m)])
    meas[::7, 1] = np.nan  # a joint not seen now and then
    window = analysis_window(0.0, t_c[-1], T, 3)
    assert window[1] - window[0] == pytest.approx(3 * T)
    out = compare_motion(t_c, cmd, t_m, meas, [0.1, 0.1], T, window, phases=4)
    j1, j2 = out['joints']
    assert j1['rms_error_rad'] == pytest.approx(0.01, rel=1e-6)
    assert j2['rms_error_rad'] == pytest.approx(0.0, abs=1e-15)
    assert j1['amplitude_ratio'] == pytest.approx(1.0, abs=1e-3)
    assert j2['measured_samples'] < len(t_m[(t_m >= window[0]) & (t_m <= window[1])])
    assert len(out['phases']) == 4 and out['midline_rms_distance'] > 0


def test_too_little_data_is_refused():
    t = np.arange(3) * 0.1
    with pytest.raises(MidlineError, match='fewer than 4'):
        compare_motion(t, np.zeros((3, 1)), t, np.zeros((3, 1)), [0.1], 1.0, (0.0, 1.0))
    assert analysis_window(0.0, 0.5, 1.0, 3) is None


def command_table(samples=1000, n=3):
    """:func:`commanded` for ``n`` joints (each scaled and delayed along the body) over one
    period, at T k / samples."""
    s = T * np.arange(samples) / samples
    return np.column_stack([(1 + 0.5 * j) * commanded(s - 0.05 * j) for j in range(n)])


def test_periodic_samples_wrap_and_interpolate_the_table():
    table = command_table()
    s = np.array([0.0, 0.1234, T - 1e-9, 3 * T + 0.1234, -T + 0.1234])
    got = periodic_samples(table, T, s)
    want = np.column_stack([(1 + 0.5 * j) * commanded(s - 0.05 * j) for j in range(3)])
    assert np.allclose(got, want, atol=1e-5)  # linear between 1000 samples a period


@pytest.mark.parametrize('offset', [0.0, 0.01, 0.3 * T, 0.5 * T, T - 0.004])
def test_the_fitted_time_offset_is_the_one_the_measured_angles_were_made_with(offset):
    # 30 frames a second on a clock of its own (t = 512.3 s at the first), some not seen
    t = 512.3 + np.arange(130) / 30
    measured = np.column_stack(
        [(1 + 0.5 * j) * commanded(t + offset - 0.05 * j) for j in range(3)]
    )
    measured[::4, 1] = np.nan
    tau, rms = fit_time_offset(t, measured, T, command_table())
    # the offset is the command's time at the measured t = 0
    d = (tau - offset) % T
    assert min(d, T - d) < 1e-5
    assert 0 <= tau < T and rms < 1e-4


def test_a_scaled_joint_leaves_the_fitted_offset_alone_and_too_few_angles_are_refused():
    t = np.arange(100) / 25
    measured = np.column_stack([(1 + 0.5 * j) * commanded(t + 0.2 - 0.05 * j) for j in range(3)])
    measured[:, 1] *= 0.8  # a slow servo: smaller, same phase
    tau, _ = fit_time_offset(t, measured, T, command_table())
    assert tau == pytest.approx(0.2, abs=1e-3)
    with pytest.raises(MidlineError, match='3 measured joint angles: at least 4'):
        fit_time_offset(t[:3], measured[:3, :1], T, command_table())
