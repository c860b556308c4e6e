"""The servo-driver node: joint targets in, serial frames to the board out, joint states back.

The safety logic is :class:`~fish_servo_driver.controller.ServoController`; the serial link,
with its reconnecting thread and watchdog, is :class:`~fish_servo_driver.transport.SerialLink`.
This node maps topics and parameters onto them and never blocks on the port.
"""

import sys
import time

import numpy as np
from std_srvs.srv import Trigger

from fish_msgs_py import contract, convert, qos
from fish_msgs_py.diagnostics import ERROR, OK, REFUSAL_WARN_S, WARN
from fish_msgs_py.errors import FishMsgsError
from fish_msgs_py.params import FishNode, declare_read_only, declare_robot, help_text
from fish_msgs_py.params import float_range as _frange
from fish_msgs_py.params import int_range as _irange
from fish_msgs_py.runner import run_node
from fish_servo_driver.calibration import JOINT_FIELDS, Calibration, JointCalibration
from fish_servo_driver.controller import (
    MAX_SHUTDOWN_S,
    ON_SHUTDOWN,
    ON_TIMEOUT,
    ServoController,
)
from fish_servo_driver.errors import ServoError
from fish_servo_driver.protocols import PROTOCOLS, make_protocol
from fish_servo_driver.transport import SerialLink

NODE_NAME = 'servo_driver'
#: A read-back older than this many read periods is not reported as measured.
STALE_READS = 3.0
#: Longest wait for a first read-back before the first ramp (start-up, reconnect), s.
POSITION_WAIT_S = 0.5


_D = JointCalibration(channel=0)
_N = contract.N_JOINTS
#: name -> (default, description, descriptor extras); all read-only (set them at start-up).
PARAMETERS = {
    'port': ('/dev/ttyACM0', "serial device of the board (or the emulator's pty/symlink)", {}),
    'baud': (115200, 'baud rate', _irange(300, 4_000_000)),
    'protocol': (
        'maestro',
        'board protocol: ' + '; '.join(f'{k}: {v}' for k, v in PROTOCOLS.items()),
        {},
    ),
    'device_number': (12, 'Maestro device number (maestro_pololu only)', _irange(0, 127)),
    'calibration_file': (
        '',
        'YAML calibration ({joints: {joint_1: {channel: 0, ...}}}); '
        'when set it replaces the per-joint array parameters',
        {},
    ),
    'channel': (list(range(_N)), 'board channel per joint, head to tail', {}),
    'neutral_us': ([_D.neutral_us] * _N, 'pulse at joint angle 0, per joint [us]', {}),
    'direction': (
        [_D.direction] * _N,
        '+1 if a longer pulse turns the link behind the joint '
        "to the fish's right (positive angle), else -1",
        {},
    ),
    'us_per_rad': ([_D.us_per_rad] * _N, 'pulse change per radian, per joint [us/rad]', {}),
    'min_rad': ([_D.min_rad] * _N, 'lowest joint angle sent, per joint [rad]', {}),
    'max_rad': ([_D.max_rad] * _N, 'highest joint angle sent, per joint [rad]', {}),
    'min_us': ([_D.min_us] * _N, 'shortest pulse sent, per joint [us]', {}),
    'max_us': ([_D.max_us] * _N, 'longest pulse sent, per joint [us]', {}),
    'max_speed_rad_s': (
        [_D.max_speed_rad_s] * _N,
        'rate limit per joint: the commanded angle never moves faster, at any moment [rad/s]',
        {},
    ),
    'command_timeout': (
        0.5,
        'seconds without joint_targets before on_timeout acts [s]',
        _frange(0.01, 60),
    ),
    'on_timeout': (
        'hold',
        'on a command timeout: ' + ', '.join(ON_TIMEOUT) + ' (hold: keep '
        'the last pulses; neutral: go to neutral at the rate limit; limp: '
        'stop the pulses)',
        {},
    ),
    'on_shutdown': (
        'neutral',
        'on SIGINT/SIGTERM, before the port closes: '
        + ', '.join(ON_SHUTDOWN)
        + ' (neutral: go to neutral at the '
        'rate limit, then stop the pulses; limp: stop the pulses; '
        'hold: keep the last pulses, powered)',
        {},
    ),
    'shutdown_timeout': (
        2.0,
        'longest time on_shutdown may take; past it the pulses stop [s]',
        _frange(0.1, MAX_SHUTDOWN_S),
    ),
    'send_rate': (
        100.0,
        'frames a second while a joint moves (each moves at most '
        'max_speed_rad_s / send_rate per frame) [Hz]',
        _frange(1, 1000),
    ),
    'read_rate': (
        50.0,
        'position read-back and joint_states rate [Hz]; 0: no read-back',
        _frange(0, 1000),
    ),
    'reply_timeout': (0.05, 'seconds to wait for a reply of the board [s]', _frange(0.001, 5)),
    'link_timeout': (
        0.3,
        'seconds without a good reply before the link counts as lost [s]',
        _frange(0.01, 60),
    ),
    'board_speed_limit': (
        True,
        'also give the board max_speed_rad_s as its own speed limit, '
        'so it ramps between frames too: Maestro Set Speed on every '
        'connect, SSC-32 S on every move',
        {},
    ),
}


#: The per-joint calibration arrays of the table.
JOINT_ARRAYS = JOINT_FIELDS


def parameter_table(n):
    """:data:`PARAMETERS` with the per-joint arrays sized for a robot of ``n`` joints."""
    table = dict(PARAMETERS)
    for name in JOINT_ARRAYS:
        default, text, extras = PARAMETERS[name]
        table[name] = (list(range(n)) if name == 'channel' else default[:1] * n, text, extras)
    return table


class ServoDriverNode(FishNode):
    """ROS wrapper of the controller and the serial link."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, namespace=contract.NAMESPACE, **kwargs)
        self.robot, _ = declare_robot(self)
        p = declare_read_only(self, parameter_table(self.robot.n_joints))
        self.protocol = make_protocol(p['protocol'], device_number=p['device_number'])
        if p['calibration_file']:
            self.cal = Calibration.from_yaml(p['calibration_file'])
            self.robot.check_agrees(
                f'the joints of calibration_file {p["calibration_file"]}',
                self.cal.names,
                list(self.robot.joints),
            )
        else:
            self.cal = Calibration.from_arrays(
                list(self.robot.joints), **{f: list(p[f]) for f in JOINT_ARRAYS}
            )
        self.read_rate = p['read_rate']
        position_query = (
            self.protocol.position_query(self.cal.channels) if self.read_rate > 0 else None
        )
        self.has_read_back = position_query is not None
        self.controller = ServoController(
            self.cal,
            self.protocol,
            p['command_timeout'],
            p['on_timeout'],
            p['send_rate'],
            p['on_shutdown'],
            board_ramp=p['board_speed_limit'],
            position_wait_s=(POSITION_WAIT_S if self.has_read_back else 0.0),
        )
        # the servos may hold a pose (a driver restarted mid-swim): the first ramp starts
        # from the board's read-back, waiting for one up to POSITION_WAIT_S
        self.controller.expect_position(time.monotonic())
        self.shutdown_timeout = p['shutdown_timeout']
        self.link = SerialLink(
            p['port'],
            p['baud'],
            reply_timeout=p['reply_timeout'],
            link_timeout=p['link_timeout'],
            on_result=self._on_result,
        )
        if p['board_speed_limit']:
            self.link.set_connect_frames(
                self.protocol.set_speeds(
                    dict(zip(self.cal.channels, self.cal.speeds_us_s().tolist(), strict=True))
                )
            )
        if self.has_read_back:
            self.link.add_query(position_query, 1.0 / self.read_rate)
        errors = self.protocol.error_query()
        if errors is not None:
            self.link.add_query(errors, 1.0)
        self.board_errors = ''
        self.board_error_count = 0
        self.last_link_state = None

        self.pub_states = qos.publisher(self, contract.TOPIC_JOINT_STATES)
        self.pub_diag = qos.publisher(self, contract.TOPIC_DIAGNOSTICS)
        qos.subscription(self, contract.TOPIC_JOINT_TARGETS, self._on_targets)
        qos.subscription(self, contract.TOPIC_ESTOP, self._on_estop)
        self.create_service(Trigger, '~/neutral', self._on_neutral)
        self.create_timer(self.controller.period, self._tick)
        self.create_timer(1.0 / (self.read_rate or 20.0), self._publish_states)
        self.create_timer(1.0, self._publish_diagnostics)
        self.link.start()
        self.get_logger().info(
            f'servo driver up: {self.protocol.name} on {p["port"]} at {p["baud"]} baud, '
            f'{len(self.cal)} joints on channels {self.cal.channels}; nothing moves before '
            'the first joint_targets (or ~/neutral)'
        )

    # --- inputs ------------------------------------------------------------------------

    def _on_targets(self, msg):
        now = time.monotonic()
        try:
            positions, _, _ = convert.joint_state_arrays(msg, self.cal.names)
        except FishMsgsError as exc:
            self.controller.refusals.note(exc)
            self.get_logger().warn(
                f'joint targets refused, keeping the last: {exc}', throttle_duration_sec=2.0
            )
            return
        self.controller.on_targets(positions, now)
        self._poll(now, now)

    def _on_estop(self, msg):
        now = time.monotonic()
        frame = self.controller.on_estop(bool(msg.data), now)
        self._send(frame, now)
        if msg.data:
            self.get_logger().warn(
                'e-stop engaged: neutral sent; targets are ignored until it is released'
            )
        else:
            self.get_logger().info('e-stop released: waiting for new joint targets')

    def _on_neutral(self, request, response):
        now = time.monotonic()
        try:
            self.controller.neutral(now)
        except ServoError as exc:
            response.success = False
            response.message = str(exc)
            return response
        self._poll(now, now)
        response.success = True
        response.message = 'ramping to neutral at the rate limit; then waiting for joint targets'
        return response

    def _on_result(self, what, value, timestamp):
        # link thread: plain assignments only
        if what == 'positions':
            self.controller.on_positions(value, timestamp)
            self._measured_at = timestamp
        elif what == 'errors':
            code, texts = value
            if code:
                self.board_error_count += 1
                self.board_errors = f'0x{code:04x}: ' + '; '.join(texts)

    def _send(self, frame, tag):
        if frame:
            self.link.send(frame, tag)

    def _poll(self, now, tag=None):
        # A ramp frame only once the last one is written: the link replaces a frame not yet
        # written, which would make two steps one at the board.
        if not self.link.pending():
            self._send(self.controller.poll(now), tag)

    def _tick(self):
        now = time.monotonic()
        state_before = self.controller.state
        self._poll(now)
        if self.controller.state == 'timed_out' and state_before == 'running':
            self.get_logger().warn(
                f'no joint_targets for {self.controller.command_timeout:g} s: '
                f'{self.controller.on_timeout}'
            )
        if self.link.state != self.last_link_state:
            if self.link.state == 'connected' and self.last_link_state == 'lost':
                # the board may have lost power, or the frames written into the failing
                # port: ramp afresh from its read-back (or the last command), and an
                # engaged e-stop sends its neutral again
                self.controller.on_reconnect(now)
                if self.controller.state == 'estop':
                    self._send(self.controller.on_estop(True, now), now)
                self.get_logger().error(f'servo link lost: {self.link.last_error}; reconnecting')
                self._publish_diagnostics()
            elif self.link.state == 'connected':
                self.get_logger().info(f'servo link connected: {self.link.port_spec}')
                self._publish_diagnostics()
            self.last_link_state = self.link.state

    # --- outputs -----------------------------------------------------------------------

    def _measured_fresh(self):
        """The read-back, if fresh and whole, else None (read once: the link thread swaps
        it)."""
        at = getattr(self, '_measured_at', None)
        measured = self.controller.measured
        if (
            self.has_read_back
            and at is not None
            and self.link.connected
            and time.monotonic() - at < STALE_READS / self.read_rate
            and measured is not None
            and np.all(np.isfinite(measured))
        ):
            return measured
        return None

    def _publish_states(self):
        measured = self._measured_fresh()
        commanded = self.controller.commanded
        if measured is not None:
            positions = measured
            self.position_source = 'measured (board read-back)'
        elif commanded is not None:
            positions = commanded
            self.position_source = 'commanded (no fresh read-back)'
        else:
            self.position_source = 'none (nothing commanded, no read-back)'
            return
        self.pub_states.publish(
            convert.joint_state(positions, self.cal.names, stamp=self.get_clock().now())
        )

    def _publish_diagnostics(self):
        c, link = self.controller, self.link.status()
        if self.link.state != 'connected':
            level, message = (
                ERROR,
                f'servo link {self.link.state}: {self.link.last_error or "opening the port"}',
            )
        elif c.state == 'estop':
            level, message = WARN, 'e-stop engaged: neutral held'
        elif c.state == 'timed_out':
            level, message = WARN, f'no joint_targets for {c.command_timeout:g} s: {c.on_timeout}'
        elif self.board_errors:
            level, message = WARN, f'board reports {self.board_errors}'
        elif c.refusals.recent():
            level, message = (
                WARN,
                f'joint targets refused (shown for {REFUSAL_WARN_S:g} s): {c.refusals.recent()}',
            )
        elif c.state == 'waiting':
            level, message = OK, 'connected; waiting for joint targets'
        else:
            level, message = OK, 'driving'
        values = {
            'state': c.state,
            'protocol': self.protocol.name,
            'joint_states_source': getattr(self, 'position_source', 'none'),
            'targets_received': c.targets_received,
            'targets_refused': c.targets_refused,
            'last_refusal': c.last_refusal,
            'targets_ignored_in_estop': c.targets_ignored,
            'clamp_events': ','.join(map(str, c.clamp_events)),
            'last_clamp': c.last_clamp,
            'rate_limit_events': ','.join(map(str, c.rate_limit_events)),
            'timeouts': c.timeouts,
            'frames_sent': c.frames_sent,
            'board_errors': self.board_errors,
            'board_error_reports': self.board_error_count,
            **link,
        }
        self.publish_status(
            'servo board', f'{self.protocol.name}:{link["port"]}', level, message, values
        )

    def shut_down_servos(self):
        """``on_shutdown`` at the board, bounded by ``shutdown_timeout`` (no ROS needed)."""
        c = self.controller
        say = _quiet(self.get_logger())
        if not self.link.connected:
            say(
                'error',
                f'stopping with the servo link {self.link.state}: on_shutdown '
                f'({c.on_shutdown}) cannot reach the board',
            )
            return
        start = time.monotonic()
        # the ramp ends the loop when it is done (c.shutdown_time() when the process keeps
        # up); a process a busy machine runs late takes more frames of the same size, so
        # the bound is the whole shutdown_timeout, not the ramp's own time
        deadline = start + self.shutdown_timeout
        try:
            self.link.clear_queries()
            self.link.wait_written(0.1)  # a ramp frame in flight goes first
            self._send(c.shutdown(time.monotonic()), None)
            while not c.done and time.monotonic() < deadline and self.link.connected:
                self.link.wait_written(deadline - time.monotonic())
                wake = (c._last_send_time or start) + c.period
                # at least a little sleep: a link that dropped returns at once
                time.sleep(max(0.002, min(wake, deadline) - time.monotonic()))
                self._poll(time.monotonic())
            self.link.wait_written(max(deadline - time.monotonic(), 0.2))
        except KeyboardInterrupt:  # a second Ctrl-C: pulses off now
            pass
        try:
            if not c.done:
                self.link.send(self.protocol.limp(self.cal.channels))
                self.link.wait_written(0.5)
                say(
                    'error',
                    f'on_shutdown {c.on_shutdown} did not finish within '
                    f'{self.shutdown_timeout:g} s (or was cut short): pulses stopped',
                )
            else:
                say(
                    'info',
                    {
                        'neutral': 'stopped: servos ramped to neutral, then pulses off',
                        'limp': 'stopped: pulses off',
                        'hold': 'stopped: servos hold their last pulse (on_shutdown hold)',
                    }[c.on_shutdown]
                    + f' ({time.monotonic() - start:.2f} s)',
                )
        except KeyboardInterrupt:
            self.link.send(self.protocol.limp(self.cal.channels))
            self.link.wait_written(0.5)

    def destroy_node(self):
        try:
            self.shut_down_servos()
        finally:
            self.link.stop()
        return super().destroy_node()


def _quiet(logger):
    """log(level, text) that survives a shut-down context (then it prints to stderr)."""

    def say(level, text):
        try:
            getattr(logger, level)(text)
        except Exception:  # noqa: BLE001 - logging must not stop the shutdown
            print(f'[servo_driver] {text}', file=sys.stderr, flush=True)

    return say


def _help():
    return help_text(
        [
            'usage: fish-servo-driver [--ros-args -p NAME:=VALUE ... --params-file FILE]',
            '',
            'The servo-driver node: subscribes /fish/joint_targets and /fish/estop; sends',
            'the calibrated pulses to the servo board over serial; publishes',
            '/fish/joint_states (read back where the board can, else commanded) and',
            '/diagnostics; service /fish/servo_driver/neutral. Nothing moves before the',
            'first target; every move ramps at max_speed_rad_s (the e-stop alone goes to',
            'neutral at once); on Ctrl-C or SIGTERM it does on_shutdown, then closes the',
            'port. Dry run: fish-servo-emulator --link /tmp/fish-servo, then',
            '-p port:=/tmp/fish-servo.',
        ],
        PARAMETERS,
        width=18,
        derived={},
    )


def main(args=None):
    """Entry point of ``fish-servo-driver`` (takes ``--ros-args`` like any ROS node)."""
    return run_node(ServoDriverNode, 'fish-servo-driver', _help(), (ServoError,), args)


if __name__ == '__main__':
    sys.exit(main())
