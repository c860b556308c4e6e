"""Swimming metrics of a trajectory: speed, yaw rate, turning radius, angular impulse.

The definitions of the suite's metrics (``fish simulate --json``), so they live with the
contract: `fish simulate` and `fish sweep` use them on simulated runs, `fish analyze` on
tracked ones, and neither the sim nor the tracker depends on the other. Everything here
works on plain arrays (times, CM or head positions, headings), whatever produced them.
"""

import math
from dataclasses import dataclass

import numpy as np

from fish_msgs_py.errors import FishMsgsError

#: Below this heading change over the analysed window (deg) a run counts as straight and has
#: no turning radius.
STRAIGHT_HEADING_CHANGE_DEG = 5.0


#: A body whose surface comes within this of a wall touches it, m (the simulator's release
#: distance: a link touching a wall stays touching until it is this far clear of it).
WALL_TOUCH_M = 1e-3


def whole_cycles(t, period, start=None, end=None):
    """Boundaries t_k of the whole cycles within [start, end] (start default: half-way, end
    default: the last sample).

    Cycles are counted from t = 0, so every boundary is at the same phase of the gait.
    """
    t = np.asarray(t, dtype=float)
    start = t[0] + 0.5 * (t[-1] - t[0]) if start is None else start
    end = t[-1] if end is None else min(end, t[-1])
    k0 = math.ceil(start / period - 1e-9)
    k1 = math.floor(end / period + 1e-9)
    return period * np.arange(k0, max(k1, k0 - 1) + 1)


@dataclass(frozen=True)
class MetricsWindow:
    """The whole cycles the metrics are taken over, and why those.

    Attributes:
        bounds: (K,) cycle boundaries, s (fewer than 2: no whole cycle, no metrics).
        first_wall_contact_s: when the fish first touched a wall, s (None: it never did).
        reason: one sentence saying which window was used and why (or why there is none).
    """

    bounds: np.ndarray
    first_wall_contact_s: float
    reason: str

    @property
    def cycles(self):
        return max(int(self.bounds.size) - 1, 0)

    @property
    def empty(self):
        return self.cycles == 0

    @property
    def start_s(self):
        return None if self.empty else float(self.bounds[0])

    @property
    def end_s(self):
        return None if self.empty else float(self.bounds[-1])

    def as_dict(self):
        """``start_s``, ``end_s`` (None when empty), ``cycles``, ``first_wall_contact_s`` and
        ``reason``: the ``metrics_window`` of metrics.json and ``fish simulate --json``."""
        return {
            'start_s': self.start_s,
            'end_s': self.end_s,
            'cycles': self.cycles,
            'first_wall_contact_s': self.first_wall_contact_s,
            'reason': self.reason,
        }


def metrics_window(t, period, start=None, contact_s=None, default='the last half of the run'):
    """The window of whole cycles free of wall contact that the metrics are taken over.

    Without contact: the whole cycles of [start, t[-1]] (``start`` default: half-way, the
    start-up transient skipped). With a first contact at ``contact_s``: the whole cycles of
    that window that end by the contact (none if it came before the window's first whole
    cycle ended: the window is empty, and the reason says so).

    Args:
        t: (R,) times, s. period: the swimming period, s.
        start: the window's earliest start, s (default: half-way through ``t``).
        contact_s: the time of the first wall contact, s (None: no contact).
        default: what the window without contact is, for the reason.

    Returns:
        :class:`MetricsWindow`.
    """
    t = np.asarray(t, dtype=float)
    start = t[0] + 0.5 * (t[-1] - t[0]) if start is None else start
    if contact_s is None:
        bounds = whole_cycles(t, period, start)
        n = max(bounds.size - 1, 0)
        reason = (
            f'no wall contact: metrics over {bounds[0]:.1f}-{bounds[-1]:.1f} s ({n} '
            f'cycles), the whole cycles of {default}'
            if n
            else f'no whole cycle of {period:g} s in {default} ({start:.1f}-{t[-1]:.1f} s): '
            'no metrics; run longer'
        )
        return MetricsWindow(bounds, None, reason)
    contact_s = float(contact_s)
    bounds = whole_cycles(t, period, start, end=contact_s)
    n = max(bounds.size - 1, 0)
    touched = f'the fish touched a wall at {contact_s:.2f} s'
    if n:
        reason = (
            f'{touched}: metrics over {bounds[0]:.1f}-{bounds[-1]:.1f} s ({n} cycles), '
            f'the whole cycles of {default} before it'
        )
    elif contact_s < start:
        reason = (
            f'{touched}, before the metrics window of {default} starts at '
            f'{start:.1f} s: no metrics (start the fish farther from the walls, give it '
            'a bigger tank, or swim in open water: --set walls=0)'
        )
    else:
        reason = (
            f'{touched}, before a whole cycle of {period:g} s of {default} (from '
            f'{start:.1f} s) was swum: no metrics (start the fish farther from the '
            'walls, give it a bigger tank, or swim in open water: --set walls=0)'
        )
    return MetricsWindow(bounds if n else bounds[:0], contact_s, reason)


def first_contact(t, clearance, touch_m=WALL_TOUCH_M):
    """The first time the body came within ``touch_m`` of a wall, s (None: never).

    Args:
        t: (R,) times, s. clearance: (R,) or (R, n) the gap of the body (or of each of its
            parts) to the nearest wall, m (negative: into it).
    """
    clearance = np.asarray(clearance, dtype=float)
    if clearance.ndim > 1:
        clearance = clearance.min(axis=tuple(range(1, clearance.ndim)))
    hit = np.flatnonzero(clearance < touch_m)
    return float(np.asarray(t, dtype=float)[hit[0]]) if hit.size else None


def tank_clearance(points, tank_size, skin=0.0):
    """(R, ...) the gap of tank points (R, ..., 2) to the nearest wall of a tank (length,
    width) with its corner at the origin, less ``skin`` (the body's half-width), m."""
    points = np.asarray(points, dtype=float)
    length, width = tank_size
    x, y = points[..., 0], points[..., 1]
    return np.minimum(np.minimum(x, length - x), np.minimum(y, width - y)) - skin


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


def swimming_metrics(t, cm, heading, period, start=None, end=None):
    """The suite's metrics over the whole cycles of the window (default: last half).

    Args:
        t: (R,) times, s. cm: (R, 2) centre of mass (or tracked position), m.
        heading: (R,) unwrapped heading of the head, rad (CCW positive).
        period: swimming period, s.
        start, end: the window (default: half-way to the last sample; see
            :func:`metrics_window` for one free of wall contact).

    Returns:
        dict with ``mean_speed_m_s`` (path length of the CM sampled once per cycle at the
        same phase, over time), ``mean_yaw_rate_deg_s`` (heading change over time, CCW
        positive), ``turning_radius_m`` (circle through those samples; None when the heading
        changed less than :data:`STRAIGHT_HEADING_CHANGE_DEG`), ``cycles`` and
        ``window_s`` ([first, last] cycle boundary, s).

    Raises:
        FishMsgsError: the window holds no whole cycle.
    """
    bounds = whole_cycles(t, period, start, end)
    if bounds.size < 2:
        raise FishMsgsError(
            f'the analysed window holds no whole cycle of {period:g} s: run longer'
        )
    samples = interpolate(t, cm, bounds)
    head = np.interp(bounds, t, heading)
    return stretch_metrics(
        [samples], [head], bounds[-1] - bounds[0], int(bounds.size - 1), bounds[0], bounds[-1]
    )


def stretch_metrics(samples, heads, span, cycles, start, end):
    """The metrics of whole cycles sampled in one or more stretches (none across a gap).

    Args:
        samples: per stretch, the (k, 2) positions at its cycle bounds (or finer).
        heads: per stretch, the headings at the same samples, rad (unwrapped).
        span: the seconds of the whole cycles, over all stretches.
        cycles: how many whole cycles.
        start, end: the window they lie in, s.
    """
    path = sum(float(np.sum(np.linalg.norm(np.diff(s, axis=0), axis=1))) for s in samples)
    turn_deg = math.degrees(sum(float(h[-1] - h[0]) for h in heads))
    points = np.concatenate(samples)
    radius = None
    if abs(turn_deg) >= STRAIGHT_HEADING_CHANGE_DEG and points.shape[0] >= 3:
        radius = fit_circle(points)[2]
    return {
        'mean_speed_m_s': path / span,
        'mean_yaw_rate_deg_s': turn_deg / span,
        'turning_radius_m': radius,
        'cycles': int(cycles),
        'window_s': [float(start), float(end)],
    }


def angular_impulse_per_cycle(t, angular_momentum, period):
    """Angular impulse of the fluid about the CM in each whole cycle from t = 0, N m s.

    The fluid is the only external agent, so its moment about the CM is the rate of the
    angular momentum about the CM and its impulse over a cycle is the change of that
    momentum (the paper's Fig. 15; CCW positive here, the paper counts clockwise).

    Returns:
        (starts, impulses): each whole cycle's start, s, and its impulse, N m s.
    """
    bounds = whole_cycles(t, period, start=t[0])
    L = np.interp(bounds, t, angular_momentum)
    return bounds[:-1], np.diff(L)


#: Standard gravity, m/s^2 (the weight in the cost of transport).
GRAVITY = 9.80665


def tail_beat_amplitude(t, tail, cm, period, start=None, end=None):
    """Peak-to-peak lateral excursion of the tail tip, m, averaged over the whole cycles of
    the window (default: the last half).

    Per cycle, the tail tip's position relative to the centre of mass, across the cycle's
    swimming direction (the CM's displacement over the cycle; the head-to-tail axis for a
    fish that hardly moves): max - min of it.

    Args:
        t: (R,) s. tail, cm: (R, 2) m.

    Raises:
        FishMsgsError: the window holds no whole cycle, or no cycle has 3 samples.
    """
    t = np.asarray(t, float)
    tail, cm = np.asarray(tail, float), np.asarray(cm, float)
    bounds = whole_cycles(t, period, start, end)
    if bounds.size < 2:
        raise FishMsgsError(
            f'the analysed window holds no whole cycle of {period:g} s: run longer'
        )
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


def cost_of_transport(t, power, mass, speed, start, end=None):
    """Mean positive mechanical power over ``start <= t <= end`` / (m g U): dimensionless
    (None for a fish that does not move, or fewer than 2 samples in the window). ``power``
    (R,) W: the joints' sum of max(u alpha', 0); ``end`` default: the last sample."""
    t, power = np.asarray(t, float), np.asarray(power, float)
    sel = (t >= start) & (t <= (t[-1] if end is None else end) + 1e-12)
    if speed <= 1e-9 or sel.sum() < 2:
        return None
    mean_power = float(np.trapezoid(power[sel], t[sel]) / (t[sel][-1] - t[sel][0]))
    return mean_power / (mass * GRAVITY * speed)


def slip_ratio(speed, frequency, k, driven_length):
    """U / V with V = 2 pi f L / k the body wave's speed (phase phi - k x with x the position
    along the driven length L, normalised: eq. 7); None for k <= 0 (no travelling
    wave)."""
    if k <= 0:
        return None
    return float(speed / (2 * math.pi * frequency * driven_length / k))
