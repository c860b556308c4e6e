"""Swimming metrics of a trajectory: speed, yaw rate, turning radius, angular impulse.

The definitions of design.md's metrics (``fish simulate --json``), so they live with the
contract: `fish simulate` and `fish sweep` use them on simulated runs, `fish analyze` on
tracked ones, and neither the sim nor the tracker depends on the other. Everything here
works on plain arrays (times, CM or head positions, headings), whatever produced them.
"""

import math

import numpy as np

from fish_msgs_py.errors import FishMsgsError

#: Below this heading change over the analysed window (deg) a run counts as straight and has
#: no turning radius.
STRAIGHT_HEADING_CHANGE_DEG = 5.0


def whole_cycles(t, period, start=None):
    """Boundaries t_k of the whole cycles within [start, t[-1]] (start default: half-way).

    Cycles are counted from t = 0, so every boundary is at the same phase of the gait.
    """
    t = np.asarray(t, dtype=float)
    start = t[0] + 0.5 * (t[-1] - t[0]) if start is None else start
    k0 = math.ceil(start / period - 1e-9)
    k1 = math.floor(t[-1] / period + 1e-9)
    return period * np.arange(k0, k1 + 1)


def interpolate(t, values, at):
    """Linear interpolation of (R, ...) ``values`` sampled at ``t`` onto times ``at``."""
    values = np.asarray(values, dtype=float)
    flat = values.reshape(values.shape[0], -1)
    out = np.stack([np.interp(at, t, flat[:, j]) for j in range(flat.shape[1])], axis=-1)
    return out.reshape((len(at),) + values.shape[1:])


def fit_circle(points):
    """Centre (x, y) and radius of the least-squares circle through (K, 2) points.

    An algebraic (Kasa) fit starts a geometric least-squares refinement (scipy).
    """
    points = np.asarray(points, dtype=float)
    if points.shape[0] < 3:
        raise FishMsgsError(f'a circle needs at least 3 points, received {points.shape[0]}')
    x, y = points[:, 0], points[:, 1]
    A = np.column_stack([x, y, np.ones_like(x)])
    sol, *_ = np.linalg.lstsq(A, x * x + y * y, rcond=None)
    cx, cy = sol[0] / 2, sol[1] / 2
    r0 = math.sqrt(max(sol[2] + cx * cx + cy * cy, 1e-12))

    def residual(p):
        return np.hypot(x - p[0], y - p[1]) - p[2]

    from scipy.optimize import least_squares  # 0.2 s of import: only where a fit is made

    res = least_squares(residual, [cx, cy, r0], method='lm')
    return float(res.x[0]), float(res.x[1]), abs(float(res.x[2]))


def swimming_metrics(t, cm, heading, period, start=None):
    """The metrics of design.md over the whole cycles of the window (default: last half).

    Args:
        t: (R,) times, s. cm: (R, 2) centre of mass (or tracked position), m.
        heading: (R,) unwrapped heading of the head, rad (CCW positive).
        period: swimming period, s.

    Returns:
        dict with ``mean_speed_m_s`` (path length of the CM sampled once per cycle at the
        same phase, over time), ``mean_yaw_rate_deg_s`` (heading change over time, CCW
        positive), ``turning_radius_m`` (circle through those samples; None when the heading
        changed less than :data:`STRAIGHT_HEADING_CHANGE_DEG`), ``cycles`` and the window.
    """
    bounds = whole_cycles(t, period, start)
    if bounds.size < 2:
        raise FishMsgsError(
            f'the analysed window holds no whole cycle of {period:g} s: run longer')
    samples = interpolate(t, cm, bounds)
    head = np.interp(bounds, t, heading)
    span = bounds[-1] - bounds[0]
    path = float(np.sum(np.linalg.norm(np.diff(samples, axis=0), axis=1)))
    turn_deg = math.degrees(head[-1] - head[0])
    radius = None
    if abs(turn_deg) >= STRAIGHT_HEADING_CHANGE_DEG and samples.shape[0] >= 3:
        radius = fit_circle(samples)[2]
    return {
        'mean_speed_m_s': path / span,
        'mean_yaw_rate_deg_s': turn_deg / span,
        'turning_radius_m': radius,
        'cycles': int(bounds.size - 1),
        'window_s': [float(bounds[0]), float(bounds[-1])],
    }


def angular_impulse_per_cycle(t, angular_momentum, period):
    """Angular impulse of the fluid about the CM in each whole cycle from t = 0, N m s.

    The fluid is the only external agent, so its moment about the CM is the rate of the
    angular momentum about the CM and its impulse over a cycle is the change of that
    momentum (the paper's Fig. 15; CCW positive here, the paper counts clockwise).
    """
    bounds = whole_cycles(t, period, start=t[0])
    L = np.interp(bounds, t, angular_momentum)
    return bounds[:-1], np.diff(L)


#: Standard gravity, m/s^2 (the weight in the cost of transport).
GRAVITY = 9.80665


def tail_beat_amplitude(t, tail, cm, period, start=None):
    """Peak-to-peak lateral excursion of the tail tip, m, averaged over the whole cycles of
    the window (default: the last half).

    Per cycle, the tail tip's position relative to the centre of mass, across the cycle's
    swimming direction (the CM's displacement over the cycle; the head-to-tail axis for a
    fish that hardly moves): max - min of it.

    Args:
        t: (R,) s. tail, cm: (R, 2) m.
    """
    t = np.asarray(t, float)
    tail, cm = np.asarray(tail, float), np.asarray(cm, float)
    bounds = whole_cycles(t, period, start)
    if bounds.size < 2:
        raise FishMsgsError(
            f'the analysed window holds no whole cycle of {period:g} s: run longer')
    rel = tail - cm
    amplitudes = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        sel = (t >= a - 1e-12) & (t <= b + 1e-12)
        if sel.sum() < 3:
            continue
        move = interpolate(t, cm, [b])[0] - interpolate(t, cm, [a])[0]
        if np.hypot(*move) < 1e-6:
            move = -rel[sel].mean(axis=0)  # hardly moving: across the body's own axis
        direction = move / max(np.hypot(*move), 1e-12)
        across = rel[sel] @ np.array([-direction[1], direction[0]])
        amplitudes.append(float(across.max() - across.min()))
    if not amplitudes:
        raise FishMsgsError('too few samples per cycle to measure the tail beat')
    return float(np.mean(amplitudes))


def strouhal(frequency, amplitude, speed):
    """St = f A / U (None for a fish that does not move)."""
    return None if speed <= 1e-9 else float(frequency * amplitude / speed)


def cost_of_transport(t, power, mass, speed, start):
    """Mean positive mechanical power over ``t >= start`` / (m g U): dimensionless (None for
    a fish that does not move). ``power`` (R,) W: the joints' sum of max(u alpha', 0)."""
    t, power = np.asarray(t, float), np.asarray(power, float)
    sel = t >= start
    if speed <= 1e-9 or sel.sum() < 2:
        return None
    mean_power = float(np.trapezoid(power[sel], t[sel]) / (t[sel][-1] - t[sel][0]))
    return mean_power / (mass * GRAVITY * speed)


def slip_ratio(speed, frequency, k, driven_length):
    """U / V with V = 2 pi f L / k the body wave's speed (phase phi - k x with x the position
    along the driven length L, normalised: model.md eq. 7); None for k = 0 (no travelling
    wave)."""
    if k <= 0:
        return None
    return float(speed / (2 * math.pi * frequency * driven_length / k))
