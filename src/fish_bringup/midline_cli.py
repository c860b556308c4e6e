"""`fish analyze --midline BAG`: the measured midline against the commanded one (Fig. 18).

Reads the bag with rosbags (no ROS graph): the commanded joint angles from
``/fish/joint_targets``, the measured ones from ``/fish/measured_joint_states`` (the tracker's
body markers) when the bag has it, else ``/fish/joint_states`` (the sim's or the servo
board's read-back), or ``--measured TOPIC``; the motions from ``/fish/gait``. The analysis is
:mod:`fish_tracker.midline`.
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


def read_gaits(path):
    """[(log time s, mapping)] of the bag's /fish/gait messages."""
    import yaml

    from fish_tracker.offline import bag_messages

    out = []
    for _, logged, msg in bag_messages(path, [GAIT]):
        try:
            data = yaml.safe_load(msg.data)
        except yaml.YAMLError:
            continue
        if isinstance(data, dict) and float(data.get('frequency', 0) or 0) > 0:
            out.append((logged, data))
    return out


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
            f'(record them with the run); its topics: {", ".join(sorted(topics)) or "none"}')
    if measured is None:
        measured = MEASURED if MEASURED in topics else JOINT_STATES
    if measured not in topics:
        raise MidlineError(
            f"{path} has no {measured} (measured joint angles: {MEASURED} from the tracker's "
            f'body markers, or {JOINT_STATES} from the sim or the servo board; --measured '
            f'TOPIC names another); its topics: {", ".join(sorted(topics))}')
    names = list(robot.joints)
    t_c, cmd = read_joint_topic(path, JOINT_TARGETS, names)
    t_m, meas = read_joint_topic(path, measured, names)
    if t_c.size < 4 or t_m.size < 4:
        raise MidlineError(f'{path}: {t_c.size} joint targets and {t_m.size} measured joint '
                           'states; at least 4 of each are needed')
    missing = [n for j, n in enumerate(names) if not np.isfinite(cmd[:, j]).any()]
    if missing:
        raise MidlineError(f"{path}: {JOINT_TARGETS} never names {missing} of {robot.name}'s "
                           f'joints {names} (give --robot the robot of the run)')
    start, end = max(t_c[0], t_m[0]), min(t_c[-1], t_m[-1])
    gaits = read_gaits(path) if period is None else []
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
            skipped.append({'motion': label, 'span_s': [a, b],
                            'reason': f'shorter than one period ({T:g} s)'})
            continue
        result = compare_motion(t_c, cmd, t_m, meas, robot.driven_link_lengths_m, T, window,
                                phases=phases, joint_names=names)
        result.update(motion=label, gait={k: g[k] for k in sorted(g)})
        motions.append(result)
    if not motions:
        raise MidlineError(f'{path}: no motion lasted a whole period to compare '
                           f'({len(segments)} segments)')
    return _clean({
        'source': str(path), 'commanded': JOINT_TARGETS, 'measured': measured,
        'robot': robot.name, 'normalisation': 'x from joint_1 towards the tail, y to the '
        "fish's right, both over the length behind the head (Fig. 18's unit line)",
        'lag': 'measured behind commanded at the gait frequency (fit of the fundamental over '
               'the window), s; within half a period',
        'motions': motions, 'skipped': skipped})


def main(args):
    from fish_msgs_py.robot import RobotError, load_robot
    from fish_tracker.errors import TrackerError
    from fish_tracker.midline import MidlineError

    source = Path(args.source)
    if not source.exists():
        return _fail(f'{source}: no such bag')
    if not (source.is_dir() or source.suffix in ('.mcap', '.db3')):
        return _fail(f'{source}: --midline needs a bag with the joint targets and measured '
                     'joint states (a track CSV holds neither; run fish track into a bag, or '
                     'record the tracker)')
    if args.phases < 2 or args.cycles < 1:
        return _fail(f'--phases must be >= 2 and --cycles >= 1, received {args.phases}, '
                     f'{args.cycles}')
    try:
        robot = load_robot(args.robot)
        report = analyze(source, robot, measured=args.measured, period=args.period,
                         cycles=args.cycles, phases=args.phases)
    except (MidlineError, TrackerError, RobotError) as exc:
        return _fail(str(exc))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'midline.json').write_text(json.dumps(report, indent=2))
    figure = None
    try:
        from fish_tracker.plots import plot_midlines
        figure = plot_midlines(report, out / 'midline.png')
    except ImportError:
        print('fish: matplotlib is not installed: no figure', file=sys.stderr)
    if getattr(args, 'json', False):
        print(json.dumps(report['motions']))
        return 0
    print(f'{source.name}: {report["measured"]} against {report["commanded"]}')
    for m in report['motions']:
        w = m['window_s']
        print(f'  {m["motion"]}: {m["cycles"]} cycles {w[0]:.2f}-{w[1]:.2f} s, midline RMS '
              f'distance {_fmt(m["midline_rms_distance"], 4)} (unit line)')
        print('    joint      lag (ms)  amplitude ratio  RMS error (rad)')
        for j in m['joints']:
            lag = None if j['lag_s'] is None else 1e3 * j['lag_s']
            print(f'    {j["joint"]:9s} {_fmt(lag, 1):>8}  {_fmt(j["amplitude_ratio"], 3):>15}'
                  f'  {_fmt(j["rms_error_rad"], 4):>15}')
    for s in report['skipped']:
        print(f'  skipped {s["motion"]} {s["span_s"][0]:.1f}-{s["span_s"][1]:.1f} s: '
              f'{s["reason"]}')
    print(f'  wrote {out / "midline.json"}' + (f' and {figure}' if figure else ''))
    return 0


def _fmt(value, digits):
    return '-' if value is None else f'{value:.{digits}f}'
