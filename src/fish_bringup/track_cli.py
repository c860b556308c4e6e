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
            results = offline.track_bag(args.source, tracker, topic=args.topic,
                                        progress=Progress(0, 'tracking', unit=' frames'))
        else:
            results = offline.track_video(args.source, tracker,
                                          progress=Progress(0, 'tracking', unit=' frames'))
    except (TrackerError, RobotError) as exc:
        return _fail(str(exc))
    if not results:
        return _fail(f'{args.source}: no frames to track')
    body = tracker.config.body
    write_track_csv(args.output, results, body.joint_names if body is not None else ())
    found = sum(r.found for r in results)
    print(f'{args.output}: {len(results)} frames, markers found in {found} '
          f'({100 * found / len(results):.1f} %)')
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
    print(f'  body markers ({body.count}): joints measured in {len(angles)} frames'
          + (': ' + ', '.join(f'{name} {100 * np.isfinite(angles[:, j]).mean():.0f} %'
                              for j, name in enumerate(body.joint_names))
             if len(angles) else ''))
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
    values = {name: getattr(args, name) for name in BODY_PARAMETERS
              if getattr(args, name, None) is not None}
    for name, value in values.items():
        low, high = BODY_PARAMETERS[name][2]
        if not low <= value <= high:  # the node's parameter range
            raise TrackerError(f'--{name.replace("_", "-")} must be {low:g} .. {high:g}, '
                               f'received {value:g}')
    count = getattr(args, 'body_markers', 0) or 0
    if values and not count:
        raise TrackerError(f'--{next(iter(values)).replace("_", "-")} sets the body markers: '
                           "give --body-markers N too (the robot file's count, "
                           f'{robot.body_markers.count} on {robot.name})')
    body = body_config(robot, count, values)
    return Tracker(TrackerConfig(marker_distance_m=robot.markers.distance_m,
                                 marker_radius_m=robot.markers.radius_m,
                                 tank_size=robot.tank.size, body=body))


def _load(args):
    """(track, reference or None, period, label) from a bag or a CSV."""
    from fish_tracker import offline
    from fish_tracker.trajectory import read_track_csv

    if not _is_bag(args.source):
        return read_track_csv(args.source), None, args.period or 1.0, Path(args.source).name
    topics = offline.bag_topics(args.source)
    topic = args.topic
    if topic is None:
        for candidate in (HEAD_POSE, contract.TOPIC_IMAGE, ODOM):
            if candidate in topics:
                topic = candidate
                break
        else:
            raise TrackerError(f'{args.source} holds none of {HEAD_POSE}, '
                               f'{contract.TOPIC_IMAGE}, {ODOM}: nothing to analyse (its '
                               f'topics: {", ".join(sorted(topics)) or "none"})')
    if topic not in topics:
        raise TrackerError(f'{args.source} has no {topic}; its topics: '
                           f'{", ".join(sorted(topics))}')
    if topic == contract.TOPIC_IMAGE:
        import numpy as np
        results = [r for r in offline.track_bag(args.source, _tracker(args)) if r.found]
        track = {k: np.array([getattr(r, 'stamp' if k == 't' else k) for r in results])
                 for k in ('t', 'x', 'y', 'yaw')}
    else:
        track = offline.poses_from_bag(args.source, topic)
    reference = offline.poses_from_bag(args.source, ODOM) if (
        ODOM in topics and topic != ODOM) else None
    period = args.period or offline.gait_period_from_bag(args.source) or 1.0
    return track, reference, period, f'{Path(args.source).name} {topic}'


def analyze(args):
    from fish_tracker.trajectory import analyze as analyze_track

    if getattr(args, 'midline', False):
        from fish_bringup import midline_cli

        return midline_cli.main(args)
    given = [f'--{name}' for name in ('gait', 'frequency', 'measured')
             if getattr(args, name, None) is not None]
    if given:
        return _fail(f'{", ".join(given)}: only with --midline (the measured joint angles '
                     'against the commanded ones)')
    if not Path(args.source).exists():
        return _fail(f'{args.source}: no such bag or CSV')
    try:
        track, reference, period, label = _load(args)
        result = analyze_track(track['t'], track['x'], track['y'], track['yaw'], period)
        tank = load_robot(args.robot).tank.size
    except (TrackerError, ValueError) as exc:
        return _fail(str(exc))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'analysis.json').write_text(json.dumps(result, indent=2))
    figure = None
    try:
        from fish_tracker.plots import plot_track
        figure = plot_track(track, result, out / 'track.png', title=label,
                            reference=reference, tank=tank)
    except ImportError:
        print('fish: matplotlib is not installed: no figure (pip install matplotlib)',
              file=sys.stderr)
    if args.json:
        print(json.dumps(result['overall']))
        return 0
    o = result['overall']
    print(f'{label}: {result["samples"]} samples over {result["tracked_s"]:.1f} s, period '
          f'{period:g} s, {len(result["cycles"])} cycles')
    if result['gaps']:
        print(f'  tracked {100 * result["coverage"]:.0f} % of {result["span_s"]:.1f} s; '
              f'{len(result["gaps"])} gaps longer than a period (no cycle crosses them): '
              + ', '.join(f'{a:.1f}-{b:.1f} s' for a, b in result['gaps'][:5])
              + (' ...' if len(result['gaps']) > 5 else ''))
    print('  cycle      t (s)    speed (m/s)  yaw rate (deg/s)  radius (m)')
    for i, c in enumerate(result['cycles']):
        radius = f'{c["turning_radius_m"]:.3f}' if c['turning_radius_m'] else '-'
        print(f'  {i + 1:5d}  {c["t0"]:6.1f}-{c["t1"]:<6.1f} {c["speed_m_s"]:9.3f}  '
              f'{c["yaw_rate_deg_s"]:14.1f}  {radius:>10}')
    radius = o['turning_radius_m']
    print(f'  overall: speed {o["mean_speed_m_s"]:.3f} m/s, yaw rate '
          f'{o["mean_yaw_rate_deg_s"]:.1f} deg/s, turning radius '
          + (f'{radius:.3f} m' if radius else '- (straight)'))
    print(f'  wrote {out / "analysis.json"}' + (f' and {figure}' if figure else ''))
    return 0
