"""The travelling-wave body curve of the general kinematic model (eqs. 7-9).

x runs along the head-tail axis from the first driven joint (x = 0) towards the tail,
normalised by the driven length (so L = 1 by default). h > 0 is to the fish's right (the
sign convention of :mod:`fish_msgs_py.contract`).
"""

import numpy as np


def envelope(x, c0, c1, c2):
    """Amplitude envelope c0 + c1 x + c2 x^2 (eq. 7)."""
    return c0 + c1 * x + c2 * x * x


def lateral_displacement(x, b, m, phi, k, c0, c1, c2):
    """h(x, t) = (c0 + c1 x + c2 x^2) [b + m cos(phi - k x)] (eq. 7); arrays broadcast."""
    return envelope(x, c0, c1, c2) * (b + m * np.cos(phi - k * x))


def lateral_slope(x, b, m, phi, k, c0, c1, c2):
    """dh/dx of eq. 7 (used by the chain fit's Newton steps)."""
    return (c1 + 2.0 * c2 * x) * (b + m * np.cos(phi - k * x)) + envelope(
        x, c0, c1, c2
    ) * m * k * np.sin(phi - k * x)


def tail_displacement(b, m, phi, k, c0, c1, c2, L=1.0):
    """h_end(t) = h(L, t) (eq. 8)."""
    return lateral_displacement(L, b, m, phi, k, c0, c1, c2)


def max_amplitude(B, M, c0, c1, c2, L=1.0):
    """H = (c0 + c1 L + c2 L^2)(B + M) (eq. 9)."""
    return envelope(L, c0, c1, c2) * (B + M)
