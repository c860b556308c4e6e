"""Chain fit (eqs. 43-46) against an independent brute-force root search."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from fish_cpg import _chain_numba
from fish_cpg.chain import fit_chain, joint_angles
from fish_cpg.generator import GaitGenerator
from fish_msgs_py.gait import PRESETS


def curve(x, b, m, phi, g):
    return (g.c0 + g.c1 * x + g.c2 * x * x) * (b + m * math.cos(phi - g.k * x))


def brute_force_chain(b, m, phi, g, lengths, scan=4000):
    """Joint points by scanning each circle's x range for the first sign change of
    distance - length, refined by brentq (written independently of fish_cpg.chain)."""
    points = [(0.0, curve(0.0, b, m, phi, g))]
    for length in lengths:
        xp, yp = points[-1]

        def f(x, xp=xp, yp=yp, length=length):
            return math.hypot(x - xp, curve(x, b, m, phi, g) - yp) - length

        xs = np.linspace(xp, xp + length, scan + 1)
        # the scan in one numpy call (the same distance as f, on an array)
        ys = (g.c0 + g.c1 * xs + g.c2 * xs * xs) * (b + m * np.cos(phi - g.k * xs))
        values = np.hypot(xs - xp, ys - yp) - length
        j = 1 + int(np.argmax(values[1:] >= 0))
        assert values[j] >= 0, 'no sign change in the scan'
        x = xs[j] if values[j] == 0 else brentq(f, xs[j - 1], xs[j], xtol=1e-15, rtol=1e-15)
        points.append((x, curve(x, b, m, phi, g)))
    return np.array(points)


BACKENDS = ['numpy'] + (['numba'] if _chain_numba.AVAILABLE else [])


@pytest.mark.parametrize('backend', BACKENDS)
@pytest.mark.parametrize('name', sorted(PRESETS))
def test_every_joint_is_on_the_curve_and_every_link_has_its_length_over_a_cycle(name, backend):
    gait = PRESETS[name]
    gen = GaitGenerator(gait, settled=True)
    _, b, m, phi = gen.cycle(frames=40)
    alpha, fit = joint_angles(
        b,
        m,
        phi,
        gait.k,
        gait.c0,
        gait.c1,
        gait.c2,
        gen.link_lengths,
        gait.driven_joints,
        backend=backend,
    )
    lengths = gen.link_lengths[gen.link_lengths.size - (gait.driven_joints or 5) :]
    lengths = lengths / lengths.sum()
    for j in range(b.size):
        on_curve = [curve(x, b[j], m[j], phi[j], gait) for x in fit.x[j]]
        np.testing.assert_allclose(fit.y[j], on_curve, rtol=0, atol=1e-9)
        seg = np.hypot(np.diff(fit.x[j]), np.diff(fit.y[j]))
        np.testing.assert_allclose(seg, lengths, rtol=0, atol=1e-9)
        ref = brute_force_chain(b[j], m[j], phi[j], gait, lengths)
        np.testing.assert_allclose(fit.x[j], ref[:, 0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(fit.y[j], ref[:, 1], rtol=0, atol=1e-9)
        # eqs. 45-46 from the brute-force points
        theta = np.arctan2(np.diff(ref[:, 1]), np.diff(ref[:, 0]))
        ref_alpha = np.diff(np.concatenate([[0.0], theta]))
        n_undriven = alpha.shape[1] - ref_alpha.size
        np.testing.assert_allclose(alpha[j, n_undriven:], ref_alpha, atol=1e-9)
        assert np.all(alpha[j, :n_undriven] == 0.0)


def test_undriven_joints_are_held_at_zero_and_the_driven_ones_fit_their_own_length():
    gait = PRESETS['c_turn']
    assert gait.driven_joints == 2
    gen = GaitGenerator(gait, settled=True)
    alpha = gen.joint_targets(*gen.cycle(10)[1:])
    assert alpha.shape == (10, 5)
    assert np.all(alpha[:, :3] == 0.0)
    assert np.all(np.abs(alpha[:, 3:]).max(axis=0) > 0.1)
    assert gen.driven_length == pytest.approx(0.08 + 0.11)


def test_a_straight_curve_gives_straight_joints():
    fit = fit_chain(0.0, 0.0, 0.0, math.pi, 0.0, 0.05, 0.15, [0.2] * 5)
    np.testing.assert_allclose(fit.x[0], np.linspace(0, 1, 6), atol=1e-12)
    np.testing.assert_allclose(fit.alpha, 0.0, atol=1e-12)


def test_positive_offset_bends_every_joint_positive():
    # B > 0 with M = 0: a curve bending to +h (the fish's right) gives positive angles.
    fit = fit_chain(3.0, 0.0, 0.0, math.pi / 8, 0.0, 0.05, 0.15, [0.2] * 5)
    assert np.all(fit.alpha > 0)


def test_vectorised_fit_equals_one_at_a_time():
    gait = PRESETS['s_turn']
    gen = GaitGenerator(gait, settled=True)
    _, b, m, phi = gen.cycle(25)
    batched = gen.joint_targets(b, m, phi)
    single = np.array(
        [gen.joint_targets(b[i : i + 1], m[i : i + 1], phi[i : i + 1])[0] for i in range(b.size)]
    )
    np.testing.assert_allclose(batched, single, atol=1e-13)


def test_bad_link_lengths_are_refused():
    with pytest.raises(ValueError, match='link lengths'):
        fit_chain(0, 1, 0, 1, 0, 0.05, 0.15, [0.2, -0.1])
    with pytest.raises(ValueError, match='driven_joints'):
        joint_angles(0, 1, 0, 1, 0, 0.05, 0.15, [0.2] * 5, driven_joints=6)


@pytest.mark.skipif(not _chain_numba.AVAILABLE, reason='numba is not installed')
@pytest.mark.parametrize('name', sorted(PRESETS))
def test_the_compiled_and_the_vectorised_fit_agree(name):
    gait = PRESETS[name]
    gen = GaitGenerator(gait, settled=True)
    _, b, m, phi = gen.cycle(97)
    args = (b, m, phi, gait.k, gait.c0, gait.c1, gait.c2, gen.link_lengths, gait.driven_joints)
    a, fa = joint_angles(*args, backend='numpy')
    c, fc = joint_angles(*args, backend='numba')
    np.testing.assert_allclose(a, c, rtol=0, atol=1e-13)
    np.testing.assert_allclose(fa.x, fc.x, rtol=0, atol=1e-13)
