"""`fish analyze --midline BAG|TRACK.csv`: the measured midline against the commanded one
(Fig. 18).

A bag is read with rosbags (no ROS graph): the commanded joint angles from
``/fish/joint_targets``, the measured ones from ``/fish/measured_joint_states`` (the tracker's
body markers) when the bag has it, else ``/fish/joint_states`` (the sim's or the servo
board's read-back), or ``--measured TOPIC``; the motions from ``/fish/gait``.

A track CSV (`fish track --body-markers N`, a video's or a bag's frames) holds the measured
joint angles only: the commanded ones are the steady cycle of ``--gait`` from fish_cpg's
closed-form generator, laid onto the measured angles by the time offset that fits them best
(the video's time origin is unknown). The analysis is :mod:`fish_tracker.midline`.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np

from fish_bringup.errors import fail as _fail
from fish_msgs_py import contract

NS = contract.NAMESPACE
JOINT_TARGETS = f'{NS}/{contract.TOPIC_JOINT_TARGETS}'
JOINT_STATES = f'{NS}/{contract.TOPIC_JOINT_STATES}'
MEASURED = f'{NS}/{contract.TOPIC_MEASURED_JOINT_STATES}'
GAIT = f'{NS}/{contract.TOPIC_GAIT}'


def read_joint_topic(path, topic, names):
    """(t, angles) of a JointState topic, by header stamp (else log time), columns in the
    order ``names``; a joint a message lacks, or a NaN, is NaN."""
    from fish_msgs_py.units import header_seconds
    from fish_tracker.offline import bag_messages

    t, rows = [], []
    for _, logged, msg in bag_messages(path, [topic]):
        got = list(msg.name)
        pos = np.asarray(msg.position, dtype=float)
        row = np.full(len(names), np.nan)
        for j, name in enumerate(names):
            if name in got and got.index(name) < pos.size:
                row[j] = pos[got.index(name)]
        t.append(header_seconds(msg) or logged)
        rows.append(row)
    t = np.asarray(t, dtype=float)
    order = np.argsort(t, kind='stable')
    return t[order], np.asarray(rows, dtype=float).reshape(-1, len(names))[order]


def _clean(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


def analyze(path, robot, measured=None, period=None, cycles=3, phases=8):
    """The midline report of a bag (dict), raising MidlineError / TrackerError on bad data."""
    from fish_tracker.midline import MidlineError, analysis_window, compare_motion
    from fish_tracker.offline import bag_topics

    topics = bag_topics(path)
    if JOINT_TARGETS not in topics:
        raise MidlineError(
            f'{path} has no {JOINT_TARGETS}: --midline compares the measured midline with the '
            'commanded one, and the commanded joint angles are the recorded joint targets '
            f'(record them with the run); its topics: {", ".join(sorted(topics)) or "none"}'
        )
    if measured is None:
        measured = MEASURED if MEASURED in topics else JOINT_STATES
    if measured not in topics:
        raise MidlineError(
            f"{path} has no {measured} (measured joint angles: {MEASURED} from the tracker's "
            f'body markers, or {JOINT_STATES} from the sim or the servo board; --measured '
            f'TOPIC names another); its topics: {", ".join(sorted(topics))}'
        )
    names = list(robot.joints)
    t_c, cmd = read_joint_topic(path, JOINT_TARGETS, names)
    t_m, meas = read_joint_topic(path, measured, names)
    if t_c.size < 4 or t_m.size < 4:
        raise MidlineError(
            f'{path}: {t_c.size} joint targets and {t_m.size} measured joint '
            'states; at least 4 of each are needed'
        )
    missing = [n for j, n in enumerate(names) if not np.isfinite(cmd[:, j]).any()]
    if missing:
        raise MidlineError(
            f"{path}: {JOINT_TARGETS} never names {missing} of {robot.name}'s "
            f'joints {names} (give --robot the robot of the run)'
        )
    start, end = max(t_c[0], t_m[0]), min(t_c[-1], t_m[-1])
    from fish_tracker.offline import bag_gaits

    gaits = bag_gaits(path) if period is None else []
    if gaits:
        segments = []
        for i, (t, g) in enumerate(gaits):
            seg_end = gaits[i + 1][0] if i + 1 < len(gaits) else end
            a, b = max(t, start), min(seg_end, end)
            if b > a:
                segments.append((a, b, g))
    else:
        segments = [(start, end, {'frequency': 1.0 / (period or 1.0)})]
    motions, skipped = [], []
    for a, b, g in segments:
        T = 1.0 / float(g['frequency'])
        window = analysis_window(a, b, T, cycles)
        label = g.get('motion_class') or g.get('motion') or 'gait'
        if window is None:
            skipped.append(
                {'motion': label, 'span_s': [a, b], 'reason': f'shorter than one period ({T:g} s)'}
            )
            continue
        result = compare_motion(
            t_c,
            cmd,
            t_m,
            meas,
            robot.driven_link_lengths_m,
            T,
            window,
            phases=phases,
            joint_names=names,
        )
        result.update(motion=label, gait={k: g[k] for k in sorted(g)})
        motions.append(result)
    if not motions:
        raise MidlineError(
            f'{path}: no motion lasted a whole period to compare ({len(segments)} segments)'
        )
    return _clean(
        {
            'source': str(path),
            'commanded': JOINT_TARGETS,
            'measured': measured,
            'robot': robot.name,
            'normalisation': 'x from joint_1 towards the tail, y to the '
            "fish's right, both over the length behind the head (Fig. 18's unit line)",
            'lag': 'measured behind commanded at the gait frequency (fit of the fundamental over '
            'the window), s; within half a period',
            'motions': motions,
            'skipped': skipped,
        }
    )


#: Commanded samples per period of the steady cycle the phase is fitted on (linear
#: interpolation between them is off by about (2 pi / K)^2 / 8: 5e-6 of the amplitude).
CYCLE_SAMPLES = 1000

LAG_FROM_FIT = (
    "lag_s: each joint's lag behind the command laid on by the fitted time offset (s; "
    'positive: measured behind; within half a period). A video has no time origin, so a lag '
    'common to every joint is not measurable: the offset absorbs it. lag_from_least_s: each '
    'joint behind the joint that lags least, which is what a servo chain shows: read it for '
    'how the lag grows towards the tail'
)


def steady_joint_targets(gait, robot, t):
    """The commanded joint angles (T, n) of ``gait``'s steady cycle at times ``t`` (s): the
    closed-form generator of fish_cpg settled (b = B, m = M) with phi = 0 at t = 0, so
    periodic in t with the gait's period; the chain fitted to ``robot``'s links."""
    from fish_cpg.generator import GaitGenerator

    gen = GaitGenerator.for_robot(gait, robot, settled=True)
    b, m, phi = gen.oscillator.sample(np.mod(np.asarray(t, dtype=float), gait.period))
    return np.atleast_2d(gen.joint_targets(b, m, phi))


def resolve_gait(text, frequency=None):
    """(Gait, label) of ``--gait`` (a preset, a YAML mapping, a YAML file) and
    ``--frequency``; GaitCommandError (with the reason) for a bad one."""
    from fish_cpg.motions import classify
    from fish_msgs_py.gait import GaitCommand, read_gait_text

    command = GaitCommand.parse(read_gait_text(text))
    gait = command.resolve()
    if frequency is not None:
        gait = gait.replace(frequency=frequency)
    return gait, command.motion or classify(gait)


def analyze_track(path, robot, gait, label, cycles=3, phases=8):
    """The midline report of a track CSV with measured joint angle columns against the
    steady cycle of ``gait``, phase fitted (dict), raising MidlineError / TrackerError."""
    from fish_tracker.midline import (
        MidlineError,
        analysis_window,
        compare_motion,
        fit_time_offset,
    )
    from fish_tracker.trajectory import read_joint_columns

    names = list(robot.joints)
    t, meas = read_joint_columns(path, names)
    seen = np.isfinite(meas).any(axis=1)
    if seen.sum() < 4:
        raise MidlineError(
            f'{path}: {int(seen.sum())} of its {t.size} tracked frames measured a joint angle: '
            'at least 4 are needed (were the body markers in view, and tracked with the '
            "robot's count?)"
        )
    period = gait.period
    start, end = t[seen][0], t[seen][-1]
    window = analysis_window(start, end, period, cycles)
    if window is None:
        raise MidlineError(
            f'{path}: the joints were measured over {end - start:.3f} s, less '
            f'than one period of the gait ({period:g} s): nothing to compare'
        )
    t0, t1 = window
    inside = (t >= t0) & (t <= t1)
    table = steady_joint_targets(gait, robot, period * np.arange(CYCLE_SAMPLES) / CYCLE_SAMPLES)
    offset, fit_rms = fit_time_offset(t[inside], meas[inside], period, table)
    # the command at the track's own stamps (exact: closed form), not on a finer grid: both
    # sides are then sampled alike, so the harmonics above half the frame rate (a fast
    # R = 10 stroke has them) fold into the fundamental of both alike, not of one only
    cmd = steady_joint_targets(gait, robot, t + offset)
    result = compare_motion(
        t,
        cmd,
        t,
        meas,
        robot.driven_link_lengths_m,
        period,
        window,
        phases=phases,
        joint_names=names,
    )
    lags = [j['lag_s'] for j in result['joints'] if np.isfinite(j['lag_s'])]
    least = min(lags) if lags else np.nan
    for j in result['joints']:
        j['lag_from_least_s'] = j['lag_s'] - least
    result.update(
        motion=label, gait=gait.as_dict(), time_offset_s=offset, time_offset_rms_error_rad=fit_rms
    )
    return _clean(
        {
            'source': str(path),
            'commanded': f'the steady {label} (fish_cpg), phase fitted',
            'measured': 'the joint columns',
            'robot': robot.name,
            'time_offset_s': offset,
            'time_offset': "the commanded angles at the track's time t are the steady gait's at "
            't + time_offset_s, where the steady gait starts its cycle (phi = 0) at '
            '0; fitted (0 .. period) to the least squared error over every joint '
            'and sample of the window',
            'normalisation': "x from joint_1 towards the tail, y to the fish's right, both over "
            "the length behind the head (Fig. 18's unit line)",
            'lag': LAG_FROM_FIT,
            'motions': [result],
            'skipped': [],
        }
    )


#: Files `fish analyze --midline` takes for a video (it needs a track CSV of it).
VIDEO_SUFFIXES = ('.mp4', '.avi', '.mov', '.mkv', '.webm', '.m4v', '.mpg', '.mpeg')


def _is_bag(path):
    return path.is_dir() or path.suffix in ('.mcap', '.db3')


def _check_inputs(source, args):
    """The reason ``args`` do not fit ``source`` (a bag or a track CSV), or None."""
    gait, frequency = getattr(args, 'gait', None), getattr(args, 'frequency', None)
    if _is_bag(source):
        given = [o for o, v in (('--gait', gait), ('--frequency', frequency)) if v is not None]
        if given:
            return (
                f'{" and ".join(given)} {"is" if len(given) == 1 else "are"} not needed '
                f'for a bag: its commanded angles are its recorded {JOINT_TARGETS} and its '
                f'motions its {GAIT} (--period sets the period of a bag without it); '
                '--gait is for a track CSV'
            )
        return None
    if source.suffix.lower() in VIDEO_SUFFIXES:
        return (
            f'{source}: --midline takes a bag or a track CSV; track the video first: fish '
            f'track {source} --body-markers N --output track.csv, then fish analyze '
            'track.csv --midline --gait GAIT'
        )
    if gait is None:
        return (
            f'{source}: a track CSV holds the measured joint angles only; the commanded '
            'ones come from the gait the fish swam: give --gait PRESET|YAML|FILE (and '
            "--frequency F when it swam at another frequency than the gait's)"
        )
    if getattr(args, 'period', None) is not None:
        return (
            "--period: a track CSV's period is the gait's (1 / frequency); give "
            '--frequency F to change it'
        )
    if getattr(args, 'measured', None) is not None:
        return (
            f'--measured names a bag topic; the measured angles of {source.name} are its '
            'joint columns'
        )
    return None


def main(args):
    from fish_msgs_py.errors import GaitCommandError
    from fish_msgs_py.robot import RobotError, load_robot
    from fish_tracker.errors import TrackerError
    from fish_tracker.midline import MidlineError

    source = Path(args.source)
    if not source.exists():
        return _fail(f'{source}: no such bag or track CSV')
    if args.phases < 2 or args.cycles < 1:
        return _fail(
            f'--phases must be >= 2 and --cycles >= 1, received {args.phases}, {args.cycles}'
        )
    reason = _check_inputs(source, args)
    if reason:
        return _fail(reason)
    try:
        robot = load_robot(args.robot)
        if _is_bag(source):
            report = analyze(
                source,
                robot,
                measured=args.measured,
                period=args.period,
                cycles=args.cycles,
                phases=args.phases,
            )
        else:
            try:
                gait, label = resolve_gait(args.gait, getattr(args, 'frequency', None))
            except GaitCommandError as exc:
                return _fail(f'--gait {args.gait}: {exc}')
            report = analyze_track(
                source, robot, gait, label, cycles=args.cycles, phases=args.phases
            )
    except (MidlineError, TrackerError, RobotError, GaitCommandError) as exc:
        return _fail(str(exc))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'midline.json').write_text(json.dumps(report, indent=2))
    fitted = 'time_offset_s' in report
    lag_key = 'lag_from_least_s' if fitted else 'lag_s'
    figure = None
    try:
        from fish_tracker.plots import plot_midlines

        figure = plot_midlines(report, out / 'midline.png', lag_key=lag_key)
    except ImportError:
        print('fish: matplotlib is not installed: no figure', file=sys.stderr)
    if getattr(args, 'json', False):
        print(json.dumps(report['motions']))
        return 0
    print(f'{source.name}: {report["measured"]} against {report["commanded"]}')
    if fitted:
        m = report['motions'][0]
        print(
            f'  phase fit: time offset {report["time_offset_s"]:.4f} s of the '
            f'{m["period_s"]:g} s period (RMS error there '
            f'{_fmt(m["time_offset_rms_error_rad"], 4)} rad); lags are from the joint that '
            'lags least (the lag common to all is in the offset)'
        )
    for m in report['motions']:
        w = m['window_s']
        print(
            f'  {m["motion"]}: {m["cycles"]} cycles {w[0]:.2f}-{w[1]:.2f} s, midline RMS '
            f'distance {_fmt(m["midline_rms_distance"], 4)} (unit line)'
        )
        print('    joint      lag (ms)  amplitude ratio  RMS error (rad)')
        for j in m['joints']:
            lag = None if j[lag_key] is None else 1e3 * j[lag_key]
            print(
                f'    {j["joint"]:9s} {_fmt(lag, 1):>8}  {_fmt(j["amplitude_ratio"], 3):>15}'
                f'  {_fmt(j["rms_error_rad"], 4):>15}'
            )
    for s in report['skipped']:
        print(
            f'  skipped {s["motion"]} {s["span_s"][0]:.1f}-{s["span_s"][1]:.1f} s: {s["reason"]}'
        )
    print(f'  wrote {out / "midline.json"}' + (f' and {figure}' if figure else ''))
    return 0


def _fmt(value, digits):
    return '-' if value is None else f'{value:.{digits}f}'
