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
"""

import csv
import math

import numpy as np

from fish_msgs_py.metrics import STRAIGHT_HEADING_CHANGE_DEG, swimming_metrics, whole_cycles
from fish_tracker.errors import TrackerError

CSV_COLUMNS = ('t', 'found', 'x', 'y', 'yaw', 'vx', 'vy', 'yaw_rate', 'confidence')


def write_track_csv(path, rows):
    """Write track rows (dicts or :class:`~fish_tracker.tracker.TrackResult`) to CSV."""
    with open(path, 'w', newline='', encoding='utf-8') as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for r in rows:
            get = r.get if isinstance(r, dict) else (lambda k, r=r: getattr(
                r, 'stamp' if k == 't' else k))
            w.writerow([f'{float(get("t")):.6f}', int(bool(get('found')))] + [
                f'{float(get(k)):.6f}' for k in CSV_COLUMNS[2:]])


def read_track_csv(path):
    """A track CSV (``fish track`` output, or any CSV with t, x, y, yaw) -> dict of arrays.

    A ``found`` column, when present, drops the rows where it is 0.
    """
    try:
        with open(path, newline='', encoding='utf-8') as f:
            reader = csv.DictReader(f)
            missing = {'t', 'x', 'y', 'yaw'} - set(reader.fieldnames or ())
            if missing:
                raise TrackerError(
                    f'{path}: a track CSV needs columns t, x, y, yaw; missing '
                    f'{sorted(missing)} (it has {reader.fieldnames})')
            rows = list(reader)
    except OSError as exc:
        raise TrackerError(f'{path}: {exc.strerror}') from None
    try:
        keep = [r for r in rows if r.get('found', '1') not in ('0', 'False', 'false')]
        data = {k: np.array([float(r[k]) for r in keep]) for k in ('t', 'x', 'y', 'yaw')}
    except (TypeError, ValueError) as exc:
        raise TrackerError(f'{path}: a value is not a number ({exc})') from None
    return data


def clean_track(t, x, y, yaw):
    """Finite rows in time order, with the heading unwrapped."""
    t, x, y, yaw = (np.asarray(a, dtype=float) for a in (t, x, y, yaw))
    ok = np.isfinite(t) & np.isfinite(x) & np.isfinite(y) & np.isfinite(yaw)
    order = np.argsort(t[ok], kind='stable')
    t, x, y, yaw = (a[ok][order] for a in (t, x, y, yaw))
    return t, x, y, np.unwrap(yaw)


def analyze(t, x, y, yaw, period):
    """Per-cycle and overall swimming metrics of a track.

    Returns:
        dict: ``overall`` (design.md's metrics over every whole cycle), ``cycles`` (list of
        dicts: ``t0``, ``t1``, ``speed_m_s``, ``yaw_rate_deg_s``, ``turning_radius_m``),
        ``period_s``, ``samples``, ``tracked_s``.
    """
    if not (period > 0 and math.isfinite(period)):
        raise TrackerError(f'the swimming period must be > 0 s, received {period}')
    t, x, y, yaw = clean_track(t, x, y, yaw)
    if t.size < 2:
        raise TrackerError(f'a track needs at least 2 tracked samples, received {t.size}')
    bounds = whole_cycles(t, period, start=t[0])
    if bounds.size < 2:
        raise TrackerError(f'the track ({t[0]:.2f}-{t[-1]:.2f} s) holds no whole cycle of '
                           f'{period:g} s: give a longer run or --period')
    px, py = np.interp(bounds, t, x), np.interp(bounds, t, y)
    head = np.interp(bounds, t, yaw)
    cycles = []
    for k in range(bounds.size - 1):
        speed = math.hypot(px[k + 1] - px[k], py[k + 1] - py[k]) / period
        turn = head[k + 1] - head[k]
        rate = math.degrees(turn) / period
        radius = (speed * period / (2 * abs(math.sin(turn / 2)))
                  if abs(math.degrees(turn)) >= STRAIGHT_HEADING_CHANGE_DEG else None)
        cycles.append({'t0': float(bounds[k]), 't1': float(bounds[k + 1]),
                       'speed_m_s': speed, 'yaw_rate_deg_s': rate,
                       'turning_radius_m': radius})
    overall = swimming_metrics(t, np.column_stack([x, y]), yaw, period, start=t[0])
    return {'overall': overall, 'cycles': cycles, 'period_s': float(period),
            'samples': int(t.size), 'tracked_s': float(t[-1] - t[0])}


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
