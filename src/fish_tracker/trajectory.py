"""Trajectory metrics of a tracked (or simulated) head: per cycle and overall.

A track is times t (s), positions x, y (m, ``tank``) and headings yaw (rad, CCW); rows
where the markers were lost are left out before analysis. Per swimming cycle (of
``period`` s, counted from t = 0 so every boundary is at the same gait phase): the linear
speed (distance between the positions at the cycle's two boundaries over the period, the
paper's way of removing the head's side-to-side wobble), the yaw rate (heading change over
the period) and the turning radius (the circle through the two boundary positions whose
heading turns by the cycle's heading change: chord / (2 sin(|turn| / 2)); None when the
heading changed by less than 5 degrees in the cycle). Overall: design.md's metrics
(fish_msgs_py.metrics) over every whole cycle of the track.

A gap in the track longer than one period (the fish out of the camera's view, the camera
gone) splits it: cycles are counted within each tracked stretch only, never across a gap
(bridging 173 s of nothing gave hundreds of "cycles" of a few mm/s), and the result reports
the gaps and the coverage (tracked time over the run's span).
"""

import csv
import math

import numpy as np

from fish_msgs_py.metrics import (
    STRAIGHT_HEADING_CHANGE_DEG,
    fit_circle,
    swimming_metrics,
    whole_cycles,
)
from fish_msgs_py.tables import write_csv
from fish_tracker.errors import TrackerError

CSV_COLUMNS = ('t', 'found', 'x', 'y', 'yaw', 'vx', 'vy', 'yaw_rate', 'confidence')


def write_track_csv(path, rows, joint_names=()):
    """Write track rows (dicts or :class:`~fish_tracker.tracker.TrackResult`) to CSV.

    Args:
        joint_names: with body markers, the robot's joints (head to tail): one column each
            after :data:`CSV_COLUMNS`, the measured angle in rad (the contract's sign), NaN
            where not measured (a row's ``joint_angles`` None, or NaN in it). Empty: the
            head's columns only.
    """
    joint_names = tuple(joint_names)
    clash = sorted(set(joint_names) & set(CSV_COLUMNS))
    if clash:
        raise TrackerError(f'joint names {clash} clash with the track columns {CSV_COLUMNS}')

    def cells(r):
        get = r.get if isinstance(r, dict) else (lambda k: getattr(
            r, 'stamp' if k == 't' else k))
        out = [f'{float(get("t")):.6f}', int(bool(get('found')))] + [
            f'{float(get(k)):.6f}' for k in CSV_COLUMNS[2:]]
        if joint_names:
            angles = get('joint_angles')
            angles = np.full(len(joint_names), np.nan) if angles is None else angles
            out += [f'{float(a):.6f}' for a in angles]
        return out

    write_csv(path, CSV_COLUMNS + joint_names, (cells(r) for r in rows), lineterminator='\r\n')


def read_track_csv(path):
    """A track CSV (``fish track`` output, or any CSV with t, x, y, yaw) -> dict of arrays.

    A ``found`` column, when present, drops the rows where it is 0.
    """
    return _read_csv(path, ('t', 'x', 'y', 'yaw'), 'a track CSV needs columns t, x, y, yaw')


def read_joint_columns(path, joint_names):
    """The measured joint angles of a ``fish track`` CSV with body markers: (t, angles), t
    (R,) s and angles (R, n) rad in the order ``joint_names``, NaN where not measured; rows
    where the head was lost (``found`` 0) are left out.

    Raises:
        TrackerError: the CSV lacks a joint's column (it was tracked without body markers, or
            for another robot), with what to do.
    """
    data = _read_csv(path, ('t', *joint_names), None)
    t = data['t']
    order = np.argsort(t, kind='stable')
    angles = np.column_stack([data[n] for n in joint_names]) if joint_names else np.empty(
        (t.size, 0))
    return t[order], angles[order]


def _read_csv(path, columns, need):
    """{column: float array} of ``columns`` over the rows whose ``found`` is not 0."""
    try:
        with open(path, newline='', encoding='utf-8') as f:
            reader = csv.DictReader(f)
            have = tuple(reader.fieldnames or ())
            missing = [c for c in columns if c not in have]
            if missing and need is not None:
                raise TrackerError(f'{path}: {need}; missing {sorted(missing)} (it has '
                                   f'{list(have)})')
            if missing:
                joints = [c for c in columns if c != 't']
                raise TrackerError(
                    f'{path} has no measured joint angle columns {missing} (its columns: '
                    f'{", ".join(have)}): track with body markers: fish track --body-markers N '
                    f"SOURCE --output {path} (N the robot file's count, 6 on the prototype), "
                    f'and give --robot the robot of the run (joints {", ".join(joints)})')
            rows = list(reader)
    except OSError as exc:
        raise TrackerError(f'{path}: {exc.strerror}') from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise TrackerError(f'{path} is not a text CSV ({exc})') from None
    try:
        keep = [r for r in rows if r.get('found', '1') not in ('0', 'False', 'false')]
        return {k: np.array([float(r[k]) for r in keep], dtype=float) for k in columns}
    except (TypeError, ValueError) as exc:
        raise TrackerError(f'{path}: a value is not a number ({exc})') from None


def clean_track(t, x, y, yaw):
    """Finite rows in time order, with the heading unwrapped."""
    t, x, y, yaw = (np.asarray(a, dtype=float) for a in (t, x, y, yaw))
    ok = np.isfinite(t) & np.isfinite(x) & np.isfinite(y) & np.isfinite(yaw)
    order = np.argsort(t[ok], kind='stable')
    t, x, y, yaw = (a[ok][order] for a in (t, x, y, yaw))
    return t, x, y, np.unwrap(yaw)


def analyze(t, x, y, yaw, period):
    """Per-cycle and overall swimming metrics of a track, split at its gaps.

    Returns:
        dict: ``overall`` (design.md's metrics over every whole cycle), ``cycles`` (list of
        dicts: ``t0``, ``t1``, ``speed_m_s``, ``yaw_rate_deg_s``, ``turning_radius_m``),
        ``period_s``, ``samples``, ``tracked_s`` (time within the tracked stretches),
        ``span_s`` (first to last sample), ``coverage`` (tracked_s / span_s) and ``gaps``
        (list of ``[t0, t1]`` longer than a period, which no cycle crosses).
    """
    if not (period > 0 and math.isfinite(period)):
        raise TrackerError(f'the swimming period must be > 0 s, received {period}')
    t, x, y, yaw = clean_track(t, x, y, yaw)
    if t.size < 2:
        raise TrackerError(f'a track needs at least 2 tracked samples, received {t.size}')
    breaks = np.flatnonzero(np.diff(t) > period) + 1
    stretches = np.split(np.arange(t.size), breaks)
    gaps = [[float(t[i - 1]), float(t[i])] for i in breaks]
    cycles, samples, heads, pieces = [], [], [], []
    for idx in stretches:
        ts = t[idx]
        if ts.size < 2:
            continue
        bounds = whole_cycles(ts, period, start=ts[0])
        if bounds.size < 2:
            continue
        px, py = np.interp(bounds, ts, x[idx]), np.interp(bounds, ts, y[idx])
        head = np.interp(bounds, ts, yaw[idx])
        pieces.append(idx)
        samples.append(np.column_stack([px, py]))
        heads.append(head)
        for k in range(bounds.size - 1):
            speed = math.hypot(px[k + 1] - px[k], py[k + 1] - py[k]) / period
            turn = head[k + 1] - head[k]
            radius = (speed * period / (2 * abs(math.sin(turn / 2)))
                      if abs(math.degrees(turn)) >= STRAIGHT_HEADING_CHANGE_DEG else None)
            cycles.append({'t0': float(bounds[k]), 't1': float(bounds[k + 1]),
                           'speed_m_s': speed, 'yaw_rate_deg_s': math.degrees(turn) / period,
                           'turning_radius_m': radius})
    if not cycles:
        raise TrackerError(f'the track ({t[0]:.2f}-{t[-1]:.2f} s'
                           + (f', {len(gaps)} gaps longer than a period' if gaps else '')
                           + f') holds no whole cycle of {period:g} s: give a longer run or '
                           '--period')
    if len(pieces) == 1:
        idx = pieces[0]
        overall = swimming_metrics(t[idx], np.column_stack([x[idx], y[idx]]), yaw[idx],
                                   period, start=t[idx][0])
    else:
        overall = _overall(cycles, samples, heads, period)
    tracked = float(sum(t[idx][-1] - t[idx][0] for idx in stretches))
    span = float(t[-1] - t[0])
    return {'overall': overall, 'cycles': cycles, 'period_s': float(period),
            'samples': int(t.size), 'tracked_s': tracked, 'span_s': span,
            'coverage': tracked / span if span > 0 else 1.0, 'gaps': gaps}


def _overall(cycles, samples, heads, period):
    """design.md's metrics over the whole cycles of several stretches (none across a gap)."""
    path = sum(float(np.sum(np.linalg.norm(np.diff(s, axis=0), axis=1))) for s in samples)
    turn_deg = math.degrees(sum(float(h[-1] - h[0]) for h in heads))
    span = len(cycles) * period
    points = np.concatenate(samples)
    radius = None
    if abs(turn_deg) >= STRAIGHT_HEADING_CHANGE_DEG and points.shape[0] >= 3:
        radius = fit_circle(points)[2]
    return {'mean_speed_m_s': path / span, 'mean_yaw_rate_deg_s': turn_deg / span,
            'turning_radius_m': radius, 'cycles': len(cycles),
            'window_s': [cycles[0]['t0'], cycles[-1]['t1']]}


def smoothed_rates(t, x, y, yaw, window_s=0.2):
    """Speed (m/s) and yaw rate (deg/s) over time, by differences over ``window_s``."""
    t, x, y, yaw = clean_track(t, x, y, yaw)
    if t.size < 3:
        return t, np.full(t.size, np.nan), np.full(t.size, np.nan)
    half = window_s / 2
    t0 = np.clip(t - half, t[0], t[-1])
    t1 = np.clip(t + half, t[0], t[-1])
    span = np.where(t1 - t0 > 0, t1 - t0, np.nan)
    dx = np.interp(t1, t, x) - np.interp(t0, t, x)
    dy = np.interp(t1, t, y) - np.interp(t0, t, y)
    dyaw = np.interp(t1, t, yaw) - np.interp(t0, t, yaw)
    return t, np.hypot(dx, dy) / span, np.degrees(dyaw) / span
