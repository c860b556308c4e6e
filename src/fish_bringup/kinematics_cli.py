"""`fish kinematics`: a gait's body kinematics for a CFD solver (CSV, .npz and a JSON header).

The numbers come from :mod:`fish_cpg.kinematics` (the closed-form generator), so two runs
write identical files.
"""

import json
from pathlib import Path

import numpy as np

from fish_bringup.errors import fail as _fail
from fish_msgs_py.tables import write_csv

FORMAT_VERSION = 1


def add_parser(sub, gait_help, add_robot_argument):
    p = sub.add_parser(
        'kinematics',
        help="a gait's body kinematics for a CFD solver (midline, outline)",
        description='Write the body kinematics of a gait, sampled exactly from the closed-form '
        'generator: per time step the midline points (positions and velocities in '
        'fish_head, evenly spaced from the nose to the tail tip), the joint points, '
        "the joint targets and the body outline (the links' widths) as a closed "
        'polygon. Files: kinematics.json (the header: units, frames, sign '
        'convention, gait, sample rate), midline.csv, outline.csv, '
        'kinematics.npz.',
        epilog='t = 0 is the phase phi = 0 of the steady gait (b = B, m = M); rows run to '
        'cycles x T inclusive, so the last row of a steady cycle repeats the first: '
        'one cycle is the whole motion. Example: fish kinematics cruising_straight '
        '--points 201 --steps-per-cycle 200 -o cfd_in',
    )
    p.add_argument('gait', metavar='PRESET|YAML', help=gait_help)
    p.add_argument(
        '--points',
        type=int,
        default=101,
        help='midline points from the nose to the tail tip, 2..10000 (default %(default)s)',
    )
    p.add_argument(
        '--steps-per-cycle',
        type=int,
        default=100,
        help='time steps per swimming period T (default %(default)s)',
    )
    p.add_argument(
        '--cycles',
        type=float,
        default=1.0,
        help='periods to write (default %(default)s; one is enough for a steady gait)',
    )
    p.add_argument(
        '--from-rest',
        action='store_true',
        help='start at rest (b = m = 0) instead of the steady gait: the start-up '
        'transient, not periodic',
    )
    p.add_argument(
        '--phase', type=float, default=0.0, help='the phase phi at t = 0, rad (default 0)'
    )
    p.add_argument(
        '--simulate',
        type=float,
        default=None,
        metavar='SECONDS',
        help='instead of the gait alone, a free swim: the offline simulator swims '
        'the gait from rest for SECONDS (open water, from the tank centre '
        "heading +x) and the simulated body's last --cycles periods are "
        'written in fish_head and in tank',
    )
    p.add_argument(
        '--walls',
        action='store_true',
        help="--simulate: keep the tank's walls (default: open water)",
    )
    p.add_argument(
        '--format',
        choices=['all', 'csv', 'npz'],
        default='all',
        help='which data files to write besides kinematics.json (default all)',
    )
    p.add_argument('--output', '-o', default='kinematics', help='folder (default %(default)s)')
    add_robot_argument(p)
    return p


def header(gait, motion, robot, args, data):
    t = data['t']
    return {
        'format': 'robofish body kinematics',
        'format_version': FORMAT_VERSION,
        'generator': 'fish_cpg closed form (oscillator eqs. 2-6 exact, chain fit eqs. 43-46)',
        'units': {
            't': 's',
            's': 'm',
            'position': 'm',
            'velocity': 'm/s',
            'joint_targets': 'rad',
            'outline': 'm',
        },
        'frames': {
            'body': 'fish_head: origin at the centre of the rigid head, x forward along the '
            "head, y to the fish's left, z up (REP 103); the head does not move in it",
            'tank': 'not written: a gait alone does not say how the fish swims; impose the '
            "body frame on the solver's free-swimming body (or a tow)",
        },
        'sign_convention': "a positive joint angle swings the tail to the fish's right "
        '(negative y in fish_head); a positive B bends the body to its '
        'right and turns the fish clockwise',
        'time_origin': 't = 0 is the oscillator at phi = '
        + repr(args.phase)
        + ' rad'
        + (' from rest (b = m = 0)' if args.from_rest else ' on the steady gait (b = B, m = M)'),
        'periodic': not args.from_rest,
        'period_s': gait.period,
        'steps': int(t.size),
        'steps_per_cycle': args.steps_per_cycle,
        'cycles': args.cycles,
        'sample_rate_hz': args.steps_per_cycle / gait.period,
        'dt_s': gait.period / args.steps_per_cycle,
        'rows': 'time steps t_j = j T / steps_per_cycle, j = 0 .. steps - 1 (the last '
        'repeats the first for a whole number of steady cycles)',
        'points': int(data['s'].size),
        'midline': "the robot's body: the rigid head and the straight links through the "
        'joint points fitted to the curve of eq. 7; points evenly spaced in arc '
        'length s from the nose (s = 0) to the tail tip; velocities are exact '
        "time derivatives (phi' jumps at sin(phi) = 0 when R != 1, so do the "
        'velocities there)',
        'joints': ['nose', *robot.joints, 'tail_tip'],
        'outline': 'closed polygon, counter-clockwise, the last vertex joins the first: the '
        "fish's left side nose to tail tip, then its right side back; each link a "
        'strip of its in-plane half width (width_m), mitred where widths are '
        'equal, a corner of each link where they change; '
        f'{data["outline"].shape[1]} vertices',
        'gait': gait.as_dict(),
        'motion': motion,
        'robot': {
            'name': robot.name,
            'source': robot.source,
            'lengths_m': list(robot.lengths_m),
            'width_m': list(robot.width_m),
            'height_m': list(robot.height_m),
            'body_length_m': robot.body_length_m,
        },
        'files': {
            'midline.csv': 'step, t, point, s, x, y, vx, vy (+ x_tank, y_tank, '
            'vx_tank, vy_tank for a free swim)',
            'outline.csv': 'step, t, vertex, x, y',
            'kinematics.npz': 't (S), s (P), position (S,P,2), velocity (S,P,2), '
            'joint_position (S,J,2), joint_velocity (S,J,2), '
            'joint_targets (S,n), outline (S,V,2), header (JSON text)',
        },
    }


def write(out, head, data, fmt='all', tank=False):
    """Write the header and the data files into ``out``; returns the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(head, indent=2, sort_keys=True)
    written = [out / 'kinematics.json']
    written[0].write_text(text + '\n')
    t, s = data['t'], data['s']
    if fmt in ('all', 'csv'):
        S, P = data['position'].shape[:2]
        step = np.repeat(np.arange(S), P)
        columns = [
            t[step],
            np.tile(s, S),
            data['position'].reshape(-1, 2),
            data['velocity'].reshape(-1, 2),
        ]
        names = ['step', 't', 'point', 's', 'x', 'y', 'vx', 'vy']
        if tank:
            columns += [data['tank_position'].reshape(-1, 2), data['tank_velocity'].reshape(-1, 2)]
            names += ['x_tank', 'y_tank', 'vx_tank', 'vy_tank']
        block = np.column_stack(columns)
        write_csv(
            out / 'midline.csv',
            names,
            (
                [int(j), repr(float(r[0])), int(i), *(repr(float(v)) for v in r[1:])]
                for j, i, r in zip(step, np.tile(np.arange(P), S), block, strict=True)
            ),
        )
        V = data['outline'].shape[1]
        ostep = np.repeat(np.arange(S), V)
        vertices = zip(
            ostep, np.tile(np.arange(V), S), data['outline'].reshape(-1, 2), strict=True
        )
        write_csv(
            out / 'outline.csv',
            ['step', 't', 'vertex', 'x', 'y'],
            (
                [int(j), repr(float(t[j])), int(i), repr(float(x)), repr(float(y))]
                for j, i, (x, y) in vertices
            ),
        )
        written += [out / 'midline.csv', out / 'outline.csv']
    if fmt in ('all', 'npz'):
        path = out / 'kinematics.npz'
        # np.savez_compressed stamps the zip entries with the time; plain savez does not
        keys = [
            't',
            's',
            'position',
            'velocity',
            'joint_position',
            'joint_velocity',
            'joint_targets',
            'outline',
        ]
        if tank:
            keys += [
                'tank_position',
                'tank_velocity',
                'tank_joint_position',
                'tank_joint_velocity',
                'tank_outline',
                'head_pose',
                'head_twist',
                'joint_angles',
            ]
        np.savez(path, header=np.array(text), **{k: data[k] for k in keys})
        written.append(path)
    return written


def main(args):
    from fish_cpg.kinematics import KinematicsError, gait_kinematics
    from fish_msgs_py.errors import GaitCommandError
    from fish_msgs_py.gait import GaitCommand
    from fish_msgs_py.robot import RobotError, load_robot

    try:
        command = GaitCommand.parse(args.gait)
        gait = command.resolve()
        robot = load_robot(args.robot)
    except (GaitCommandError, RobotError) as exc:
        return _fail(f'bad gait or robot: {exc}')
    if gait.driven_joints > robot.n_joints:
        return _fail(
            f'driven_joints {gait.driven_joints} > the {robot.n_joints} joints of {robot.name}'
        )
    if args.simulate is not None:
        return _simulated(args, gait, command.motion, robot)
    try:
        data = gait_kinematics(
            gait,
            robot,
            points=args.points,
            steps_per_cycle=args.steps_per_cycle,
            cycles=args.cycles,
            settled=not args.from_rest,
            phase=args.phase,
        )
    except KinematicsError as exc:
        return _fail(str(exc))
    head = header(gait, command.motion, robot, args, data)
    written = write(args.output, head, data, args.format)
    print(
        f'{len(data["t"])} steps x {data["s"].size} points of {command.motion or "gait"} on '
        f'{robot.name} ({head["sample_rate_hz"]:g} Hz, T = {gait.period:g} s): '
        + ', '.join(str(p) for p in written)
    )
    return 0


def _simulated(args, gait, motion, robot):
    """`--simulate`: a free swim of the offline simulator, the body in both frames."""
    from fish_cpg.kinematics import KinematicsError, check_request
    from fish_dynamics_sim.kinematics import run_kinematics
    from fish_dynamics_sim.model import build_model
    from fish_dynamics_sim.offline import OfflineError, simulate
    from fish_dynamics_sim.simulator import DEFAULT_DT

    if not (np.isfinite(args.simulate) and args.simulate > 0):
        return _fail(f'--simulate must be > 0 s, received {args.simulate}')
    if args.steps_per_cycle < 2 or not (np.isfinite(args.cycles) and args.cycles > 0):
        return _fail('--steps-per-cycle must be >= 2 and --cycles > 0')
    interval = gait.period / args.steps_per_cycle
    per = max(1, int(np.ceil(interval / DEFAULT_DT - 1e-9)))  # steps of at most 1 ms
    steps = int(np.floor(args.cycles * args.steps_per_cycle + 1e-9)) + 1
    if (steps - 1) * interval > args.simulate + 1e-9:
        return _fail(
            f'--simulate {args.simulate:g} s is shorter than --cycles {args.cycles:g} '
            f'of the gait (T = {gait.period:g} s)'
        )
    try:
        check_request(args.points, steps)
        model = build_model({} if args.walls else {'walls': 0.0}, robot)
        result = simulate(
            gait,
            duration=args.simulate,
            dt=interval / per,
            model=model,
            record_dt=interval,
            pose=(*robot.tank.centre, 0.0),
        )
    except (KinematicsError, OfflineError) as exc:
        return _fail(str(exc))
    traj = result.trajectory
    keep = slice(traj.t.size - steps, traj.t.size)
    data = run_kinematics(traj, robot, args.points)
    data = {k: (v[keep] if k != 's' else v) for k, v in data.items()}
    head = header(gait, motion, robot, args, data)
    head.update(
        periodic=False,
        time_origin='t = 0 is the start of the simulated run: the fish at rest, straight, at '
        f'the tank centre heading +x, the gait starting from rest (b = m = 0); the '
        f'rows are the last {args.cycles:g} periods of {args.simulate:g} s',
        frames={
            **head['frames'],
            'tank': 'tank: x along the long side, y to the left, z up, origin at a corner '
            '(REP 103); the simulated fish (the N-link model of section III), '
            'x_tank, y_tank, vx_tank, vy_tank and tank_* arrays',
        },
        simulation={
            'duration_s': args.simulate,
            'dt_s': interval / per,
            'walls': bool(args.walls),
            'metrics': {
                k: result.metrics[k]
                for k in ('mean_speed_m_s', 'mean_yaw_rate_deg_s', 'turning_radius_m')
            },
        },
        midline=head['midline']
        .replace('joint points fitted to the curve of eq. 7', "simulated links' joint points")
        .replace(
            "; velocities are exact time derivatives (phi' jumps at sin(phi) = 0 when "
            'R != 1, so do the velocities there)',
            "; velocities of the simulator's state (rigid links)",
        ),
    )
    written = write(args.output, head, data, args.format, tank=True)
    print(
        f'{len(data["t"])} steps x {data["s"].size} points of a simulated {motion or "gait"}'
        f' on {robot.name} (last {args.cycles:g} periods of {args.simulate:g} s): '
        + ', '.join(str(p) for p in written)
    )
    return 0
