"""The `fish` command line: one umbrella for the suite's tools.

Each subcommand imports what it needs when it runs, so `fish --help` and the offline tools
work without ROS. `fish --help` and a subcommand's parse build only what they show: the
subcommand named on the command line gets its full parser, the others a line of help (see
:func:`build_parser`), so that building the parser imports no subcommand's modules.
"""

import argparse
import importlib
import sys

from fish_msgs_py import contract
from fish_msgs_py.gait import FIELDS, PRESETS
from fish_msgs_py.robot import shipped_robots

GAIT_HELP = (
    'a preset name (' + ', '.join(PRESETS) + ') or a YAML/JSON mapping such as '
    "'{motion: c_turn, frequency: 1.5}' or '{B: 3, R: 0.7}'. Keys: motion, "
    + ', '.join(FIELDS)
    + '.'
)

#: The subcommands in the order `fish --help` lists them, with the line it shows for each
#: (the full parser of each says the same: tests/fish_bringup/test_cli_lazy.py).
COMMANDS = {
    'gait': 'apply a gait atomically to the running cpg node',
    'pilot': 'give the running pilot a goal (goto, heading, path, stop, idle)',
    'estop': 'latch or release the e-stop',
    'up': 'start the whole fish (the orchestrator)',
    'bag': 'record, play and inspect rosbag2 bags (rosbags)',
    'track': 'track the head markers in a recorded bag or a video',
    'analyze': 'speed, yaw rate and turning radius of a run (Fig. 21)',
    'plot': 'figures of the model',
    'simulate': 'offline simulation of one fish (no ROS graph)',
    'sweep': 'parameter sweep, one fish per point in one batch (Fig. 22)',
    'fit': "fit the model's coefficients to measured swims (model identification)",
    'optimize': 'search gait fields for an objective on the (fitted) model',
    'kinematics': "a gait's body kinematics for a CFD solver (midline, outline)",
    'calibrate': 'calibrate the real camera (lens) and the tank (homography)',
    'velocity-map': "the gait of each (speed, yaw rate): a sweep on the model (cmd_vel's map)",
    'teleop': 'drive the fish from the keyboard (cmd_vel), with the measured speed live',
    'learn': 'train a learned pilot (PPO on the vectorised simulator; the learn extra)',
    'demo': 'the main job: the whole fish, end to end, on the simulator',
}
#: Every subcommand: build_parser's default.
ALL = tuple(COMMANDS)


def build_parser(commands=ALL):
    """The `fish` parser: each subcommand in ``commands`` is added by its ``_add_*``
    function, which sets the ``func`` that runs it (``main`` calls ``args.func(args)``); the
    others get only their line of help (enough for `fish --help` and for argparse to name
    the choices), without importing anything of theirs."""
    parser = argparse.ArgumentParser(
        prog='fish',
        description='Robotic fish suite: the general kinematic model (CPG + travelling wave) '
        'on ROS 2 Jazzy.',
        epilog='Nodes run as their own executables: fish-cpg, fish-sim, '
        'fish-servo-driver (and fish-servo-emulator for dry runs), fish-tracker, '
        'fish-pilot. '
        'Each takes --ros-args.',
    )
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name, text in COMMANDS.items():
        if name in commands:
            globals()[f'_add_{name.replace("-", "_")}'](sub)
        else:
            sub.add_parser(name, help=text)
    return parser


def _runs(target):
    """The ``func`` of a subcommand: ``'module:function'``, imported only when the command
    runs (so ``fish --help`` and each command load only what they use)."""

    def run(args):
        module, _, function = target.partition(':')
        return getattr(importlib.import_module(module), function)(args)

    run.target = target
    return run


def command_of(argv):
    """The subcommand ``argv`` names (its first word not an option), or None."""
    for word in argv:
        if not word.startswith('-'):
            return word if word in COMMANDS else None
    return None


def _add_gait(sub):
    """`fish gait`."""
    p = sub.add_parser(
        'gait',
        help=COMMANDS['gait'],
        description='Apply a gait to the running cpg node in one atomic parameter change. '
        'A preset fills every field it does not override; a mapping without '
        'a preset changes only the fields it names. Prints the resolved gait '
        'as YAML with its Table I motion class.',
        epilog='exit status: 0 applied, 1 refused (the reason is printed), 2 no cpg node '
        'answered.',
    )
    p.add_argument('gait', metavar='PRESET|YAML', nargs='?', help=GAIT_HELP)
    p.add_argument(
        '--file',
        metavar='FILE.yaml',
        help='the gait from a file: a mapping of gait keys, or a ROS parameter file '
        "of the cpg (fish optimize's best_gait.yaml)",
    )
    p.add_argument(
        '--timeout',
        type=float,
        default=10.0,
        help='seconds to wait for the cpg node (default: %(default)s)',
    )
    p.add_argument(
        '--node',
        default=f'{contract.NAMESPACE}/cpg',
        help='fully qualified name of the cpg node (default: %(default)s)',
    )
    p.set_defaults(func=_runs('fish_bringup.gait_client:main'))


def _add_pilot(sub):
    """`fish pilot` (its parser is pilot_client's)."""
    from fish_bringup.pilot_client import add_parser as add_pilot_parser

    add_pilot_parser(sub).set_defaults(func=_runs('fish_bringup.pilot_client:main'))


def _add_estop(sub):
    """`fish estop`."""
    p = sub.add_parser(
        'estop',
        help=COMMANDS['estop'],
        description='Publish the latched e-stop on /fish/estop. "on": the servo driver sends '
        'neutral at once and ignores joint targets, the sim holds the joints at '
        'zero; "off": they wait for new joint targets (nothing moves before).',
        epilog='exit status: 0 delivered, 2 nobody subscribes the e-stop.',
    )
    p.add_argument('state', choices=['on', 'off'])
    p.add_argument(
        '--timeout',
        type=float,
        default=10.0,
        help='seconds to wait for a subscriber (default: %(default)s)',
    )
    p.set_defaults(func=_runs('fish_bringup.estop_client:main'))


def _add_up(sub):
    """`fish up`."""
    p = sub.add_parser(
        'up',
        help=COMMANDS['up'],
        description='Start the nodes of a system description as supervised processes: the '
        'cpg, the tracker, the pilot and the backend (sim: fish-sim and its virtual camera, '
        'fish-sim-camera; '
        'hardware: fish-servo-driver). Says "ready" once every node is in the '
        'graph, forwards their logs, respawns a node that dies (at most 5 times a '
        'minute), and stops everything on Ctrl-C, SIGTERM or after --duration.',
        epilog='examples: fish up; fish up --record runs/today --duration 60; fish up '
        '--backend hardware --port /dev/ttyACM0; fish up --backend hardware --port '
        'emulator (a dry run); fish up --nodes tracker (the camera PC of a two-host '
        'rig, with --network).',
    )
    p.add_argument(
        '--backend',
        choices=['sim', 'hardware'],
        default='sim',
        help='sim (default) or hardware: the only difference',
    )
    p.add_argument(
        '--params',
        metavar='FILE',
        help='system description YAML (default: fish_bringup/config/system.yaml)',
    )
    p.add_argument('--record', metavar='DIR', help='record every topic into a new bag')
    p.add_argument(
        '--split-seconds',
        type=float,
        default=10.0,
        help='length of the files of the recorded bag, s (default %(default)s)',
    )
    p.add_argument(
        '--record-exclude',
        nargs='+',
        metavar='TOPIC',
        default=[],
        help='topics not to record (e.g. /camera/image_raw: 28 MB/s at 640x480)',
    )
    p.add_argument('--storage', choices=['mcap', 'sqlite3'], default='mcap')
    p.add_argument(
        '--duration', type=float, default=None, metavar='S', help='stop after S seconds of ready'
    )
    p.add_argument(
        '--domain-id',
        type=int,
        default=None,
        help="ROS_DOMAIN_ID of the run (default: the environment's, else 0)",
    )
    p.add_argument(
        '--network',
        action='store_true',
        help='discover beyond this host (default: this host only); with '
        '--foxglove the bridge listens on every interface too',
    )
    p.add_argument(
        '--foxglove',
        nargs='?',
        type=int,
        const=8765,
        default=None,
        metavar='PORT',
        help='also start fish-foxglove, the Foxglove/Lichtblick bridge, on PORT '
        '(default 8765; localhost only unless --network)',
    )
    p.add_argument('--nodes', metavar='A,B', help='start only these nodes of the system')
    p.add_argument(
        '--without',
        metavar='A,B',
        help='leave these nodes of the system out, e.g. --without sim_camera (no camera '
        'frames; the pilot then needs pose_source odom) or --without pilot',
    )
    p.add_argument(
        '--port',
        metavar='PATH|emulator',
        help='hardware: the servo board\'s port, or "emulator" for a board '
        'emulator on a pseudo-terminal',
    )
    p.add_argument(
        '--camera',
        metavar='SOURCE',
        help='hardware: also start fish-camera on SOURCE (/dev/video0 or an index, a video '
        'file, an rtsp:// or http:// URL); its settings: --set camera.width=1280 ...',
    )
    p.add_argument(
        '--protocol',
        choices=['maestro', 'maestro_pololu', 'ssc32'],
        default=None,
        help="hardware: the board protocol (default: the params file's, maestro)",
    )
    p.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='NODE.PARAM=VALUE',
        help='override a parameter of one node, e.g. --set sim_camera.camera_rate=15.0 '
        '(repeatable)',
    )
    p.add_argument(
        '--ready-timeout',
        type=float,
        default=30.0,
        help='seconds to wait for every node (default %(default)s); while the '
        'sim compiles its numba kernels (a first start after an install), '
        'until that is done',
    )
    p.add_argument(
        '--robot',
        metavar='FILE|NAME',
        default=None,
        help='robot description given to every node (a YAML file, or a shipped '
        'one: prototype, eel; default: the prototype)',
    )
    p.add_argument(
        '--real-time-factor',
        type=float,
        default=None,
        metavar='F',
        help='sim: run F simulated seconds per wall second, every node on the '
        "sim's /clock (use_sim_time); the virtual camera and the tracker "
        'then work F times as hard (default: real time)',
    )
    p.set_defaults(func=_runs('fish_bringup.orchestrator:up_main'))


def _add_bag(sub):
    """`fish bag` and its actions."""
    p = sub.add_parser(
        'bag',
        help=COMMANDS['bag'],
        description='rosbag2 bags (version 9, MCAP or sqlite3) through '
        'rosbags; stock ros2 bag and Foxglove read them.',
    )
    bag_sub = p.add_subparsers(dest='what', metavar='ACTION', required=True)
    b = bag_sub.add_parser(
        'record',
        help='record topics into a new bag',
        description='Record the wire bytes of topics (every topic but /rosout and '
        '/parameter_events unless --topics), with the QoS each publisher offers. '
        'New topics are picked up every 0.5 s. SIGINT or SIGTERM closes the bag.',
        epilog='With --split-seconds the bag is split as rosbag2 splits it: storage files '
        'DIR_0.mcap, DIR_1.mcap, ... listed in one metadata.yaml that is rewritten as '
        'each file closes, so a hard kill loses at most the file being written.',
    )
    b.add_argument('directory', metavar='DIR', help='the bag to create (must not exist)')
    group = b.add_mutually_exclusive_group()
    group.add_argument('--topics', nargs='+', metavar='TOPIC', help='topics to record')
    group.add_argument('--all', action='store_true', help='every topic (the default)')
    b.add_argument('--exclude', nargs='+', metavar='TOPIC', help='topics not to record')
    b.add_argument(
        '--storage',
        choices=['mcap', 'sqlite3'],
        default='mcap',
        help='storage plugin (default: %(default)s, as Jazzy)',
    )
    b.add_argument(
        '--split-seconds',
        type=float,
        default=0.0,
        metavar='S',
        help='close a storage file of the bag every S seconds (default: one file)',
    )
    b.set_defaults(func=_runs('fish_bringup.bag_record_play:record_main'))
    b = bag_sub.add_parser(
        'play',
        help='republish a bag with its recorded timing',
        description='Republish the recorded bytes of a bag (or a '
        'directory of parts) with the recorded timing and '
        "each topic's recorded QoS.",
    )
    b.add_argument('directory', metavar='DIR')
    b.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1)')
    b.add_argument('--loop', action='store_true', help='play again and again until Ctrl-C')
    b.add_argument('--clock', action='store_true', help='publish /clock with the bag time')
    b.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics')
    b.add_argument(
        '--wait',
        type=float,
        default=2.0,
        help='seconds to wait for subscribers before playing (default 2)',
    )
    b.set_defaults(func=_runs('fish_bringup.bag_record_play:play_main'))
    b = bag_sub.add_parser('info', help='topics, types, counts and duration of a bag')
    b.add_argument('directory', metavar='DIR')
    b.add_argument('--json', action='store_true', help='print as JSON')
    b.set_defaults(func=_runs('fish_bringup.bag_record_play:info_main'))


def _add_track(sub):
    """`fish track`."""
    p = sub.add_parser(
        'track',
        help=COMMANDS['track'],
        description='Run the tracker offline over every frame of a rosbag2 bag (its '
        '/camera/image_raw; rosbags, no ROS graph needed) or of a video file '
        '(needs opencv-python-headless) and write the head track as CSV '
        '(t, found, x, y, yaw, vx, vy, yaw_rate, confidence); with --body-markers '
        'also the measured joint angles, one column per joint of the robot '
        "(joint_1 .. joint_n, rad, the contract's sign: positive swings the tail "
        "to the fish's right; nan where not measured), for fish analyze --midline.",
    )
    p.add_argument('source', metavar='VIDEO|BAG')
    p.add_argument('--output', '-o', required=True, metavar='CSV')
    p.add_argument(
        '--topic',
        default=contract.TOPIC_IMAGE,
        help='image topic in the bag (default: %(default)s)',
    )
    _add_robot_argument(p)
    from fish_tracker.body import BODY_MARKERS_HELP, BODY_PARAMETERS

    g = p.add_argument_group("body markers (as the tracker node's parameters of these names)")
    g.add_argument(
        '--body-markers', type=int, default=0, metavar='N', help=BODY_MARKERS_HELP + '; default 0'
    )
    for name, (default, text, (low, high)) in BODY_PARAMETERS.items():
        g.add_argument(
            '--' + name.replace('_', '-'),
            type=float,
            default=None,
            metavar='VALUE',
            help=f'{text}; {low:g} .. {high:g}, default {default:g}',
        )
    p.set_defaults(func=_runs('fish_bringup.track_cli:track'))


def _add_analyze(sub):
    """`fish analyze`."""
    p = sub.add_parser(
        'analyze',
        help=COMMANDS['analyze'],
        description='Per swimming cycle and overall: linear speed, yaw rate and turning '
        'radius of the head, from a bag (its /fish/head_pose, else its images '
        'tracked, else /fish/odom) or a track CSV; writes analysis.json and '
        "track.png (the path and speed/yaw rate over time, like the paper's Fig. "
        '21; with the odom path underneath when the bag has both). For '
        'biologists: the tail-beat amplitude from the body markers (a track CSV '
        "of fish track --body-markers, a bag's /fish/measured_joint_states), the "
        'Strouhal number and the slip ratio (the gait: --gait for a CSV, a '
        "bag's /fish/gait); what the data lack is reported absent with the reason.",
    )
    p.add_argument('source', metavar='BAG|CSV')
    p.add_argument(
        '--period',
        type=float,
        default=None,
        help="swimming period, s (default: the bag's gait, else 1 s)",
    )
    p.add_argument('--topic', default=None, help='pose topic of the bag to analyse')
    p.add_argument('--output', '-o', default='analysis', help='folder (default %(default)s)')
    p.add_argument('--json', action='store_true', help='print the overall metrics as JSON')
    g = p.add_argument_group(
        'midline (the measured body against the commanded one, like Fig. 18: a bag, or a '
        'track CSV of fish track --body-markers with --gait)'
    )
    g.add_argument(
        '--midline',
        action='store_true',
        help='compare the measured joint angles with the commanded ones (a bag: its '
        "recorded joint targets; a track CSV: --gait's steady cycle, its phase "
        'fitted): per joint the lag, amplitude ratio and RMS error, and the '
        'midlines at --phases phases of a cycle of each motion; writes '
        'midline.json and midline.png',
    )
    g.add_argument(
        '--measured',
        metavar='TOPIC',
        default=None,
        help="a bag's measured JointState topic (default: "
        '/fish/measured_joint_states when the bag has it, else '
        '/fish/joint_states)',
    )
    g.add_argument(
        '--gait',
        metavar='PRESET|YAML|FILE',
        default=None,
        help='a track CSV: the gait the fish swam (its commanded angles are this '
        "gait's steady cycle from the generator; the time offset that fits "
        'them best is reported, and the lags are from the joint that lags '
        'least): ' + GAIT_HELP + ' Or a YAML file of them (as fish gait '
        '--file takes). A bag needs none: its joint targets are recorded. '
        "Without --midline, a track CSV's gait sets the period and the wave "
        'number of the Strouhal number and the slip ratio',
    )
    g.add_argument(
        '--frequency',
        type=float,
        default=None,
        metavar='HZ',
        help="a track CSV: the frequency the fish swam at, in place of the gait's",
    )
    g.add_argument('--phases', type=int, default=8, help='phases per cycle (default 8)')
    g.add_argument(
        '--cycles',
        type=int,
        default=3,
        help='the last N whole cycles of each motion are compared (default 3)',
    )
    _add_robot_argument(p)
    p.set_defaults(func=_runs('fish_bringup.track_cli:analyze'))


def _add_plot(sub):
    """`fish plot` and its actions."""
    p = sub.add_parser(
        'plot', help=COMMANDS['plot'], description='Figures of the kinematic model.'
    )
    plot_sub = p.add_subparsers(dest='what', metavar='WHAT', required=True)
    pc = plot_sub.add_parser(
        'curve',
        help="the body curve over one cycle (the paper's Figs. 1-7)",
        description='The midline h(x, t) at U frames of one steady cycle with the fitted '
        'joints, and h_end over time with the bound H (eqs. 7-9, 43).',
    )
    pc.add_argument('gait', metavar='PRESET|YAML', help=GAIT_HELP)
    pc.add_argument('--output', '-o', help='PNG to write (default: curve_<name>.png)')
    pc.add_argument('--frames', type=int, default=20, help='U, frames per cycle (default 20)')
    _add_robot_argument(pc)
    pc.set_defaults(func=_run_plot_curve)


def _run_plot_curve(args):
    from fish_bringup.plotting import plot_body_curve

    gait, name = _resolve_gait(args.gait)
    if args.frames < 2:
        raise SystemExit('fish: --frames must be at least 2')
    from fish_msgs_py.robot import RobotError, load_robot

    try:
        robot = load_robot(args.robot)
    except RobotError as exc:
        raise SystemExit(f'fish: {exc}') from None
    output = args.output or f'curve_{name or "custom"}.png'
    print(plot_body_curve(gait, output, title=name, frames=args.frames, robot=robot))
    return 0


def _add_simulate(sub):
    """`fish simulate`."""
    p = sub.add_parser(
        'simulate',
        help=COMMANDS['simulate'],
        description='Simulate the N-link hydrodynamic fish of the paper (section III) '
        'driven by a gait through the real gait generator, from rest at the '
        "centre of the robot's tank (the prototype's: 3 x 2 m), whose walls stop "
        'it (--set walls=false: open water). Writes trajectory.csv, metrics.json '
        'and trajectory.png into --output.',
        epilog='metrics (over the whole cycles of the last half, those before the first wall '
        'contact; metrics_window says which and why, and an empty one leaves the '
        'metrics null with the reason, exit 0): mean_speed_m_s, '
        'mean_yaw_rate_deg_s (CCW +), turning_radius_m (null when straight), '
        'mean_forward_speed_m_s, angular_impulse_per_cycle_N_m_s, duration_s, '
        'wall_time_s; over the whole run: wall_contacts (a link going from free to '
        "touching the tank's walls counts one), servo_speed_limited_share (the share "
        'of the steps the busiest servo spent at its speed limit). Model parameters '
        'for --set: ' + _MODEL_PARAMETERS_PLACE,
        formatter_class=_ModelParametersFormatter,
    )
    p.add_argument('--gait', metavar='PRESET|YAML', help=GAIT_HELP)
    p.add_argument(
        '--joint-targets',
        metavar='CSV',
        help='replay joint targets from a CSV (t,joint_1..joint_5, s and rad) instead of a gait',
    )
    p.add_argument(
        '--from-bag',
        metavar='DIR',
        help="replay a recorded run's /fish/joint_targets from its starting pose "
        'and lay the simulated path over its head_pose (or odom): replay.png, '
        'replay.json',
    )
    p.add_argument('--duration', type=float, default=20.0, help='s (default %(default)s)')
    p.add_argument(
        '--switch',
        action='append',
        default=[],
        metavar='T=GAIT',
        help="apply another gait command at T s, e.g. --switch '4={B: 3, R: 0.7}' (repeatable)",
    )
    _add_run_arguments(p, 'sim_output')
    p.add_argument(
        '--period',
        type=float,
        default=None,
        help="swimming period for the metrics, s (default: the gait's; 1 s for --joint-targets)",
    )
    p.add_argument('--json', action='store_true', help='print the metrics as one JSON object')
    p.add_argument(
        '--plot',
        action=argparse.BooleanOptionalAction,
        default=None,
        help='draw trajectory.png (default: yes, but not with --json, where the '
        'plot would be most of the wall time)',
    )
    _add_pilot_arguments(p)
    p.set_defaults(func=_runs('fish_bringup.offline_cli:simulate'))


def _add_sweep(sub):
    """`fish sweep`."""
    p = sub.add_parser(
        'sweep',
        help=COMMANDS['sweep'],
        description='Sweep gait fields or model parameters; every point is one fish of '
        'one batched run over all cores. Writes sweep.csv and sweep.png. '
        'Several --vary are swept one at a time around the base gait (as in '
        'Fig. 22), or as a full grid with --grid.',
        epilog='example (Fig. 22): fish sweep --gait small_radius_turn --vary B=6:10:9 '
        '--vary R=6:10:9',
    )
    p.add_argument(
        '--gait', metavar='PRESET|YAML', help=GAIT_HELP + ' (required, except with --pilot)'
    )
    p.add_argument(
        '--vary',
        action='append',
        required=True,
        metavar='NAME=START:STOP:COUNT',
        help='a gait field or model parameter and its values (repeatable); with '
        '--pilot, a pilot setting (e.g. kp=4:20:5)',
    )
    p.add_argument('--grid', action='store_true', help='sweep the product of all --vary')
    p.add_argument('--duration', type=float, default=20.0, help='s (default %(default)s)')
    _add_run_arguments(p, 'sweep_output')
    _add_scheduler_arguments(p, 'the sweep points')
    _add_pilot_arguments(p)
    p.set_defaults(func=_runs('fish_bringup.offline_cli:sweep'))


def _add_fit(sub):
    """`fish fit`."""
    p = sub.add_parser(
        'fit',
        help=COMMANDS['fit'],
        description='Fit model parameters (--free) so that the simulated swims match the '
        'measured ones: every evaluation is one batched run of all the measured '
        'cases, compared by relative error of their metrics (speed, yaw rate, '
        'turning radius), searched in log space within bounds. Writes model.yaml '
        '(a ROS parameter file for fish-sim, and fish simulate --model), fit.json '
        '(the fitted values, uncertainties, correlations, every measurement before '
        'and after) and fit.png. The cases swim in open water unless --set '
        'walls=1.',
        epilog='measurements: a metrics table CSV (columns gait, frequency, any of '
        'mean_speed_m_s, mean_yaw_rate_deg_s, turning_radius_m; optional weight, '
        'duration_s, label), a bag (joint targets and head_pose, from fish up '
        '--record), or a fish track CSV with its gait: track.csv=cruising_turn. '
        'example: fish fit runs.csv --free C_D --free C_f=0.005:0.3 -o fit',
    )
    p.add_argument(
        'measurements',
        nargs='+',
        metavar='MEASUREMENT',
        help='a metrics CSV, a bag, or TRACK.csv=GAIT (repeatable, mixed)',
    )
    p.add_argument(
        '--free',
        action='append',
        required=True,
        metavar='NAME[=LO:HI]',
        help='a parameter to fit (repeatable): C_f C_D C_M C_A K_p K_d '
        'servo_max_speed_rad_s servo_max_torque_N_m servo_deadband_rad, and per '
        'link mass_kg.LINK height_m.LINK width_m.LINK (e.g. mass_kg.tail: '
        'written to robot.yaml); default bounds: a tenth to ten times the start',
    )
    p.add_argument(
        '--method',
        choices=['lsq', 'cmaes'],
        default='lsq',
        help='weighted least squares (scipy, default) or CMA-ES (cma)',
    )
    p.add_argument(
        '--evaluations',
        type=int,
        default=200,
        metavar='N',
        help='parameter sets simulated at most (default %(default)s)',
    )
    p.add_argument('--seed', type=int, default=1, help='seed of CMA-ES (default 1)')
    _add_run_arguments(p, 'fit_output')
    _add_scheduler_arguments(
        p, "each evaluation's cases (the Jacobian's columns, a CMA-ES population)"
    )
    p.set_defaults(func=_runs('fish_bringup.fit_cli:main'))


def _add_optimize(sub):
    """`fish optimize`."""
    p = sub.add_parser(
        'optimize',
        help=COMMANDS['optimize'],
        description='CMA-ES over gait fields (--vary) for an objective of the simulated swim, '
        'one batched run per population, simulated as fish simulate does (open '
        'water unless --set walls=1). Candidates whose joint targets leave the '
        "joint angle limits or outrun the servos' speed limits (the servo "
        "driver's calibration, --calibration) are infeasible, so what is found "
        "runs on the fish. Writes best_gait.yaml (fish gait --file, the cpg's "
        '--params-file, fish simulate --gait), optimize.json and optimize.png.',
        epilog='objectives: speed, abs_yaw_rate (maximised), turning_radius, '
        'cost_of_transport (minimised), or a target NAME=VALUE (e.g. '
        'turning_radius_m=0.3). example: fish optimize --gait cruising_straight '
        '--vary M=1:6 --vary k=1:6 --vary c1=0:0.2 --vary c2=0:0.3 --objective speed',
    )
    p.add_argument(
        '--gait',
        required=True,
        metavar='PRESET|YAML|FILE',
        help='the base gait (the fields not varied)',
    )
    p.add_argument(
        '--vary',
        action='append',
        required=True,
        metavar='NAME=LO:HI',
        help='a gait field and its bounds (repeatable): M B R k frequency c0 c1 c2 driven_joints',
    )
    p.add_argument(
        '--objective', default='speed', help='what to optimise (default %(default)s; see below)'
    )
    p.add_argument(
        '--calibration',
        metavar='FILE',
        help="the servo driver's calibration (joint angle and speed limits; "
        'default: its defaults, +-1.2 rad and 20 rad/s)',
    )
    p.add_argument(
        '--duration',
        type=float,
        default=12.0,
        help='s simulated per candidate (default %(default)s)',
    )
    p.add_argument(
        '--evaluations',
        type=int,
        default=400,
        metavar='N',
        help='candidates simulated at most (default %(default)s)',
    )
    p.add_argument('--seed', type=int, default=1, help='seed of CMA-ES (default 1)')
    _add_run_arguments(p, 'optimize_output')
    _add_scheduler_arguments(p, 'the candidates of each CMA-ES population')
    p.set_defaults(func=_runs('fish_bringup.optimize_cli:main'))


def _add_kinematics(sub):
    """`fish kinematics` (its parser is kinematics_cli's)."""
    from fish_bringup.kinematics_cli import add_parser as add_kinematics_parser

    add_kinematics_parser(sub, GAIT_HELP, _add_robot_argument).set_defaults(
        func=_runs('fish_bringup.kinematics_cli:main')
    )


def _add_calibrate(sub):
    """`fish calibrate camera` and `fish calibrate tank`."""
    from fish_bringup.calibrate_cli import add_parser as add_calibrate_parser

    add_calibrate_parser(sub, COMMANDS['calibrate'])


def _add_velocity_map(sub):
    """`fish velocity-map`."""
    p = sub.add_parser(
        'velocity-map',
        help=COMMANDS['velocity-map'],
        description="The pilot's velocity map: every gait of a grid of frequency and offset "
        'B (the cruising gait otherwise) swims in open water in one batched run of the '
        'simulator; its steady forward speed and yaw rate are measured. Writes the map '
        '(YAML: give it to fish-pilot as -p velocity_map:=FILE) and a plot of the reachable '
        'set beside it (.png).',
        epilog='example: fish velocity-map --model fit/model.yaml -o velocity_map.yaml',
    )
    _add_robot_argument(p)
    p.add_argument(
        '--model',
        metavar='FILE',
        help="model parameters from a ROS parameter file (fish fit's model.yaml); "
        "--set overrides them (default: the robot file's model)",
    )
    p.add_argument(
        '--set', action='append', default=[], metavar='NAME=VALUE', help='a model parameter'
    )
    p.add_argument(
        '--frequency',
        default='0.4:2.0:9',
        metavar='LO:HI:COUNT',
        help='the grid of frequencies, Hz (default %(default)s)',
    )
    p.add_argument(
        '--B',
        dest='offsets',
        default='-4:4:9',
        metavar='LO:HI:COUNT',
        help='the grid of offsets B (default %(default)s; a negative start as --B=-4:4:9)',
    )
    p.add_argument('--duration', type=float, default=16.0, help='s per gait (default %(default)s)')
    p.add_argument('--output', '-o', default='velocity_map.yaml', help='the map (YAML)')
    p.add_argument('--no-plot', action='store_true', help='write no .png')
    p.set_defaults(func=_run_velocity_map)


def _run_velocity_map(args):
    from fish_bringup.velocity_cli import velocity_map

    return velocity_map(args, args.argv)


def _add_teleop(sub):
    """`fish teleop`."""
    from fish_bringup.teleop_keys import KEY_HELP

    p = sub.add_parser(
        'teleop',
        help=COMMANDS['teleop'],
        description='Drive the fish from the keyboard: publishes geometry_msgs/Twist on '
        '/fish/cmd_vel at 10 Hz while a key is held (the pilot swims the velocity and '
        'brings the fish to rest cmd_vel_timeout after the last), and shows the commanded '
        'and the measured speed and yaw rate.',
        epilog=KEY_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        '--speed', type=float, default=0.15, help='forward speed of a key, m/s (%(default)s)'
    )
    p.add_argument(
        '--turn', type=float, default=0.2, help='yaw rate of a key, rad/s (%(default)s)'
    )
    p.add_argument(
        '--rate', type=float, default=10.0, help='cmd_vel while a key holds, Hz (%(default)s)'
    )
    p.add_argument(
        '--key-timeout',
        type=float,
        default=0.6,
        help='a key counts as held this long after its last repeat, s (%(default)s)',
    )
    p.add_argument('--namespace', default=contract.NAMESPACE, help='(default %(default)s)')
    p.set_defaults(func=_runs('fish_bringup.teleop:main'))


def _add_learn(sub):
    """`fish learn`."""
    p = sub.add_parser(
        'learn',
        help=COMMANDS['learn'],
        description='Train a policy for the pilot (controller: learned) with PPO '
        '(stable-baselines3, torch on one CPU thread) on the gymnasium environment of TASK, '
        'N fish stepped in one batched simulator. Writes policy.npz (plain arrays: the '
        "MLP's weights and the observation normalisation), card.json (task, seed, steps, "
        'wall time, final success rate), curve.csv and learning_curve.png.',
        epilog='tasks: goto (FishGoto-v0), heading (FishHeading-v0), path (FishPath-v0). '
        'example: fish learn goto --steps 300000 -o runs/goto; then fish-pilot --ros-args '
        '-p controller:=learned -p policy_file:=runs/goto/policy.npz',
    )
    p.add_argument('task', metavar='TASK', help='goto, heading or path')
    p.add_argument(
        '--steps', type=int, default=200000, help='environment steps (default %(default)s)'
    )
    p.add_argument('--seed', type=int, default=0, help='seed (default %(default)s)')
    p.add_argument(
        '--envs', type=int, default=16, metavar='N', help='fish per batch (default %(default)s)'
    )
    p.add_argument(
        '--eval-episodes',
        type=int,
        default=50,
        metavar='N',
        help='seeded episodes of the final success rate (default %(default)s; 0: none)',
    )
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    _add_robot_argument(p)
    p.add_argument('-o', '--output', required=True, metavar='DIR', help='output directory')
    p.set_defaults(func=_run_learn)


def _run_learn(args):
    from fish_bringup import learn_cli

    return learn_cli.main(args)


def _add_demo(sub):
    """`fish demo`."""
    p = sub.add_parser(
        'demo',
        help=COMMANDS['demo'],
        description='Plot the body curves of the five presets; start `fish up` with the sim '
        'backend (cpg, sim with its virtual camera, tracker) recording a bag; '
        'swim a scripted sequence (cruising_straight, cruising_turn, c_turn, '
        's_turn) with gait commands; read the bag back and plot the path (odom '
        'against the tracked head), the joints and the switches; replay the '
        'recorded joint targets through the offline simulator; then the '
        "paper's S-turn switch and the Fig. 22 sweep offline.",
    )
    p.add_argument(
        '--output',
        '-o',
        default='demo_output',
        help='folder for the bag and the figures (default: %(default)s)',
    )
    p.add_argument(
        '--duration', type=float, default=27.0, help='seconds of live run (default: %(default)s)'
    )
    p.set_defaults(func=_run_demo)


def _run_demo(args):
    from fish_bringup import demo

    return demo.run(args.output, args.duration)


def _add_robot_argument(p):
    p.add_argument(
        '--robot',
        metavar='FILE|NAME',
        default=None,
        help='robot description (a YAML file, or a shipped one: '
        + ', '.join(shipped_robots())
        + '; default: the prototype)',
    )


def _add_run_arguments(p, output):
    """The options `fish simulate` and `fish sweep` share."""
    _add_robot_argument(p)
    p.add_argument(
        '--model',
        metavar='FILE',
        help="model parameters from a ROS parameter file (fish fit's model.yaml, "
        "or fish-sim's own); --set overrides them",
    )
    p.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help="a model parameter (repeatable), e.g. --set C_D=0.3, or a link's "
        "mass or semi-axis in place of the robot file's, e.g. "
        '--set mass_kg.tail=0.02',
    )
    p.add_argument('--dt', type=float, default=None, help='integration step, s (default 1 ms)')
    p.add_argument('--output', '-o', default=output, help='folder (default %(default)s)')
    p.add_argument(
        '--backend',
        default='auto',
        choices=['auto', 'numba', 'numpy'],
        help='simulator backend (default: numba when installed)',
    )


def _add_scheduler_arguments(p, what):
    """`--scheduler` and `--workers` of the batched commands (sweep, fit, optimize)."""
    p.add_argument(
        '--scheduler',
        metavar='serial|processes|threads|tcp://HOST:PORT',
        default=None,
        help=f'where {what} are simulated: serial (default: in this process, numba '
        'over all cores), processes (a local Dask cluster of --workers '
        'processes), threads (one process, --workers threads), or the address '
        'of a running Dask scheduler; the results are the same (docs: guides/'
        'calibrate.md, "Scale out on Dask")',
    )
    p.add_argument(
        '--workers',
        type=int,
        default=None,
        metavar='N',
        help='workers of a local Dask cluster (alone: --scheduler processes; default: the cores)',
    )


def _model_parameters():
    from fish_dynamics_sim.model import MODEL_PARAMETERS

    return MODEL_PARAMETERS


#: Where `fish simulate --help` lists the model parameters: filled only when the help is
#: shown (they live in fish_dynamics_sim.offline, which imports the simulator and numba).
_MODEL_PARAMETERS_PLACE = '<model parameters>'


class _ModelParametersFormatter(argparse.HelpFormatter):
    """Fills the model parameters into a help text as it is shown."""

    def _format_text(self, text):
        if _MODEL_PARAMETERS_PLACE in text:
            text = text.replace(
                _MODEL_PARAMETERS_PLACE,
                ', '.join(f'{k} ({v})' for k, v in _model_parameters().items()),
            )
        return super()._format_text(text)


def _add_pilot_arguments(p):
    g = p.add_argument_group(
        'closed loop (the pilot core in the loop, fed from the simulated head pose)'
    )
    g.add_argument(
        '--pilot',
        metavar='REQUEST|FILE.yaml',
        help="a pilot request ('goto 2.5 1.5', 'heading 90', 'path X1 Y1 X2 Y2 ... "
        "[loop]') or a path file (waypoints: [[x, y], ...], loop: true); "
        'writes pilot.png and the pilot figures into metrics.json. '
        '--gait is then the gait before the first command (default: at rest)',
    )
    g.add_argument(
        '--pilot-set',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='a pilot setting (fish-pilot --help lists them), e.g. --pilot-set kp=8 (repeatable)',
    )
    g.add_argument(
        '--pose',
        nargs=3,
        type=float,
        metavar=('X', 'Y', 'YAW'),
        help="start pose of fish_head (m, m, rad; default: the tank's centre, +x)",
    )
    g.add_argument(
        '--camera-noise',
        type=float,
        default=0.0,
        metavar='M',
        help='sigma of the camera position noise, m (yaw: M / 0.04 rad)',
    )
    g.add_argument(
        '--camera-delay',
        type=float,
        default=0.0,
        metavar='S',
        help="delay from a frame's stamp to its pose at the pilot, s",
    )
    g.add_argument(
        '--camera-rate',
        type=float,
        default=30.0,
        metavar='HZ',
        help='camera frames per second (default %(default)s)',
    )


def _resolve_gait(text):
    from fish_msgs_py.errors import GaitCommandError
    from fish_msgs_py.gait import GaitCommand

    try:
        command = GaitCommand.parse(text)
    except GaitCommandError as exc:
        raise SystemExit(f'fish: bad gait: {exc}') from None
    return command.resolve(), command.motion


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    command = command_of(argv)
    args = build_parser((command,) if command else ()).parse_args(argv)
    args.argv = argv  # the command as given (fish velocity-map writes it into its file)
    return args.func(args)


if __name__ == '__main__':
    sys.exit(main())
