"""The motions of Table I, the classifier, and the presets of Tables II and III."""

import math

from fish_msgs_py.gait import PRESETS, Gait

#: The motions of Table I, in the paper's order.
MOTIONS = ('cruising_straight', 'cruising_turn', 'c_turn', 'small_radius_turn', 's_turn')
UNCLASSIFIED = 'unclassified'

#: Relative tolerance of the equalities of Table I (B = 0, |B| = |M|, R = 1, k boundaries).
_REL_TOL = 1e-9
_ABS_TOL = 1e-12


def _eq(a, b):
    return math.isclose(a, b, rel_tol=_REL_TOL, abs_tol=_ABS_TOL)


def _lt(a, b):
    return a < b and not _eq(a, b)


def _le(a, b):
    return a < b or _eq(a, b)


def classify(gait=None, *, B=None, M=None, R=None, k=None):
    """The Table I row a parameter set fits, or ``'unclassified'``.

    Give a :class:`~fish_msgs_py.gait.Gait` or the four keywords. Equalities hold to a
    relative 1e-9, so a k typed as 3.14159 is below pi and 3.1416 above it.
    """
    if gait is not None:
        B, M, R, k = gait.B, gait.M, gait.R, gait.k
    b, m = abs(B), abs(M)
    if _eq(R, 1.0) and _lt(0.0, k):
        if _eq(B, 0.0):
            return 'cruising_straight'
        if _lt(0.0, b) and _lt(b, m):
            return 'cruising_turn'
    if _lt(1.0, R) and _lt(0.0, k) and _le(k, math.pi / 2):
        if _eq(b, m):
            return 'c_turn'
        if _lt(m, b):
            return 'small_radius_turn'
    if _lt(R, 1.0) and _lt(math.pi / 2, k) and _le(k, math.pi) and _le(m, b):
        return 's_turn'
    return UNCLASSIFIED


__all__ = ['MOTIONS', 'PRESETS', 'UNCLASSIFIED', 'Gait', 'classify']
