"""Fitting the robot's links onto the body curve (eqs. 43-46), over many samples at once.

At each sample the joint points p_0 = (0, 0), p_1, ..., p_n lie on y = h(x) with
|p_i - p_(i-1)| = l_i; the tail tip is the last point. Each point is the first crossing, to
the right of the previous point, of the circle of radius l_i about it with the curve. The
crossing is bracketed on a grid between x_(i-1) and x_(i-1) + l_i (the circle's far side,
where the squared-distance residual cannot be negative) and then solved by Newton steps
kept inside the bracket (a step that would leave it bisects instead).

Link angles theta_i = atan2(y_i - y_(i-1), x_i - x_(i-1)) with the head along +x
(theta_0 = 0); joint angles alpha_i = theta_i - theta_(i-1) (eq. 46).
"""

from dataclasses import dataclass

import numpy as np

from fish_cpg import _chain_numba
from fish_cpg.body_wave import lateral_displacement, lateral_slope
from fish_cpg.errors import ChainFitError

#: Grid cells per link used to bracket the first crossing.
BRACKET_CELLS = 32
#: Newton / bisection iterations at most; convergence usually takes 4-6.
MAX_ITERATIONS = 60


@dataclass
class ChainFit:
    """Result of a chain fit over S samples with n driven links.

    Attributes:
        x, y: (S, n + 1) joint points in the curve frame (normalised units), p_0 first.
        theta: (S, n) link angles, rad.
        alpha: (S, n) joint angles of the driven joints, rad (eq. 46).
    """

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    alpha: np.ndarray


def fit_chain(b, m, phi, k, c0, c1, c2, lengths, tol=1e-14, backend='auto'):
    """Fit links of normalised ``lengths`` onto the curve at each sample (b, m, phi).

    Args:
        b: offset state at each sample, shape (S,) (or a scalar).
        m: amplitude state at each sample, shape (S,) (or a scalar).
        phi: phase state at each sample, shape (S,) (or a scalar).
        k: wave number of eq. 7.
        c0: envelope constant of eq. 7.
        c1: envelope coefficient of x in eq. 7.
        c2: envelope coefficient of x^2 in eq. 7.
        lengths: (n,) link lengths in the curve's normalised x units (e.g. summing to 1).
        tol: stop when every bracket is narrower than ``tol`` times the link length.
        backend: ``'numba'`` (compiled, one sample at a time), ``'numpy'`` (vectorised over
            samples) or ``'auto'`` (numba when installed). Both run the same algorithm.

    Returns:
        :class:`ChainFit`.
    """
    lengths = np.asarray(lengths, dtype=float).ravel()
    if lengths.size == 0 or not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
        raise ChainFitError(f'link lengths must be finite and > 0, received {lengths}')
    b, m, phi = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(a, dtype=float)) for a in (b, m, phi))
    )
    b, m, phi = (np.ascontiguousarray(a.ravel()) for a in (b, m, phi))
    if backend == 'auto':
        backend = 'numba' if _chain_numba.AVAILABLE else 'numpy'
    if backend == 'numba':
        xs, ys = _chain_numba.fit(
            b,
            m,
            phi,
            float(k),
            float(c0),
            float(c1),
            float(c2),
            lengths,
            float(tol),
            BRACKET_CELLS,
            MAX_ITERATIONS,
        )
    elif backend == 'numpy':
        xs, ys = _fit_numpy(b, m, phi, k, c0, c1, c2, lengths, tol)
    else:
        raise ChainFitError(f"backend must be 'auto', 'numba' or 'numpy', not {backend!r}")
    return _angles(xs, ys)


def _fit_numpy(b, m, phi, k, c0, c1, c2, lengths, tol):
    n_samples, n_links = b.size, lengths.size
    xs = np.zeros((n_samples, n_links + 1))
    ys = np.zeros((n_samples, n_links + 1))
    ys[:, 0] = lateral_displacement(0.0, b, m, phi, k, c0, c1, c2)

    def residual(x, xp, yp, length):
        y = lateral_displacement(x, b, m, phi, k, c0, c1, c2)
        return (x - xp) ** 2 + (y - yp) ** 2 - length * length, y

    grid = np.linspace(0.0, 1.0, BRACKET_CELLS + 1)[1:]
    rows = np.arange(n_samples)
    for i, length in enumerate(lengths):
        xp, yp = xs[:, i], ys[:, i]
        # Bracket the first crossing: scan the circle's x range for the first g >= 0.
        cand = xp[:, None] + length * grid[None, :]
        y_cand = lateral_displacement(cand, b[:, None], m[:, None], phi[:, None], k, c0, c1, c2)
        g_cand = (cand - xp[:, None]) ** 2 + (y_cand - yp[:, None]) ** 2 - length * length
        first = np.argmax(g_cand >= 0.0, axis=1)  # the last cell always has g >= 0
        hi = cand[rows, first]
        g_hi = g_cand[rows, first]
        lo = np.where(first > 0, cand[rows, np.maximum(first - 1, 0)], xp)
        g_lo = np.where(first > 0, g_cand[rows, np.maximum(first - 1, 0)], -length * length)
        # Start from the secant through the bracket ends (its root lies inside it).
        x = lo + (hi - lo) * (-g_lo) / (g_hi - g_lo)
        for _ in range(MAX_ITERATIONS):
            g, y = residual(x, xp, yp, length)
            neg = g < 0.0
            lo = np.where(neg, x, lo)
            hi = np.where(neg, hi, x)
            slope = lateral_slope(x, b, m, phi, k, c0, c1, c2)
            dg = 2.0 * (x - xp) + 2.0 * (y - yp) * slope
            with np.errstate(divide='ignore', invalid='ignore'):
                step = x - g / dg
            inside = np.isfinite(step) & (step >= lo) & (step <= hi)
            done = (inside & (np.abs(step - x) <= tol * length)) | (g == 0.0)
            x = np.where(g == 0.0, x, np.where(inside, step, 0.5 * (lo + hi)))
            if np.all(done | (hi - lo <= tol * length)):
                break
        xs[:, i + 1] = x
        ys[:, i + 1] = lateral_displacement(x, b, m, phi, k, c0, c1, c2)
    return xs, ys


def _angles(xs, ys):
    n_samples = xs.shape[0]
    theta = np.arctan2(np.diff(ys, axis=1), np.diff(xs, axis=1))
    alpha = np.diff(np.concatenate([np.zeros((n_samples, 1)), theta], axis=1), axis=1)
    alpha = np.mod(alpha + np.pi, 2.0 * np.pi) - np.pi
    return ChainFit(x=xs, y=ys, theta=theta, alpha=alpha)


def driven_lengths(link_lengths, driven_joints=0):
    """The driven links (the last ``driven_joints`` of ``link_lengths``; 0 = all) and the
    number of undriven joints ahead of them."""
    link_lengths = np.asarray(link_lengths, dtype=float).ravel()
    n = link_lengths.size
    if driven_joints < 0 or driven_joints > n:
        raise ChainFitError(
            f'driven_joints must be 0 (all) or 1..{n} for {n} links, received {driven_joints}'
        )
    n_driven = n if driven_joints == 0 else int(driven_joints)
    return link_lengths[n - n_driven :], n - n_driven


def joint_angles(b, m, phi, k, c0, c1, c2, link_lengths, driven_joints=0, backend='auto'):
    """Joint angles (S, n_links) for the robot: undriven joints 0, the rest fitted.

    Args:
        link_lengths: full lengths of the links behind the head, head to tail, m.
        driven_joints: how many joints, counted from the tail, follow the curve; 0 = all.

    Returns:
        (alpha, fit): alpha of shape (S, n_links); fit is the :class:`ChainFit` of the driven
        part in x normalised by the driven length.
    """
    drv, n_undriven = driven_lengths(link_lengths, driven_joints)
    fit = fit_chain(b, m, phi, k, c0, c1, c2, drv / drv.sum(), backend=backend)
    alpha = np.zeros((fit.alpha.shape[0], n_undriven + drv.size))
    alpha[:, n_undriven:] = fit.alpha
    return alpha, fit
