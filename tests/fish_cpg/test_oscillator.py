"""The oscillator against the paper (Fig. 12, eq. 4) and an independent ODE solve."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fish_cpg.oscillator import Oscillator, advance_phase, critically_damped


def settle_time(times, values, target, band=0.01):
    """First time from which |value - target| stays below band."""
    outside = np.nonzero(np.abs(values - target) >= band)[0]
    return times[outside[-1] + 1]


@pytest.mark.parametrize('rate, expected_s', [(5.0, 3.16), (10.0, 1.58), (15.0, 1.05)])
@pytest.mark.parametrize('which', ['b', 'm'])
def test_step_from_0_to_3_settles_within_0p01_at_the_times_of_fig_12(rate, expected_s, which):
    osc = Oscillator(B=0.0, M=0.0, k_b=10.0, k_m=10.0)
    if which == 'b':
        osc.set_targets(B=3.0, M=0.0, omega=2 * math.pi, R=1.0, k_b=rate, k_m=10.0)
    else:
        osc.set_targets(B=0.0, M=3.0, omega=2 * math.pi, R=1.0, k_b=10.0, k_m=rate)
    t = np.arange(0.0, 8.5, 1e-4)
    b, m, _ = osc.sample(t)
    value = b if which == 'b' else m
    assert settle_time(t, value, 3.0) == pytest.approx(expected_s, abs=0.02)
    # Stepping at the control rate gives the same values at the step times.
    stepped = []
    for _ in range(400):
        stepped.append(getattr(osc.advance(0.02), which))
    ref = (b if which == 'b' else m)[np.round(np.arange(1, 401) * 200).astype(int)]
    np.testing.assert_allclose(stepped, ref, rtol=0, atol=1e-12)


def test_closed_form_matches_an_independent_ode_solve():
    rng = np.random.default_rng(3)
    for _ in range(10):
        x0, v0, target = rng.normal(size=3) * 3
        rate = rng.uniform(0.5, 30)

        def rhs(t, y, rate=rate, target=target):
            return [y[1], rate * (0.25 * rate * (target - y[0]) - y[1])]

        sol = solve_ivp(rhs, (0, 2.0), [x0, v0], rtol=1e-12, atol=1e-12, dense_output=True)
        t = np.linspace(0, 2.0, 50)
        x, v = critically_damped(x0, v0, target, rate, t)
        np.testing.assert_allclose(x, sol.sol(t)[0], atol=1e-8)
        np.testing.assert_allclose(v, sol.sol(t)[1], atol=1e-7)


def positive(osc, dt):
    """sin(phi) > 0 at ``dt`` s after the oscillator's current state."""
    return math.sin(float(osc.sample([dt])[2][0])) > 0


def crossings(osc, step_s, n_crossings):
    """Times of the next sign changes of sin(phi), stepping the oscillator by step_s and
    bisecting inside the step where the sign changed (to 1e-13 s)."""
    found, t = [], 0.0
    while len(found) < n_crossings:
        before = positive(osc, 0.0)
        if positive(osc, step_s) != before:
            lo, hi = 0.0, step_s
            while hi - lo > 1e-13:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if positive(osc, mid) == before else (lo, mid)
            found.append(t + hi)
        osc.advance(step_s)
        t += step_s
    return np.array(found)


@pytest.mark.parametrize('R', [0.5, 1.0, 3.0, 4.0, 10.0])
@pytest.mark.parametrize('frequency', [1.0, 2.7])
def test_share_of_the_period_with_positive_sine_is_R_over_1_plus_R(R, frequency):
    omega = 2 * math.pi * frequency
    osc = Oscillator(B=0, M=1, omega=omega, R=R)
    osc.advance(1e-3)  # start just inside the positive half
    times = crossings(osc, 0.0137, 9)  # a coarse step that never lines up with a crossing
    # times[0]: + to -, times[1]: - to +, ...
    up, down = times[1::2], times[2::2]  # - to + and + to - crossings
    periods = np.diff(up)
    assert np.all(np.abs(periods - 2 * math.pi / omega) < 1e-9)
    positive_share = (down[: periods.size] - up[: periods.size]) / periods
    assert np.all(np.abs(positive_share - R / (1 + R)) < 1e-6)


def test_the_share_holds_across_a_change_of_R_in_the_middle_of_a_cycle():
    omega, R_old, R_new = 2 * math.pi, 3.0, 0.5
    osc = Oscillator(B=0, M=1, omega=omega, R=R_old)
    # Into the positive half by a third of its phase (eq. 4: rate omega (1+R)/(2R)).
    osc.advance((math.pi / 3) / (omega * (1 + R_old) / (2 * R_old)))
    phi_before, alpha_before = osc.state.phi, osc.state.alpha
    osc.set_targets(B=0, M=1, omega=omega, R=R_new, k_b=10, k_m=10)
    assert osc.state.phi == phi_before and osc.state.alpha == alpha_before
    times = crossings(osc, 0.011, 7)
    # The rest of that half runs at the new rate.
    expected = (math.pi - phi_before) / (omega * (1 + R_new) / (2 * R_new))
    assert times[0] == pytest.approx(expected, abs=1e-9)
    up, down = times[1::2], times[2::2]
    periods = np.diff(up)
    np.testing.assert_allclose(periods, 2 * math.pi / omega, atol=1e-9)
    share = (down[: periods.size] - up[: periods.size]) / periods
    np.testing.assert_allclose(share, R_new / (1 + R_new), atol=1e-6)


def test_many_small_steps_equal_one_big_step():
    a = Oscillator(B=2, M=3, omega=5.0, R=4.0, k_b=7, k_m=12)
    b = Oscillator(B=2, M=3, omega=5.0, R=4.0, k_b=7, k_m=12)
    for _ in range(1000):
        a.advance(0.00731)
    b.advance(7.31)
    for name in ('b', 'db', 'm', 'dm'):
        assert getattr(a.state, name) == pytest.approx(getattr(b.state, name), abs=1e-10)
    assert math.cos(a.state.phi) == pytest.approx(math.cos(b.state.phi), abs=1e-9)
    assert a.state.cycles == b.state.cycles


def test_phase_wraps_into_0_2pi_and_counts_cycles():
    phi, cycles = advance_phase(6.2, np.array([0.0, 0.5, 10.0]), 2 * math.pi, 1.0)
    assert np.all((phi >= 0) & (phi < 2 * math.pi))
    assert list(cycles) == [0, 1, 10]


def test_bad_rates_are_refused():
    with pytest.raises(ValueError, match='R'):
        Oscillator(R=0.0)
    with pytest.raises(ValueError, match='dt'):
        Oscillator().advance(-1.0)
