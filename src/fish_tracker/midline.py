"""The measured body midline against the commanded one (the paper's Fig. 18), no ROS.

The commanded midline is the chain of the robot's links driven by the recorded joint
targets; the measured one is the same chain driven by the measured joint angles (the
tracker's body markers, or a sim's or servo board's read-back). Both are normalised like the
paper's Fig. 18: x from joint_1 (the head's back) towards the tail, y to the fish's right
(the curve frame of eq. 7), both divided by the length behind the head, so the links span a
unit line and the head is along +x's opposite (fixed at theta = 0).

Per joint, the measured angle is compared with the commanded one at the gait's frequency f:
a least-squares fit of c0 + a cos(2 pi f t) + b sin(2 pi f t) over whole cycles gives each
signal's amplitude and phase; the amplitude ratio is measured over commanded, the lag the
phase difference over 2 pi f (positive: measured behind), taken within half a period. A
servo's bandwidth shows as a lag and a ratio below 1. The RMS error is of the angles
themselves, the commanded one interpolated linearly at the measured stamps.

Without recorded commands (a video through `fish track`, whose time origin is unknown), the
command is the gait's steady cycle and its phase is fitted (:func:`fit_time_offset`): the
time offset that minimises the squared error over every joint. The lags are then behind that
fitted phase: their common part went into the offset, and what is left says how the lag
changes from joint to joint.
"""

import numpy as np

from fish_tracker.errors import TrackerError

TWO_PI = 2.0 * np.pi
#: A commanded joint whose fundamental is smaller than this (rad) is not driven (held at 0,
#: or an undriven joint of a carangiform gait): no lag or ratio is reported for it.
UNDRIVEN_RAD = 1e-6


class MidlineError(TrackerError):
    """Data that cannot be compared (the message says what is missing)."""


def chain_points(angles, lengths):
    """Joint points of a chain with the head along +x of the curve frame, normalised.

    Args:
        angles: (S, n) joint angles, head to tail, rad (a positive angle swings the link
            behind to the fish's right, +y here).
        lengths: (n,) full lengths of the links behind the head, m.

    Returns:
        (S, n + 1, 2): p_0 = (0, 0) at joint_1, then each link's end, in units of the
        length behind the head (sum of ``lengths``), x towards the tail.
    """
    angles = np.atleast_2d(np.asarray(angles, dtype=float))
    lengths = np.asarray(lengths, dtype=float)
    unit = lengths / lengths.sum()
    theta = np.cumsum(angles, axis=1)
    steps = np.stack([unit * np.cos(theta), unit * np.sin(theta)], axis=-1)
    start = np.zeros((angles.shape[0], 1, 2))
    return np.concatenate([start, np.cumsum(steps, axis=1)], axis=1)


def fundamental(t, values, frequency):
    """(amplitude, phase, mean) of the best fit mean + A cos(2 pi f t - phase), NaNs dropped.

    Returns NaNs when fewer than 4 finite samples are there.
    """
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    ok = np.isfinite(values) & np.isfinite(t)
    if ok.sum() < 4:
        return np.nan, np.nan, np.nan
    w = TWO_PI * frequency * t[ok]
    design = np.column_stack([np.ones(w.size), np.cos(w), np.sin(w)])
    (mean, a, b), *_ = np.linalg.lstsq(design, values[ok], rcond=None)
    return float(np.hypot(a, b)), float(np.arctan2(b, a)), float(mean)


def lag_and_ratio(t_cmd, cmd, t_meas, meas, frequency):
    """(lag s, amplitude ratio) of ``meas`` against ``cmd`` at ``frequency`` (Hz).

    The lag is within (-T/2, T/2]; positive: the measured signal is behind. Both are NaN
    for a command with no fundamental (below ``UNDRIVEN_RAD``) or too few samples.
    """
    a_c, p_c, _ = fundamental(t_cmd, cmd, frequency)
    a_m, p_m, _ = fundamental(t_meas, meas, frequency)
    if not (np.isfinite(a_c) and np.isfinite(a_m)) or a_c < UNDRIVEN_RAD:
        return np.nan, np.nan
    dphi = np.mod(p_m - p_c + np.pi, TWO_PI) - np.pi
    if dphi == -np.pi:
        dphi = np.pi
    return float(dphi / (TWO_PI * frequency)), float(a_m / a_c)


def interpolate(t_src, values, t):
    """Each column of ``values`` (T, n) at times ``t``, linearly; NaN outside the span."""
    values = np.asarray(values, dtype=float)
    out = np.empty((np.size(t), values.shape[1]))
    for j in range(values.shape[1]):
        ok = np.isfinite(values[:, j])
        if ok.sum() < 2:
            out[:, j] = np.nan
            continue
        out[:, j] = np.interp(t, t_src[ok], values[ok, j], left=np.nan, right=np.nan)
    return out


def analysis_window(start, end, period, cycles):
    """The last ``cycles`` whole periods of [start, end] (fewer when it is shorter), or None
    when not one whole period fits."""
    whole = int(np.floor((end - start) / period + 1e-9))
    if whole < 1:
        return None
    n = min(whole, int(cycles))
    return end - n * period, end


def compare_motion(t_cmd, cmd, t_meas, meas, lengths, period, window, phases=8, joint_names=None):
    """One motion of a run: per joint lag, amplitude ratio and RMS error over ``window``, and
    the commanded and measured midlines at ``phases`` phases of its last cycle.

    Args:
        t_cmd: (T,) the joint targets' stamps, s.
        cmd: (T, n) commanded joint angles, rad.
        t_meas: (R,) the measured angles' stamps, s.
        meas: (R, n) measured joint angles (NaN: not seen), rad.
        lengths: (n,) the links behind the head, m.
        period: the gait's period T, s.
        window: (t0, t1), a whole number of periods.
        phases: U, midlines at t1 - T + T j / U, j = 0 .. U - 1.

    Returns:
        dict (JSON-ready: NaN written as None by the caller).
    """
    t0, t1 = window
    f = 1.0 / period
    n = cmd.shape[1]
    names = joint_names or [f'joint_{i + 1}' for i in range(n)]
    in_c = (t_cmd >= t0) & (t_cmd <= t1)
    in_m = (t_meas >= t0) & (t_meas <= t1)
    if in_c.sum() < 4 or in_m.sum() < 4:
        raise MidlineError(f'fewer than 4 commanded or measured samples in {t0:.2f}-{t1:.2f} s')
    cmd_at_meas = interpolate(t_cmd, cmd, t_meas[in_m])
    joints = []
    for j in range(n):
        lag, ratio = lag_and_ratio(t_cmd[in_c], cmd[in_c, j], t_meas[in_m], meas[in_m, j], f)
        a_c = fundamental(t_cmd[in_c], cmd[in_c, j], f)[0]
        a_m = fundamental(t_meas[in_m], meas[in_m, j], f)[0]
        err = meas[in_m, j] - cmd_at_meas[:, j]
        err = err[np.isfinite(err)]
        joints.append(
            {
                'joint': names[j],
                'lag_s': lag,
                'amplitude_ratio': ratio,
                'commanded_amplitude_rad': a_c,
                'measured_amplitude_rad': a_m,
                'rms_error_rad': float(np.sqrt(np.mean(err**2))) if err.size else np.nan,
                'measured_samples': int(err.size),
            }
        )
    t_ph = t1 - period + period * np.arange(phases) / phases
    c_pts = chain_points(interpolate(t_cmd, cmd, t_ph), lengths)
    m_pts = chain_points(interpolate(t_meas, meas, t_ph), lengths)
    dist = np.linalg.norm(m_pts - c_pts, axis=-1)[:, 1:]  # p_0 is the same point
    return {
        'window_s': [float(t0), float(t1)],
        'period_s': float(period),
        'cycles': int(round((t1 - t0) / period)),
        'joints': joints,
        'phases': [
            {
                'phase': j / phases,
                't': float(t_ph[j]),
                'commanded': c_pts[j].tolist(),
                'measured': m_pts[j].tolist(),
                'rms_distance': float(np.sqrt(np.nanmean(dist[j] ** 2)))
                if np.isfinite(dist[j]).any()
                else np.nan,
            }
            for j in range(phases)
        ],
        'midline_rms_distance': float(np.sqrt(np.nanmean(dist**2)))
        if np.isfinite(dist).any()
        else np.nan,
    }


def periodic_samples(table, period, s):
    """A periodic signal sampled evenly over one period, at times ``s``, linearly.

    Args:
        table: (K, n): the signal at T k / K, k = 0 .. K - 1 (its value at T is row 0's).
        period: T, s.
        s: (R,) times, s (any: taken modulo T).

    Returns:
        (R, n).
    """
    table = np.asarray(table, dtype=float)
    K = table.shape[0]
    u = np.mod(np.asarray(s, dtype=float) / period, 1.0) * K
    i = np.floor(u).astype(int) % K
    w = (u - np.floor(u))[..., None]
    return (1.0 - w) * table[i] + w * table[(i + 1) % K]


def fit_time_offset(t, measured, period, command, grid=200):
    """The time offset that lays a periodic command best onto measured joint angles.

    When the commanded angles were not recorded with the measured ones (a video tracked by
    `fish track`, whose time origin is unknown), they are a periodic command c(s) of known
    shape but unknown phase: the measured angle at time t is compared with c(t + tau). tau is
    the one minimising the squared error summed over every joint and sample, first on a grid
    of ``grid`` offsets over one period, then refined by scipy's bounded scalar minimisation
    within a grid step each side of the best.

    Args:
        t: (R,) measured times, s.
        measured: (R, n) measured angles, rad (NaN: not seen, left out).
        period: T, s.
        command: (K, n) the command over one period, at T k / K (:func:`periodic_samples`).
        grid: offsets tried over one period before refining.

    Returns:
        (tau in [0, T) s, RMS error at tau in rad).

    Raises:
        MidlineError: fewer than 4 measured angles.
    """
    from scipy.optimize import minimize_scalar

    t = np.asarray(t, dtype=float)
    measured = np.asarray(measured, dtype=float)
    ok = np.isfinite(measured) & np.isfinite(t)[:, None]
    if ok.sum() < 4:
        raise MidlineError(
            f'{int(ok.sum())} measured joint angles: at least 4 are needed to '
            'fit the phase of the command'
        )
    rows, cols = np.nonzero(ok)
    values = measured[rows, cols]

    def cost(tau):
        got = periodic_samples(command, period, t[rows] + tau)[np.arange(rows.size), cols]
        return float(np.mean((values - got) ** 2))

    taus = period * np.arange(grid) / grid
    costs = [cost(tau) for tau in taus]
    best = taus[int(np.argmin(costs))]
    step = period / grid
    res = minimize_scalar(
        cost, bounds=(best - step, best + step), method='bounded', options={'xatol': 1e-6 * period}
    )
    tau = float(res.x) if res.fun <= min(costs) else float(best)
    rms = float(np.sqrt(cost(tau)))
    tau = float(np.mod(tau, period))
    return (0.0 if tau >= period else tau), rms


def motion_segments(gait_times, gaits, t_start, t_end):
    """[(start, end, gait mapping)] of each gait in force within [t_start, t_end]."""
    out = []
    for i, (t, gait) in enumerate(zip(gait_times, gaits, strict=True)):
        start = max(t, t_start)
        end = gait_times[i + 1] if i + 1 < len(gait_times) else t_end
        end = min(end, t_end)
        if end > start:
            out.append((start, end, gait))
    return out
