"""`fish pilot ...`: give the running pilot a goal and wait for its state to confirm it.

Every request goes as text on ``pilot/command`` (``goto X Y``, ``heading DEG``, ``path X1 Y1
... [loop]``, ``stop``, ``idle``); the pilot echoes it in its latched ``pilot/state`` with
``accepted`` or ``refused`` and the reason, which is what this waits for. ``--wait`` then
follows the state until the goal is reached (exit 0) or given up (exit 1).
"""

import math
import sys
import time

import yaml

from fish_bringup.errors import BringupError
from fish_msgs_py import contract

EXIT_OK = 0
EXIT_REFUSED = 1  # refused, failed or superseded
EXIT_UNREACHABLE = 2
EXIT_TIMEOUT = 3


class PilotClientError(BringupError, RuntimeError):
    """No pilot answered."""


class PilotClient:
    """A private rclpy context with the pilot's state subscribed and a command publisher."""

    def __init__(self, namespace=contract.NAMESPACE, timeout=10.0):
        from fish_msgs_py.dds import use_suite_profile

        use_suite_profile()
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String

        from fish_msgs_py import qos

        self.rclpy = rclpy
        self.String = String
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(
            'fish_pilot_client',
            namespace=namespace,
            context=self.context,
            start_parameter_services=False,
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.states = []
        qos.subscription(self.node, contract.TOPIC_PILOT_STATE, self._on_state)
        self.pub = qos.publisher(self.node, contract.TOPIC_PILOT_COMMAND)
        self.namespace = namespace
        self.timeout = timeout

    def _on_state(self, msg):
        try:
            state = yaml.safe_load(msg.data)
        except yaml.YAMLError:
            return
        if isinstance(state, dict):
            self.states.append(state)

    @property
    def state(self):
        return self.states[-1] if self.states else None

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while True:
            if predicate():
                return True
            if time.monotonic() >= deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)

    def connect(self):
        """Wait for the pilot's latched state and for the command topic to be matched."""
        ok = self.spin_until(
            lambda: self.state is not None and self.pub.get_subscription_count() > 0, self.timeout
        )
        if not ok:
            raise PilotClientError(
                f'no pilot answered on {self.namespace}/{contract.TOPIC_PILOT_STATE} within '
                f'{self.timeout:g} s: start it with `fish up` (or `fish-pilot`), and check '
                'that ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE match'
            )
        return self.state

    def send(self, text):
        """Send ``text``; returns the pilot's state that answers it (accepted or refused)."""
        count = self.connect()['request']['count']
        self.pub.publish(self.String(data=text))

        def answered():
            s = self.state
            return s['request']['count'] > count and s['request']['text'] == text

        if not self.spin_until(answered, self.timeout):
            raise PilotClientError(f'the pilot did not answer {text!r} within {self.timeout:g} s')
        return self.state

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def request_text(args):
    """The pilot command of ``fish pilot`` arguments (a path file read and checked here)."""
    if args.what == 'goto':
        return f'goto {args.x:.10g} {args.y:.10g}' + (' hold' if args.hold else '')
    if args.what == 'heading':
        return f'heading {args.degrees:.10g}'
    if args.what == 'path':
        from fish_pilot.errors import PilotError
        from fish_pilot.pilot import load_path

        try:
            points, loop = load_path(args.file)
        except PilotError as exc:
            raise SystemExit(f'fish pilot: {exc}') from None
        loop = loop or args.loop
        words = ' '.join(f'{x:.10g} {y:.10g}' for x, y in points)
        return f'path {words}' + (' loop' if loop else '')
    return args.what


def _print_state(state, stream=sys.stdout):
    print(yaml.safe_dump(state, sort_keys=False), end='', file=stream, flush=True)


def _summary(state):
    bits = [f'{state["mode"]}: {state["status"]}']
    if state.get('distance_to_go_m') is not None:
        bits.append(f'{state["distance_to_go_m"]:.2f} m to go')
    if state.get('cross_track_m') is not None:
        bits.append(f'cross-track {state["cross_track_m"]:+.3f} m')
    if state.get('heading_deg') is not None:
        bits.append(f'heading {state["heading_deg"]:.0f} deg')
    if state.get('reason'):
        bits.append(state['reason'])
    return ', '.join(bits)


def _done(state, count, tolerance_deg):
    """(finished, exit code) of a --wait for the request accepted as number ``count``."""
    if state['request']['count'] != count and state['request']['result'] == 'accepted':
        return True, EXIT_REFUSED  # another request took over (a refused one changes nothing)
    status = state['status']
    if status == 'failed':
        return True, EXIT_REFUSED
    if state['mode'] == 'heading':
        h, goal = state.get('heading_deg'), state.get('heading_goal_deg')
        if (
            h is not None
            and goal is not None
            and state['pose'] == 'ok'
            and abs((h - goal + 180.0) % 360.0 - 180.0) <= tolerance_deg
            and not state['turning']
        ):
            return True, EXIT_OK
        return False, None
    if state['mode'] == 'path' and state.get('loop'):
        return (state.get('laps', 0) >= 1), EXIT_OK
    if status in ('reached', 'holding'):
        return True, EXIT_OK
    return state['mode'] in ('idle', 'stop'), EXIT_OK


def main(args):
    """Run ``fish pilot`` with parsed arguments; returns the exit code."""
    try:
        client = PilotClient(timeout=args.timeout)
    except Exception as exc:  # rclpy missing or no network
        print(f'fish pilot: {exc}', file=sys.stderr)
        return EXIT_UNREACHABLE
    try:
        if args.what == 'status':
            state = client.connect()
            if not args.watch:
                _print_state(state)
                return EXIT_OK
            seen = 0
            while True:
                client.spin_until(lambda n=seen: len(client.states) > n, 3600.0)
                for s in client.states[seen:]:
                    print(f'[{time.strftime("%H:%M:%S")}] {_summary(s)}', flush=True)
                seen = len(client.states)
        text = request_text(args)
        state = client.send(text)
        if state['request']['result'] != 'accepted':
            print(f'fish pilot: refused: {state["request"]["reason"]}', file=sys.stderr)
            return EXIT_REFUSED
        mine = state['request']['count']
        print(f'fish pilot: {text}: accepted ({_summary(state)})', flush=True)
        if not getattr(args, 'wait', False):
            return EXIT_OK
        deadline = math.inf if not args.wait_timeout else time.monotonic() + args.wait_timeout
        seen = len(client.states)
        last = None
        while time.monotonic() < deadline:
            client.spin_until(
                lambda n=seen: len(client.states) > n,
                min(1.0, max(0.0, deadline - time.monotonic())),
            )
            seen = len(client.states)
            state = client.state
            line = _summary(state)
            if line.split(',')[0] != last:
                print(f'fish pilot: {line}', flush=True)
                last = line.split(',')[0]
            finished, code = _done(state, mine, args.tolerance)
            if finished:
                if code != EXIT_OK:
                    why = (
                        f'superseded by {state["request"]["text"]!r}'
                        if state['request']['count'] != mine
                        else state['reason']
                    )
                    print(f'fish pilot: gave up: {why}', file=sys.stderr)
                return code
        print(
            f'fish pilot: still going after --wait-timeout {args.wait_timeout:g} s '
            f'({_summary(client.state)})',
            file=sys.stderr,
        )
        return EXIT_TIMEOUT
    except PilotClientError as exc:
        print(f'fish pilot: {exc}', file=sys.stderr)
        return EXIT_UNREACHABLE
    except KeyboardInterrupt:
        return 130
    finally:
        client.close()


def add_parser(sub):
    """The ``fish pilot`` sub-command and its own sub-commands."""
    p = sub.add_parser(
        'pilot',
        help='give the running pilot a goal (goto, heading, path, stop, idle)',
        description='Drive the closed-loop pilot (fish-pilot, started idle by fish up): each '
        "request waits for the pilot's state to accept it, or prints the reason "
        'it was refused. --wait then follows it to the goal.',
        epilog='exit status: 0 accepted (with --wait: reached), 1 refused or given up, 2 no '
        'pilot answered, 3 --wait-timeout passed. Examples: fish pilot goto 2.5 1.5 '
        '--wait; fish pilot heading 90; fish pilot path lap.yaml --loop; fish pilot '
        'status --watch',
    )
    whats = p.add_subparsers(dest='what', metavar='REQUEST', required=True)

    def common(q, wait=True):
        q.add_argument(
            '--timeout',
            type=float,
            default=10.0,
            help='seconds to wait for the pilot to answer (default %(default)s)',
        )
        if wait:
            q.add_argument(
                '--wait',
                action='store_true',
                help='block until the goal is reached (exit 0) or given up (1)',
            )
            q.add_argument(
                '--wait-timeout',
                type=float,
                default=0.0,
                metavar='S',
                help='with --wait: give up waiting after S s (exit 3; 0: never)',
            )
            q.add_argument(
                '--tolerance',
                type=float,
                default=10.0,
                metavar='DEG',
                help='heading --wait: done within this many degrees (default %(default)s)',
            )

    q = whats.add_parser('goto', help='swim to a point of the tank (m), then stop')
    q.add_argument('x', type=float)
    q.add_argument('y', type=float)
    q.add_argument(
        '--hold',
        action='store_true',
        help='hold the point (come back when drifted off) instead of stopping',
    )
    common(q)
    q = whats.add_parser('heading', help='hold a heading (deg, counter-clockwise from +x)')
    q.add_argument('degrees', type=float)
    common(q)
    q = whats.add_parser('path', help='follow the waypoints of a YAML file')
    q.add_argument(
        'file', help='YAML: waypoints: [[x, y], ...] (m, tank frame), optional loop: true'
    )
    q.add_argument('--loop', action='store_true', help='go round and round (--wait: one lap)')
    common(q)
    for name, text in (
        ('stop', 'stop the fish (the stationary gait)'),
        ('idle', 'hand the gait back to the user (the pilot sends nothing)'),
    ):
        common(whats.add_parser(name, help=text), wait=False)
    q = whats.add_parser('status', help="print the pilot's state")
    q.add_argument('--watch', action='store_true', help='print every change until Ctrl-C')
    common(q, wait=False)
    return p
