"""The chain fit of :mod:`fish_cpg.chain` compiled by numba, one sample at a time.

The same algorithm as the numpy version (bracket the first crossing on a grid, start at the
bracket's secant root, Newton steps kept in the bracket); the tests hold the two equal.
"""

import math

import numpy as np

try:
    from numba import njit
except ImportError:
    njit = None

AVAILABLE = njit is not None


def _h(x, b, m, phi, k, c0, c1, c2):
    return (c0 + c1 * x + c2 * x * x) * (b + m * math.cos(phi - k * x))


def _dh(x, b, m, phi, k, c0, c1, c2):
    return (c1 + 2.0 * c2 * x) * (b + m * math.cos(phi - k * x)) + (
        c0 + c1 * x + c2 * x * x
    ) * m * k * math.sin(phi - k * x)


def _fit(b, m, phi, k, c0, c1, c2, lengths, tol, cells, max_iterations):
    S = b.shape[0]
    n = lengths.shape[0]
    xs = np.zeros((S, n + 1))
    ys = np.zeros((S, n + 1))
    for s in range(S):
        bs, ms, ps = b[s], m[s], phi[s]
        xp = 0.0
        yp = _h(0.0, bs, ms, ps, k, c0, c1, c2)
        ys[s, 0] = yp
        for i in range(n):
            length = lengths[i]
            l2 = length * length
            lo, g_lo = xp, -l2
            hi, g_hi = xp + length, 0.0
            for j in range(1, cells + 1):
                xc = xp + length * j / cells
                yc = _h(xc, bs, ms, ps, k, c0, c1, c2)
                g = (xc - xp) ** 2 + (yc - yp) ** 2 - l2
                if g >= 0.0:
                    hi, g_hi = xc, g
                    break
                lo, g_lo = xc, g
            x = lo + (hi - lo) * (-g_lo) / (g_hi - g_lo)
            for _ in range(max_iterations):
                y = _h(x, bs, ms, ps, k, c0, c1, c2)
                g = (x - xp) ** 2 + (y - yp) ** 2 - l2
                if g == 0.0:
                    break
                if g < 0.0:
                    lo = x
                else:
                    hi = x
                dg = 2.0 * (x - xp) + 2.0 * (y - yp) * _dh(x, bs, ms, ps, k, c0, c1, c2)
                step = x - g / dg if dg != 0.0 else math.nan
                inside = math.isfinite(step) and lo <= step <= hi
                if inside and abs(step - x) <= tol * length:
                    x = step
                    break
                x = step if inside else 0.5 * (lo + hi)
                if hi - lo <= tol * length:
                    break
            xs[s, i + 1] = x
            yp = _h(x, bs, ms, ps, k, c0, c1, c2)
            ys[s, i + 1] = yp
            xp = x
    return xs, ys


if AVAILABLE:
    _opts = dict(cache=True, error_model='numpy')
    _h = njit(**_opts)(_h)
    _dh = njit(**_opts)(_dh)
    fit = njit(**_opts)(_fit)
else:
    fit = None
