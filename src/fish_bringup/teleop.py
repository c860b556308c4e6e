"""`fish teleop`: the keyboard in a terminal drives the fish through ``/fish/cmd_vel``.

The keys go through :class:`fish_bringup.teleop_keys.TeleopKeys` (the logic, tested alone);
this module is the terminal (cbreak mode, no echo, the screen redrawn ten times a second)
and the ROS side: a Twist publisher, and subscriptions to what was measured (``head_twist``
of the tracker, else the sim's ``odom``) and to ``pilot/state`` (what the pilot makes of the
command: the nearest reachable point, the fence, the timeout).
"""

import math
import os
import select
import sys
import termios
import threading
import time
import tty
from collections import deque

import yaml

from fish_bringup.errors import fail
from fish_bringup.teleop_keys import TeleopKeys, Tick, decode
from fish_msgs_py import contract

#: Seconds of measured samples averaged for the display (about a tail-beat cycle).
MEASURED_WINDOW_S = 1.0
#: Screen redraws per second.
REDRAW_HZ = 10.0


class Measured:
    """The measured speed and yaw rate: the mean of the samples of the last second of each
    source, and which source spoke last (thread-safe: fed by the ROS thread)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.samples = {'head_twist': deque(), 'odom': deque()}
        self.state = {}

    def add(self, source, speed, yaw_rate, now=None):
        now = time.monotonic() if now is None else now
        with self.lock:
            q = self.samples[source]
            q.append((now, speed, yaw_rate))
            while q and q[0][0] < now - MEASURED_WINDOW_S:
                q.popleft()

    def latest(self, now=None):
        """(source, speed, yaw rate) of the freshest source, or None."""
        now = time.monotonic() if now is None else now
        with self.lock:
            fresh = [
                (q[-1][0], name, q)
                for name, q in self.samples.items()
                if q and now - q[-1][0] < 2 * MEASURED_WINDOW_S
            ]
            if not fresh:
                return None
            _, name, q = max(fresh)
            n = len(q)
            return name, sum(s[1] for s in q) / n, sum(s[2] for s in q) / n


def screen(keys, measured, state, topic):
    """The lines shown (a list of str)."""
    v, w = keys.last_sent.speed, keys.last_sent.yaw_rate
    held = 'held' if keys.last_key is not None else 'no key'
    lines = [
        f'fish teleop -> {topic} at {1 / keys.period:g} Hz while a key is held  (q: stop, quit)',
        '',
        f'{"":18}{"speed m/s":>11}{"yaw rate rad/s":>16}{"deg/s":>8}',
        f'{"commanded":18}{v:>+11.3f}{w:>+16.3f}{math.degrees(w):>+8.1f}   ({held})',
    ]
    if measured is None:
        lines.append(f'{"measured":18}{"-":>11}{"-":>16}{"-":>8}   (no head_twist nor odom yet)')
    else:
        name, mv, mw = measured
        lines.append(
            f'{"measured (" + name + ")":18}{mv:>+11.3f}{mw:>+16.3f}{math.degrees(mw):>+8.1f}'
        )
    if state:
        lines.append('')
        lines.append(f'pilot: {state.get("mode")} / {state.get("status")}')
        reason = state.get('reason') or ''
        if reason:
            lines.append(f'  {reason[:200]}')
        note = (state.get('velocity') or {}).get('note') or ''
        if note:
            lines.append(f'  {note[:200]}')
    else:
        lines += ['', 'pilot: no pilot/state yet (is fish-pilot running?)']
    lines += [
        '',
        f'key step: speed {keys.speed:.3f} m/s, turn {keys.turn:.3f} rad/s',
        'u i o / j k l / m , .  and the arrows move; w/x speed, e/c turn +-10 %; space or k stops',
    ]
    return lines


def main(args):
    """Run ``fish teleop``; returns the exit code."""
    try:
        keys = TeleopKeys(args.speed, args.turn, args.rate, args.key_timeout)
    except ValueError as exc:
        return fail(str(exc))
    if not sys.stdin.isatty():
        return fail('fish teleop reads the keyboard: run it in a terminal')
    from fish_msgs_py.dds import use_suite_profile

    use_suite_profile()
    import rclpy
    from geometry_msgs.msg import Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from fish_msgs_py import qos

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(
        'fish_teleop', namespace=args.namespace, context=context, start_parameter_services=False
    )
    measured = Measured()
    state = {}

    def on_head_twist(msg):
        lin = msg.twist.linear
        measured.add('head_twist', math.hypot(lin.x, lin.y), msg.twist.angular.z)

    def on_odom(msg):
        measured.add('odom', msg.twist.twist.linear.x, msg.twist.twist.angular.z)

    def on_state(msg):
        try:
            data = yaml.safe_load(msg.data)
        except yaml.YAMLError:
            return
        if isinstance(data, dict):
            state.clear()
            state.update(data)

    pub = qos.publisher(node, contract.TOPIC_CMD_VEL)
    node.create_subscription(
        TwistStamped,
        contract.TOPIC_HEAD_TWIST,
        on_head_twist,
        qos.for_topic(contract.TOPIC_HEAD_TWIST),
    )
    node.create_subscription(
        Odometry, contract.TOPIC_ODOM, on_odom, qos.for_topic(contract.TOPIC_ODOM)
    )
    node.create_subscription(
        String, contract.TOPIC_PILOT_STATE, on_state, qos.for_topic(contract.TOPIC_PILOT_STATE)
    )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    topic = f'{args.namespace.rstrip("/")}/{contract.TOPIC_CMD_VEL}'

    def send(tick):
        msg = Twist()
        msg.linear.x, msg.angular.z = float(tick.speed), float(tick.yaw_rate)
        pub.publish(msg)

    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    out = sys.stdout
    try:
        tty.setcbreak(fd)
        out.write('\x1b[?25l')  # no cursor
        next_draw = 0.0
        while True:
            ready, _, _ = select.select([fd], [], [], 0.02)
            now = time.monotonic()
            if ready:
                data = os.read(fd, 256).decode('utf-8', 'replace')
                for key in decode(data):
                    keys.press(key, now)
            tick = keys.tick(now)
            if tick is not None:
                send(tick)
            if keys.quit:
                break
            if now >= next_draw:
                next_draw = now + 1.0 / REDRAW_HZ
                lines = screen(keys, measured.latest(now), dict(state), topic)
                out.write('\x1b[H\x1b[J' + '\r\n'.join(lines) + '\r\n')
                out.flush()
    except KeyboardInterrupt:
        pass
    finally:
        send(Tick(0.0, 0.0))  # the fish to rest
        time.sleep(0.1)
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)
        out.write('\x1b[?25h\r\nfish teleop: stopped (a zero Twist sent)\n')
        out.flush()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0
