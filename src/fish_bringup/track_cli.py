"""`fish track` and `fish analyze`: offline tracking and trajectory metrics."""

import json
import sys
from pathlib import Path

from fish_bringup.errors import fail as _fail
from fish_msgs_py import contract
from fish_msgs_py.progress import Progress
from fish_msgs_py.robot import RobotError, load_robot
from fish_tracker.errors import TrackerError

HEAD_POSE = f'{contract.NAMESPACE}/{contract.TOPIC_HEAD_POSE}'
ODOM = f'{contract.NAMESPACE}/{contract.TOPIC_ODOM}'
MEASURED_JOINTS = f'{contract.NAMESPACE}/{contract.TOPIC_MEASURED_JOINT_STATES}'


def _is_bag(path):
    p = Path(path)
    return p.is_dir() or p.suffix in ('.mcap', '.db3')


def track(args):
    from fish_tracker import offline
    from fish_tracker.trajectory import write_track_csv

    if not Path(args.source).exists():
        return _fail(f'{args.source}: no such bag or video')
    try:
        tracker = _tracker(args)
        if _is_bag(args.source):
            results = offline.track_bag(
                args.source,
                tracker,
                topic=args.topic,
                progress=Progress(0, 'tracking', unit=' frames'),
            )
        else:
            results = offline.track_video(
                args.source, tracker, progress=Progress(0, 'tracking', unit=' frames')
            )
    except (TrackerError, RobotError) as exc:
        return _fail(str(exc))
    if not results:
        return _fail(f'{args.source}: no frames to track')
    body = tracker.config.body
    write_track_csv(args.output, results, body.joint_names if body is not None else ())
    found = sum(r.found for r in results)
    print(
        f'{args.output}: {len(results)} frames, markers found in {found} '
        f'({100 * found / len(results):.1f} %)'
    )
    if body is not None:
        _print_body(results, body)
    reasons = {}
    for r in results:
        if not r.found:
            reasons[r.reason] = reasons.get(r.reason, 0) + 1
    for reason, n in sorted(reasons.items(), key=lambda kv: -kv[1])[:5]:
        print(f'  lost {n} x: {reason}')
    return 0


def _print_body(results, body):
    """How many frames gave the body's joints, and each joint's share measured."""
    import numpy as np

    angles = np.array([r.joint_angles for r in results if r.joint_angles is not None])
    print(
        f'  body markers ({body.count}): joints measured in {len(angles)} frames'
        + (
            ': '
            + ', '.join(
                f'{name} {100 * np.isfinite(angles[:, j]).mean():.0f} %'
                for j, name in enumerate(body.joint_names)
            )
            if len(angles)
            else ''
        )
    )
    reasons = {}
    for r in results:
        if r.found and r.joint_angles is None:
            reasons[r.body_state] = reasons.get(r.body_state, 0) + 1
    for reason, n in sorted(reasons.items(), key=lambda kv: -kv[1])[:3]:
        print(f'  no joints {n} x: {reason}')


def _tracker(args):
    """A tracker for the markers and the tank of ``--robot``, with ``--body-markers`` (and
    the body settings, named as the tracker node's parameters) when given."""
    from fish_tracker.body import BODY_PARAMETERS, body_config
    from fish_tracker.tracker import Tracker, TrackerConfig

    robot = load_robot(getattr(args, 'robot', None))
    values = {
        name: getattr(args, name)
        for name in BODY_PARAMETERS
        if getattr(args, name, None) is not None
    }
    for name, value in values.items():
        low, high = BODY_PARAMETERS[name][2]
        if not low <= value <= high:  # the node's parameter range
            raise TrackerError(
                f'--{name.replace("_", "-")} must be {low:g} .. {high:g}, received {value:g}'
            )
    count = getattr(args, 'body_markers', 0) or 0
    if values and not count:
        raise TrackerError(
            f'--{next(iter(values)).replace("_", "-")} sets the body markers: '
            "give --body-markers N too (the robot file's count, "
            f'{robot.body_markers.count} on {robot.name})'
        )
    body = body_config(robot, count, values)
    return Tracker(
        TrackerConfig(
            marker_distance_m=robot.markers.distance_m,
            marker_radius_m=robot.markers.radius_m,
            tank_size=robot.tank.size,
            body=body,
        )
    )


def _load(args, robot):
    """(track, reference or None, period, label, joints, gait mapping or None) from a bag or a
    CSV; joints: the measured joint angles (R, n) row for row with the track, or the reason
    there are none."""
    from fish_tracker import offline
    from fish_tracker.trajectory import read_body_columns, read_track_csv

    if not _is_bag(args.source):
        track = read_track_csv(args.source)
        joints = read_body_columns(args.source, robot.joints)
        if joints is None:
            joints = (
                f'the track has no joint angle columns ({", ".join(robot.joints)}): '
                'track with body markers (fish track --body-markers N)'
            )
        return (track, None, args.period or 1.0, Path(args.source).name, joints, None)
    topics = offline.bag_topics(args.source)
    topic = args.topic
    if topic is None:
        for candidate in (HEAD_POSE, contract.TOPIC_IMAGE, ODOM):
            if candidate in topics:
                topic = candidate
                break
        else:
            raise TrackerError(
                f'{args.source} holds none of {HEAD_POSE}, '
                f'{contract.TOPIC_IMAGE}, {ODOM}: nothing to analyse (its '
                f'topics: {", ".join(sorted(topics)) or "none"})'
            )
    if topic not in topics:
        raise TrackerError(
            f'{args.source} has no {topic}; its topics: {", ".join(sorted(topics))}'
        )
    joints = (
        f'the tail tip needs the tracked body markers ({MEASURED_JOINTS} with '
        f'{HEAD_POSE}); the bag has no {MEASURED_JOINTS}'
    )
    if topic == contract.TOPIC_IMAGE:
        import numpy as np

        results = [r for r in offline.track_bag(args.source, _tracker(args)) if r.found]
        track = {
            k: np.array([getattr(r, 'stamp' if k == 't' else k) for r in results])
            for k in ('t', 'x', 'y', 'yaw')
        }
        joints = (
            f'the images are tracked here without body markers: fish track '
            f'--body-markers N {args.source} -o track.csv, then fish analyze track.csv '
            '--gait GAIT'
        )
    else:
        track = offline.poses_from_bag(args.source, topic)
        if topic != HEAD_POSE:
            joints = (
                f'{topic} is not the tracked head: the tail tip needs the body markers '
                f'({MEASURED_JOINTS} with {HEAD_POSE})'
            )
        elif MEASURED_JOINTS in topics:
            joints = _joints_at(args.source, track['t'], robot.joints)
    reference = (
        offline.poses_from_bag(args.source, ODOM) if (ODOM in topics and topic != ODOM) else None
    )
    gaits = offline.bag_gaits(args.source)
    gait = gaits[0][1] if gaits else None
    period = args.period or (1.0 / float(gait['frequency']) if gait else None) or 1.0
    return track, reference, period, f'{Path(args.source).name} {topic}', joints, gait


def _joints_at(path, t, names):
    """The bag's measured joint angles at the head poses' stamps t (R, n): the message of the
    same image stamp (within 1 ms), else NaN."""
    import numpy as np

    from fish_bringup.midline_cli import read_joint_topic

    t_j, angles = read_joint_topic(path, MEASURED_JOINTS, list(names))
    out = np.full((len(t), len(names)), np.nan)
    if t_j.size:
        i = np.clip(np.searchsorted(t_j, t), 1, max(t_j.size - 1, 1))
        i = (
            np.where(np.abs(t_j[i - 1] - t) <= np.abs(t_j[i] - t), i - 1, i)
            if t_j.size > 1
            else np.zeros(len(t), dtype=int)
        )
        near = np.abs(t_j[i] - t) <= 1e-3
        out[near] = angles[i[near]]
    return out


def _biology(track, joints, period, speed, robot, gait, frequency_known):
    """The biology metrics of the track (fish_tracker.trajectory.biology_metrics); ``gait``
    a mapping of the gait's fields or None."""
    import numpy as np

    from fish_tracker.trajectory import biology_metrics, tail_and_cm

    absent = {}
    if not frequency_known:
        why = (
            'no gait frequency: the period is the default 1 s (give --gait, or --period; a '
            "bag's /fish/gait sets it)"
        )
        absent.update(strouhal_number=why, slip_ratio=why)
    k = None if gait is None else gait.get('k')
    if k is None and 'slip_ratio' not in absent:
        absent['slip_ratio'] = (
            "needs the gait's wave number k: give --gait (a bag's /fish/gait gives it)"
        )
    tail = cm = t = None
    if isinstance(joints, str):
        absent['tail_beat_amplitude_m'] = joints
    else:
        t = np.asarray(track['t'], dtype=float)
        tail, cm = tail_and_cm(robot, track['x'], track['y'], track['yaw'], joints)
    return biology_metrics(
        period,
        speed,
        t=t,
        tail=tail,
        cm=cm,
        k=None if k is None else float(k),
        driven_length_m=float(sum(robot.driven_link_lengths_m)),
        absent=absent,
    )


def _before(track, joints, contact):
    """The track (and the joint angles, unless a reason) up to the first wall contact."""
    import numpy as np

    if contact is None:
        return track, joints
    keep = np.asarray(track['t'], dtype=float) <= contact + 1e-9
    return (
        {k: np.asarray(v)[keep] for k, v in track.items()},
        joints if isinstance(joints, str) else np.asarray(joints)[keep],
    )


def _no_biology(reason):
    """The biology metrics of a run without a contact-free cycle: each None, for ``reason``."""
    from fish_tracker.trajectory import SIM_ONLY

    names = ('tail_beat_amplitude_m', 'strouhal_number', 'slip_ratio')
    return {
        **dict.fromkeys(names),
        'tail_tip_samples': 0,
        'absent': {**{n: reason for n in names}, **SIM_ONLY},
    }


def _gait_reason(args):
    """Why ``--gait`` / ``--frequency`` / ``--period`` do not fit a plain analysis, or None."""
    gait, frequency = getattr(args, 'gait', None), getattr(args, 'frequency', None)
    if _is_bag(args.source) and (gait is not None or frequency is not None):
        return (
            '--gait and --frequency are for a track CSV: a bag records its gait '
            f'({contract.NAMESPACE}/{contract.TOPIC_GAIT}; --period sets the period of a '
            'bag without it)'
        )
    if frequency is not None and gait is None:
        return "--frequency changes --gait's frequency: give --gait too"
    if gait is not None and args.period is not None:
        return (
            "--period: with --gait the period is the gait's (1 / frequency); give "
            '--frequency F to change it'
        )
    return None


def analyze(args):
    from fish_msgs_py.errors import GaitCommandError
    from fish_tracker.trajectory import analyze as analyze_track
    from fish_tracker.trajectory import wall_contact

    if getattr(args, 'midline', False):
        from fish_bringup import midline_cli

        return midline_cli.main(args)
    if getattr(args, 'measured', None) is not None:
        return _fail(
            '--measured: only with --midline (the measured joint angles against the '
            'commanded ones)'
        )
    if not Path(args.source).exists():
        return _fail(f'{args.source}: no such bag or CSV')
    reason = _gait_reason(args)
    if reason:
        return _fail(reason)
    gait = None
    if getattr(args, 'gait', None) is not None:
        from fish_bringup.midline_cli import resolve_gait

        try:
            gait = resolve_gait(args.gait, getattr(args, 'frequency', None))[0]
        except GaitCommandError as exc:
            return _fail(f'--gait {args.gait}: {exc}')
    try:
        robot = load_robot(args.robot)
        track, reference, period, label, joints, bag_gait = _load(args, robot)
        if gait is not None:
            period, bag_gait = gait.period, gait.as_dict()
        contact = wall_contact(
            robot,
            track['t'],
            track['x'],
            track['y'],
            track['yaw'],
            None if isinstance(joints, str) else joints,
        )
        result = analyze_track(
            track['t'], track['x'], track['y'], track['yaw'], period, contact_s=contact
        )
        window = result['metrics_window']
        if window['cycles'] == 0:
            result['overall'].update(_no_biology(window['reason']))
        else:
            free, free_joints = _before(track, joints, contact)
            result['overall'].update(
                _biology(
                    free,
                    free_joints,
                    period,
                    result['overall']['mean_speed_m_s'],
                    robot,
                    bag_gait,
                    frequency_known=bag_gait is not None or args.period is not None,
                )
            )
        result['overall']['metrics_window'] = window
        tank = robot.tank.size
    except (TrackerError, RobotError, ValueError) as exc:
        return _fail(str(exc))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'analysis.json').write_text(json.dumps(result, indent=2))
    figure = None
    try:
        from fish_tracker.plots import plot_track

        figure = plot_track(
            track, result, out / 'track.png', title=label, reference=reference, tank=tank
        )
    except ImportError:
        print(
            'fish: matplotlib is not installed: no figure (pip install matplotlib)',
            file=sys.stderr,
        )
    if args.json:
        print(json.dumps(result['overall']))
        return 0
    o = result['overall']
    print(
        f'{label}: {result["samples"]} samples over {result["tracked_s"]:.1f} s, period '
        f'{period:g} s, {len(result["cycles"])} cycles'
    )
    if result['gaps']:
        print(
            f'  tracked {100 * result["coverage"]:.0f} % of {result["span_s"]:.1f} s; '
            f'{len(result["gaps"])} gaps longer than a period (no cycle crosses them): '
            + ', '.join(f'{a:.1f}-{b:.1f} s' for a, b in result['gaps'][:5])
            + (' ...' if len(result['gaps']) > 5 else '')
        )
    print(f'  {result["metrics_window"]["reason"]}')
    if result['cycles']:
        print('  cycle      t (s)    speed (m/s)  yaw rate (deg/s)  radius (m)')
    for i, c in enumerate(result['cycles']):
        radius = f'{c["turning_radius_m"]:.3f}' if c['turning_radius_m'] else '-'
        print(
            f'  {i + 1:5d}  {c["t0"]:6.1f}-{c["t1"]:<6.1f} {c["speed_m_s"]:9.3f}  '
            f'{c["yaw_rate_deg_s"]:14.1f}  {radius:>10}'
        )
    radius = o['turning_radius_m']
    if o['mean_speed_m_s'] is None:
        print('  overall: no metrics')
    else:
        print(
            f'  overall: speed {o["mean_speed_m_s"]:.3f} m/s, yaw rate '
            f'{o["mean_yaw_rate_deg_s"]:.1f} deg/s, turning radius '
            + (f'{radius:.3f} m' if radius else '- (straight)')
        )
    _print_biology(o)
    print(f'  wrote {out / "analysis.json"}' + (f' and {figure}' if figure else ''))
    return 0


def _print_biology(o):
    """The biology metrics of ``overall``: each value, or absent with the reason."""
    for key, label, fmt in (
        ('tail_beat_amplitude_m', 'tail-beat amplitude', '{:.4f} m'),
        ('strouhal_number', 'Strouhal number', '{:.3f}'),
        ('slip_ratio', 'slip ratio', '{:.3f}'),
    ):
        value = o.get(key)
        print(
            f'  {label}: '
            + (fmt.format(value) if value is not None else f'- ({o["absent"].get(key, "absent")})')
        )
