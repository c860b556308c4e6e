"""Trajectory metrics of a tracked (or simulated) head: per cycle and overall.

A track is times t (s), positions x, y (m, ``tank``) and headings yaw (rad, CCW); rows
where the markers were lost are left out before analysis. Per swimming cycle (of
``period`` s, counted from t = 0 so every boundary is at the same gait phase): the linear
speed (distance between the positions at the cycle's two boundaries over the period, the
paper's way of removing the head's side-to-side wobble), the yaw rate (heading change over
the period) and the turning radius (the circle through the two boundary positions whose
heading turns by the cycle's heading change: chord / (2 sin(|turn| / 2)); None when the
heading changed by less than 5 degrees in the cycle). Overall: the suite's metrics
(fish_msgs_py.metrics) over every whole cycle of the track.

A gap in the track longer than one period (the fish out of the camera's view, the camera
gone) splits it: cycles are counted within each tracked stretch only, never across a gap
(bridging 173 s of nothing gave hundreds of "cycles" of a few mm/s), and the result reports
the gaps and the coverage (tracked time over the run's span).

A tracked fish that touched a wall of its tank (:func:`wall_contact`: the robot file's body
laid from the head pose, by the measured joint angles where the track has them, else
straight, within 1 mm of a wall of the robot's tank) is measured over the whole cycles
before its first contact only (``metrics_window`` says which and why; none: the metrics are
None and the reason says so).

For biologists (:func:`biology_metrics`, the sim's definitions in fish_msgs_py.metrics): the
tail-beat amplitude from the tail tip and the centre of mass of the robot's chain laid from
the head pose by the measured joint angles (:func:`tail_and_cm`; a ``fish track
--body-markers`` CSV's joint columns or a bag's ``/fish/measured_joint_states``), the
Strouhal number and the slip ratio from the gait's frequency and wave number. What the data
do not hold is reported absent with the reason; the cost of transport is the sim's only.
"""

import csv
import math

import numpy as np

from fish_msgs_py.errors import FishMsgsError
from fish_msgs_py.metrics import (
    STRAIGHT_HEADING_CHANGE_DEG,
    MetricsWindow,
    first_contact,
    slip_ratio,
    stretch_metrics,
    strouhal,
    swimming_metrics,
    tail_beat_amplitude,
    tank_clearance,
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
        get = r.get if isinstance(r, dict) else (lambda k: getattr(r, 'stamp' if k == 't' else k))
        out = [f'{float(get("t")):.6f}', int(bool(get('found')))] + [
            f'{float(get(k)):.6f}' for k in CSV_COLUMNS[2:]
        ]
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
    angles = (
        np.column_stack([data[n] for n in joint_names]) if joint_names else np.empty((t.size, 0))
    )
    return t[order], angles[order]


def read_body_columns(path, joint_names):
    """The measured joint angles (R, n) of a track CSV, row for row as
    :func:`read_track_csv` reads it (file order, the rows with ``found`` 0 left out), or None
    when the CSV lacks a joint's column (tracked without body markers)."""
    try:
        with open(path, newline='', encoding='utf-8') as f:
            have = next(csv.reader(f), [])
    except (OSError, UnicodeDecodeError, csv.Error):
        have = []
    if not joint_names or any(n not in have for n in joint_names):
        return None
    data = _read_csv(path, tuple(joint_names), None)
    return np.column_stack([data[n] for n in joint_names])


def _read_csv(path, columns, need):
    """{column: float array} of ``columns`` over the rows whose ``found`` is not 0."""
    try:
        with open(path, newline='', encoding='utf-8') as f:
            reader = csv.DictReader(f)
            have = tuple(reader.fieldnames or ())
            missing = [c for c in columns if c not in have]
            if missing and need is not None:
                raise TrackerError(
                    f'{path}: {need}; missing {sorted(missing)} (it has {list(have)})'
                )
            if missing:
                joints = [c for c in columns if c != 't']
                raise TrackerError(
                    f'{path} has no measured joint angle columns {missing} (its columns: '
                    f'{", ".join(have)}): track with body markers: fish track --body-markers N '
                    f"SOURCE --output {path} (N the robot file's count, 6 on the prototype), "
                    f'and give --robot the robot of the run (joints {", ".join(joints)})'
                )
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


def body_outline(robot, x, y, yaw, angles=None):
    """(R, n_links + 1, 2) the body's midline points in ``tank``: the head's front end, then
    every joint and the tail tip (``robot.chain_points``), laid from the head pose (x, y, yaw
    (R,) m, rad) by the joint angles (R, n_joints) rad; straight where an angle is not
    measured (None: straight throughout)."""
    x, y, yaw = (np.asarray(a, dtype=float) for a in (x, y, yaw))
    angles = (
        np.zeros((x.size, robot.n_joints))
        if angles is None
        else np.nan_to_num(np.asarray(angles, dtype=float).reshape(x.size, -1))
    )
    half = 0.5 * robot.head_length_m
    out = np.empty((x.size, robot.n_links + 1, 2))
    out[:, 0, 0], out[:, 0, 1] = x + half * np.cos(yaw), y + half * np.sin(yaw)
    theta = yaw + math.pi  # the head link, pointing backwards
    px, py = x + half * np.cos(theta), y + half * np.sin(theta)
    out[:, 1, 0], out[:, 1, 1] = px, py
    for j, length in enumerate(robot.driven_link_lengths_m):
        theta = theta + angles[:, j]
        px, py = px + length * np.cos(theta), py + length * np.sin(theta)
        out[:, j + 2, 0], out[:, j + 2, 1] = px, py
    return out


#: How far outside its tank a tracked head may be (tracking noise), m; further: the track is
#: in another frame (another rig, a centred origin), which is refused, not taken for a contact.
OUTSIDE_TANK_M = 0.05


def wall_contact(robot, t, x, y, yaw, angles=None):
    """When the tracked fish first touched a wall of ``robot``'s tank, s (None: never).

    The body (:func:`body_outline`) with each midline point's skin, the half-width of its
    link (``width_m``), touches when it comes within
    :data:`~fish_msgs_py.metrics.WALL_TOUCH_M` of a wall; samples with a NaN pose are
    passed over.

    Raises:
        TrackerError: a head more than :data:`OUTSIDE_TANK_M` outside the tank: the track
            is in another frame than the robot file's tank (not a contact).
    """
    t, x, y, yaw = (np.asarray(a, dtype=float) for a in (t, x, y, yaw))
    ok = np.isfinite(t) & np.isfinite(x) & np.isfinite(y) & np.isfinite(yaw)
    if not ok.any():
        return None
    length, width = robot.tank.size
    outside = ok & (
        (x < -OUTSIDE_TANK_M)
        | (x > length + OUTSIDE_TANK_M)
        | (y < -OUTSIDE_TANK_M)
        | (y > width + OUTSIDE_TANK_M)
    )
    if outside.any():  # not a contact: the track is not in this tank's frame
        k = int(np.flatnonzero(outside)[0])
        raise TrackerError(
            f'the track is not in the tank of the robot file ({length:g} x {width:g} m, '
            f'origin at a corner): its head is at ({x[k]:.3f}, {y[k]:.3f}) m at t = '
            f'{t[k]:.2f} s, outside it; give the robot file of your rig (--robot FILE), or '
            'a track in its tank frame'
        )
    points = body_outline(
        robot, x[ok], y[ok], yaw[ok], None if angles is None else np.asarray(angles, float)[ok]
    )
    widths = np.asarray(robot.width_m, dtype=float)
    skin = np.concatenate([[widths[0]], widths])  # the front end, then each link's rear end
    gap = tank_clearance(points, robot.tank.size, skin)
    order = np.argsort(t[ok], kind='stable')
    return first_contact(t[ok][order], gap[order])


def analyze(t, x, y, yaw, period, contact_s=None):
    """Per-cycle and overall swimming metrics of a track, split at its gaps.

    Args:
        contact_s: when the fish first touched a wall (:func:`wall_contact`), s: only the
            whole cycles that end by then are measured (None: no contact, every cycle).

    Returns:
        dict: ``overall`` (the suite's metrics over every whole cycle), ``cycles`` (list of
        dicts: ``t0``, ``t1``, ``speed_m_s``, ``yaw_rate_deg_s``, ``turning_radius_m``),
        ``period_s``, ``samples``, ``tracked_s`` (time within the tracked stretches),
        ``span_s`` (first to last sample), ``coverage`` (tracked_s / span_s) and ``gaps``
        (list of ``[t0, t1]`` longer than a period, which no cycle crosses), and
        ``metrics_window`` (start_s, end_s, cycles, first_wall_contact_s, reason). With a
        contact before the first whole cycle ended, ``overall``'s metrics are None and the
        reason says why.
    """
    if not (period > 0 and math.isfinite(period)):
        raise TrackerError(f'the swimming period must be > 0 s, received {period}')
    t, x, y, yaw = clean_track(t, x, y, yaw)
    if t.size < 2:
        raise TrackerError(f'a track needs at least 2 tracked samples, received {t.size}')
    every = _measure(t, x, y, yaw, period, contact_s)
    span = float(t[-1] - t[0])
    breaks = np.flatnonzero(np.diff(t) > period) + 1
    gaps = [[float(t[i - 1]), float(t[i])] for i in breaks]
    tracked = float(sum(t[idx][-1] - t[idx][0] for idx in np.split(np.arange(t.size), breaks)))
    return {
        **every,
        'period_s': float(period),
        'samples': int(t.size),
        'tracked_s': tracked,
        'span_s': span,
        'coverage': tracked / span if span > 0 else 1.0,
        'gaps': gaps,
    }


def _measure(t, x, y, yaw, period, contact_s):
    """``overall``, ``cycles`` and ``metrics_window`` of a clean track: every whole cycle,
    or those that end by the first wall contact at ``contact_s``."""
    default = 'the track'
    if contact_s is not None:
        keep = t <= contact_s + 1e-9
        cut = [a[keep] for a in (t, x, y, yaw)]
        try:
            got = _cycles(*cut, period) if keep.sum() >= 2 else None
        except TrackerError:
            got = None
        touched = f'the fish touched a wall at {contact_s:.2f} s'
        if got is None:
            reason = (
                f'{touched}, before a whole cycle of {period:g} s of {default} was '
                'swum: no metrics (the rest of the run is not a free swim)'
            )
            overall = {
                'mean_speed_m_s': None,
                'mean_yaw_rate_deg_s': None,
                'turning_radius_m': None,
                'cycles': 0,
                'window_s': None,
            }
            window = MetricsWindow(np.zeros(0), float(contact_s), reason)
            return {'overall': overall, 'cycles': [], 'metrics_window': window.as_dict()}
        overall, cycles = got
        reason = (
            f'{touched}: metrics over {cycles[0]["t0"]:.1f}-{cycles[-1]["t1"]:.1f} s '
            f'({len(cycles)} cycles), the whole cycles of {default} before it'
        )
    else:
        overall, cycles = _cycles(t, x, y, yaw, period)
        reason = (
            f'no wall contact: metrics over {cycles[0]["t0"]:.1f}-'
            f'{cycles[-1]["t1"]:.1f} s ({len(cycles)} cycles), every whole cycle of '
            f'{default}'
        )
    window = {
        'start_s': cycles[0]['t0'],
        'end_s': cycles[-1]['t1'],
        'cycles': len(cycles),
        'first_wall_contact_s': None if contact_s is None else float(contact_s),
        'reason': reason,
    }
    return {'overall': overall, 'cycles': cycles, 'metrics_window': window}


def _cycles(t, x, y, yaw, period):
    """(overall, cycles) of a clean track; TrackerError without a whole cycle."""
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
            radius = (
                speed * period / (2 * abs(math.sin(turn / 2)))
                if abs(math.degrees(turn)) >= STRAIGHT_HEADING_CHANGE_DEG
                else None
            )
            cycles.append(
                {
                    't0': float(bounds[k]),
                    't1': float(bounds[k + 1]),
                    'speed_m_s': speed,
                    'yaw_rate_deg_s': math.degrees(turn) / period,
                    'turning_radius_m': radius,
                }
            )
    if not cycles:
        raise TrackerError(
            f'the track ({t[0]:.2f}-{t[-1]:.2f} s'
            + (f', {len(gaps)} gaps longer than a period' if gaps else '')
            + f') holds no whole cycle of {period:g} s: give a longer run or '
            '--period'
        )
    if len(pieces) == 1:
        idx = pieces[0]
        overall = swimming_metrics(
            t[idx], np.column_stack([x[idx], y[idx]]), yaw[idx], period, start=t[idx][0]
        )
    else:
        overall = _overall(cycles, samples, heads, period)
    return overall, cycles


def _overall(cycles, samples, heads, period):
    """The suite's metrics over the whole cycles of several stretches (none across a gap)."""
    return stretch_metrics(
        samples, heads, len(cycles) * period, len(cycles), cycles[0]['t0'], cycles[-1]['t1']
    )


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


#: The biology metrics of ``fish simulate`` that a tracked run cannot give: the joint torques
#: are not measured.
SIM_ONLY = {
    'mechanical_power_W': 'simulation only (fish simulate): the joint torques are not measured',
    'cost_of_transport': 'simulation only (fish simulate): it needs the mechanical power of '
    'the joint torques, which are not measured',
}


def tail_and_cm(robot, x, y, yaw, angles):
    """The tail tip and the centre of mass, (R, 2) each in m, of ``robot``'s chain laid from
    the head pose (x, y, yaw: the head link's centre and heading, (R,) m and rad) by the
    measured joint angles (R, n_joints) rad; NaN rows where a joint or the pose is not
    measured. The CM weighs every link's centre by the robot file's masses, as the sim's."""
    x, y, yaw = (np.asarray(a, dtype=float) for a in (x, y, yaw))
    angles = np.asarray(angles, dtype=float).reshape(x.size, -1)
    masses = np.asarray(robot.masses_kg, dtype=float)
    tail, cm = np.full((x.size, 2), np.nan), np.full((x.size, 2), np.nan)
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(yaw) & np.isfinite(angles).all(axis=1)
    for i in np.flatnonzero(ok):
        points = np.asarray(robot.chain_points(x[i], y[i], yaw[i], angles[i]))
        centres = np.vstack([[x[i], y[i]], 0.5 * (points[:-1] + points[1:])])
        tail[i] = points[-1]
        cm[i] = masses @ centres / masses.sum()
    return tail, cm


def _tail_beat(t, tail, cm, period):
    """(amplitude m or None, reason or None, samples): the mean tail-beat amplitude over the
    whole cycles of every stretch of finite tail samples (split at gaps longer than a
    period, as the track)."""
    t = np.asarray(t, dtype=float)
    tail, cm = np.asarray(tail, dtype=float), np.asarray(cm, dtype=float)
    ok = np.isfinite(t) & np.isfinite(tail).all(axis=1) & np.isfinite(cm).all(axis=1)
    order = np.argsort(t[ok], kind='stable')
    t, tail, cm = t[ok][order], tail[ok][order], cm[ok][order]
    if t.size < 3:
        return (
            None,
            (
                f'{t.size} frames measured every joint (the tail tip needs them all: the '
                'chain from the head to the tail)'
            ),
            int(t.size),
        )
    total, weight, reasons = 0.0, 0, []
    for idx in np.split(np.arange(t.size), np.flatnonzero(np.diff(t) > period) + 1):
        cycles = whole_cycles(t[idx], period, start=t[idx][0]).size - 1
        if cycles < 1:
            continue
        try:
            amplitude = tail_beat_amplitude(t[idx], tail[idx], cm[idx], period, start=t[idx][0])
        except FishMsgsError as exc:
            reasons.append(str(exc))
            continue
        total, weight = total + cycles * amplitude, weight + cycles
    if not weight:
        return (
            None,
            (
                'the frames that measured every joint hold no whole cycle of '
                f'{period:g} s' + (f' ({reasons[0]})' if reasons else '')
            ),
            int(t.size),
        )
    return total / weight, None, int(t.size)


def biology_metrics(
    period, speed, t=None, tail=None, cm=None, k=None, driven_length_m=None, absent=None
):
    """The metrics for biologists of a tracked run (the docs' metrics table), the sim's formulas.

    Args:
        period: the gait's period, s (f = 1 / period). speed: U, ``mean_speed_m_s``.
        t: (R,) the times of ``tail`` and ``cm`` (:func:`tail_and_cm`), or None with the
            reason in ``absent['tail_beat_amplitude_m']``.
        tail: (R, 2) the tail tip over time, or None likewise.
        cm: (R, 2) the CM over time, or None likewise.
        k: the gait's wave number, or None with the reason in ``absent['slip_ratio']``.
        driven_length_m: L, the links behind the head (the body wave's length scale).
        absent: {metric: reason} the caller already knows cannot be measured.

    Returns:
        dict with ``tail_beat_amplitude_m`` (A), ``strouhal_number`` (f A / U),
        ``slip_ratio`` (U / V, V = 2 pi f L / k), ``tail_tip_samples``, each None when absent,
        and ``absent``: {metric: why}, the sim-only ones included.
    """
    absent = dict(absent or {})
    frequency = 1.0 / period
    amplitude, samples = None, 0
    if 'tail_beat_amplitude_m' in absent:
        pass
    elif tail is None:
        absent['tail_beat_amplitude_m'] = 'no tail tip: the track has no body markers'
    else:
        amplitude, reason, samples = _tail_beat(t, tail, cm, period)
        if reason:
            absent['tail_beat_amplitude_m'] = reason
    st = None
    if 'strouhal_number' in absent:
        pass
    elif amplitude is None:
        absent['strouhal_number'] = (
            'needs the tail-beat amplitude (absent: ' + absent['tail_beat_amplitude_m'] + ')'
        )
    else:
        st = strouhal(frequency, amplitude, speed)
        if st is None:
            absent['strouhal_number'] = 'the fish did not move (U = 0)'
    slip = None
    if 'slip_ratio' not in absent:
        if k is None:
            absent['slip_ratio'] = "needs the gait's wave number k: give --gait"
        else:
            slip = slip_ratio(speed, frequency, k, driven_length_m)
            if slip is None:
                absent['slip_ratio'] = f'the gait has no travelling body wave (k = {k:g})'
    absent.update(SIM_ONLY)
    return {
        'tail_beat_amplitude_m': amplitude,
        'strouhal_number': st,
        'slip_ratio': slip,
        'tail_tip_samples': samples,
        'absent': absent,
    }
