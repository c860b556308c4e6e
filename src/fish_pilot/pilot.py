"""The pilot: modes, goals and paths, keep-in-tank and lost pose, on an injected clock.

:class:`Pilot` is fed head poses (:meth:`Pilot.add_pose`) and stepped (:meth:`Pilot.step`)
with the time of the caller's clock; a step returns the gait command to send, if any, as
``gait_command`` text. Requests (:meth:`Pilot.request` and the methods it dispatches to)
either switch the mode or raise :class:`PilotError` with the reason and change nothing.

Modes: ``idle`` (sends nothing: a user's own gait commands rule), ``heading`` (hold a
heading), ``goto`` (reach a point, then stop or hold), ``path`` (follow a polyline, optionally
looped), ``stop`` (the stationary gait: the body straight, amplitude 0), ``velocity`` (swim a
forward speed and yaw rate, like a mobile base on ``cmd_vel``: :meth:`Pilot.command_velocity`
each command, the gait from the velocity map corrected by a PI on the measured velocity,
:mod:`fish_pilot.velocity`; rest after ``cmd_vel_timeout`` without one). A goal or path
request takes over from ``velocity`` and a velocity command from any other mode; the switch
is said in ``switch`` of the state.

Every active mode steers by a desired heading: the goal's bearing (goto), line-of-sight
guidance along the current segment (path) or the heading asked for. Keep-in-tank overrides
it with the bearing of the tank centre while the predicted position (``fence_horizon``
ahead) lies within ``margin`` of a wall. A heading error above ``turn_enter`` switches to the
turn-in-place gait until the error is under ``turn_exit``.
"""

import enum
import math
from collections import deque
from dataclasses import dataclass

import yaml

from fish_msgs_py.gait import PRESETS, GaitCommand
from fish_msgs_py.robot import PROTOTYPE
from fish_pilot.config import PilotConfig
from fish_pilot.control import HeadingController, LineOfSight
from fish_pilot.errors import PilotError
from fish_pilot.estimator import PoseFilter
from fish_pilot.geometry import Tank, polyline_length, track, wrap
from fish_pilot.learned import (
    action_to_command,
    load_policy,
    observation,
    shipped_policy_path,
)
from fish_pilot.velocity import VelocityController, VelocityMap


class _Word(str, enum.Enum):
    """A word of pilot/state: compares, formats and dumps as its text."""

    def __str__(self):
        return self.value

    def __format__(self, spec):
        return format(self.value, spec)


class Mode(_Word):
    """What the pilot does (``mode`` of pilot/state; see the module doc)."""

    IDLE = 'idle'
    HEADING = 'heading'
    GOTO = 'goto'
    PATH = 'path'
    STOP = 'stop'
    VELOCITY = 'velocity'


class Status(_Word):
    """How the mode goes (``status`` of pilot/state)."""

    IDLE = 'idle'  # mode idle: the pilot sends nothing
    STOPPED = 'stopped'  # mode stop: the stationary gait
    SWIMMING = 'swimming'
    ACQUIRING = 'acquiring'  # waiting for the first pose, or for poses again after a loss
    LOST_POSE = 'lost_pose'
    FENCE = 'fence'  # keep-in-tank steers to the tank centre
    REACHED = 'reached'  # at the goal, stopped (arrival stop)
    HOLDING = 'holding'  # at the goal, coming back when it drifts off (arrival hold)
    FAILED = 'failed'  # goal_timeout passed
    TIMEOUT = 'timeout'  # mode velocity: no cmd_vel for cmd_vel_timeout, sent to rest


MODES = tuple(m.value for m in Mode)
#: The statuses at a goal.
ARRIVED = (Status.REACHED, Status.HOLDING)
#: The stationary gait of ``stop``: the cruising shape with no amplitude and no offset.
STOP_COMMAND = {'motion': 'cruising_straight', 'B': 0.0, 'M': 0.0}
#: Most waypoints in one path.
MAX_WAYPOINTS = 10000
#: Smallest change of B worth a new gait command.
B_DEADBAND = 0.05
#: How far past the margin (in body lengths) the fish swims before the fence lets it go.
FENCE_RELEASE_BODY_LENGTHS = 0.25
#: Shortest window of the velocity that keep-in-tank predicts with, s.
FENCE_WINDOW_S = 1.0
#: Seconds a fish takes to settle on a new gait (the prototype's model: 1.5-2.6 s, by
#: benchmarks/bench_velocity.py) and periods of the measurement's window: the velocity PI's
#: samples are that far apart.
VELOCITY_SETTLE_S = 2.0
VELOCITY_WINDOW_PERIODS = 2.0
#: Digits of B and frequency sent.
DIGITS = 3
#: The gait the cpg runs before the pilot's first command, as the pilot assumes it.
AT_REST = PRESETS['cruising_straight'].replace(M=0.0)

COMMAND_HELP = 'heading DEG | goto X Y [stop|hold] | path X1 Y1 X2 Y2 ... [loop] | stop | idle'


@dataclass
class Request:
    count: int = 0
    text: str = ''
    result: str = ''
    reason: str = ''
    stamp: float = 0.0


class Pilot:
    """The pilot's core (see the module doc).

    Args:
        config: :class:`PilotConfig`.
        tank: the tank's (length, width), m; the margin comes from ``config`` (default:
            the prototype robot file's tank).
        body_length: the fish's length, m (scales the look-ahead; default: the
            prototype's).
        velocity_map: the :class:`~fish_pilot.velocity.VelocityMap` of mode ``velocity``
            (or the path of its file; default: the shipped map of the prototype).
        robot_name: the robot's name, checked against a learned policy's.
        external_policy: with ``controller: learned``, take the actions from the caller
            (:meth:`apply_action`, a training environment) instead of ``policy_file``.
        text_commands: return a command sent as its YAML text (the node publishes it); with
            False, as its mapping (a training environment, which publishes nothing, skips
            the YAML dump).
    """

    def __init__(
        self,
        config=None,
        tank=None,
        body_length=None,
        velocity_map=None,
        robot_name=None,
        external_policy=False,
        text_commands=True,
    ):
        if tank is None:
            tank = (PROTOTYPE.tank.length_m, PROTOTYPE.tank.width_m)
        if body_length is None:
            body_length = PROTOTYPE.body_length_m
        self.body_length = float(body_length)
        self.tank_size = (float(tank[0]), float(tank[1]))
        self.filter = PoseFilter()
        self.mode = Mode.IDLE
        self.status = Status.IDLE
        self.reason = ''
        self.goal = None  # (x, y)
        self.goal_heading = None  # rad
        self.arrival = None
        self.waypoints = []
        self.loop = False
        self.segment = 0  # index into self._segments
        self._segments = []  # [(a, b)] once the path has a start
        self.passed = []  # times the waypoints were passed
        self.laps = 0
        self.started = None
        self.turning = 0  # 0, +1 (turning left) or -1 (right)
        self.fenced = False
        self.request_info = Request()
        self.last_command = None  # the dict last sent
        self.last_command_time = -math.inf
        self.last_step = None
        self.gait_frequency = None  # of the gait the cpg runs (from its `gait` topic)
        self.cross_track = None
        self.estimate = None
        self.lost = False
        self.commands_sent = 0
        self.finished = None
        self.lap_start = 0
        self.last_pose_time = None
        if not isinstance(velocity_map, VelocityMap):
            velocity_map = VelocityMap.load(velocity_map)
        self.velocity_map = velocity_map
        self.velocity = None  # (speed, yaw rate) last commanded
        self.velocity_time = -math.inf
        self.velocity_source = ''
        self.velocity_target = None  # its nearest reachable point (a velocity.Nearest)
        self.velocity_ignored = set()  # the Twist components said ignored (once each)
        self.velocity_note = ''
        self.velocity_refused = 0
        self.velocity_refusal = ''
        self.velocity_refusal_time = -math.inf
        self.velocity_measured = None
        self.velocity_commands = 0
        self.twists = deque()  # (t, vx, vy, yaw rate) measured in tank, the last few seconds
        self.switch = ''
        self.robot_name = robot_name
        self.external_policy = bool(external_policy)
        self.text_commands = bool(text_commands)
        self.policy = None
        self.policy_path = None
        self.policy_ready = False  # the learned controller may set the gait now
        self.policy_faults = 0
        self.observation = None  # the learned controller's last input
        self.gait = AT_REST  # the gait the cpg runs, as resolved from the commands sent
        self.configure(config or PilotConfig())

    # --- settings -------------------------------------------------------------------------
    def configure(self, config):
        """Apply new settings (validated by :class:`PilotConfig`) without losing the goal."""
        try:
            tank = Tank(*self.tank_size, margin=config.margin)
        except ValueError as exc:  # a margin too wide for the tank
            raise PilotError(str(exc)) from None
        if config.controller == 'learned' and not self.external_policy:
            path = config.policy_file or shipped_policy_path()
            if not config.policy_file and not path.is_file():
                raise PilotError(
                    'controller learned with an empty policy_file, and no policy is shipped '
                    'with this install: train one (fish learn goto -o DIR) and set '
                    'policy_file to DIR/policy.npz'
                )
            if self.policy is None or path != self.policy_path:
                self.policy = load_policy(path, self.robot_name, self.body_length)
                self.policy_path = path
        self.config = config
        self.tank = tank
        self.filter.max_speed = config.max_speed
        self.heading_ctl = HeadingController(config.kp, config.ki, config.kd, config.b_max)
        self.los = LineOfSight(
            config.lookahead * self.body_length, config.los_sigma, config.los_integral_limit
        )
        self.velocity_ctl = VelocityController(
            self.velocity_map, config.speed_kp, config.speed_ki, config.yaw_kp, config.yaw_ki
        )

    # --- requests -------------------------------------------------------------------------
    def request(self, text, now):
        """A text command (:data:`COMMAND_HELP`); raises :class:`PilotError` when refused."""
        try:
            call = self._parse(str(text), now)
        except PilotError as exc:
            raise self._refuse(text, now, exc) from None
        call()  # each request records its own acceptance or refusal

    def _parse(self, text, now):
        """The request ``text`` as a call, or :class:`PilotError` when it does not parse."""
        words = text.split()
        if not words:
            raise PilotError(f'empty pilot command; send one of: {COMMAND_HELP}')
        word, args = words[0].lower(), words[1:]
        if word == 'heading':
            if len(args) != 1:
                raise PilotError(f'heading takes one angle in degrees, received {args}')
            heading = math.radians(_number(args[0], 'heading'))
            return lambda: self.set_heading(heading, now, text)
        if word == 'goto':
            if len(args) not in (2, 3) or (len(args) == 3 and args[2] not in ('stop', 'hold')):
                raise PilotError(f'goto takes X Y [stop|hold], received {args}')
            point = (_number(args[0], 'x'), _number(args[1], 'y'))
            arrival = args[2] if len(args) == 3 else None
            return lambda: self.goto(point, now, arrival=arrival, text=text)
        if word == 'path':
            loop = bool(args) and args[-1] == 'loop'
            values = [_number(a, 'path coordinate') for a in (args[:-1] if loop else args)]
            if len(values) % 2:
                raise PilotError(f'path takes pairs X Y, received {len(values)} numbers')
            points = list(zip(values[::2], values[1::2], strict=True))
            return lambda: self.follow(points, now, loop, text)
        if word in (Mode.STOP, Mode.IDLE):
            if args:
                raise PilotError(f'{word} takes no arguments, received {args}')
            return lambda: self.set_mode(Mode(word), now, text)
        raise PilotError(f'unknown pilot command {words[0]!r}; send one of: {COMMAND_HELP}')

    def set_heading(self, heading, now, text=None):
        if not math.isfinite(heading):
            raise self._refuse(
                text or 'heading',
                now,
                PilotError(f'the heading must be finite, received {heading}'),
            )
        self._start(Mode.HEADING, now, text or f'heading {math.degrees(heading):g}')
        self.goal_heading = wrap(heading)

    def goto(self, point, now, arrival=None, text=None):
        point = (float(point[0]), float(point[1]))
        why = self.tank.why_not(point, 'the goal')
        if why:
            raise self._refuse(text or f'goto {point[0]:g} {point[1]:g}', now, PilotError(why))
        self._start(Mode.GOTO, now, text or f'goto {point[0]:g} {point[1]:g}')
        self.goal = point
        self.arrival = arrival or self.config.arrival

    def follow(self, points, now, loop=False, text=None):
        """Follow the polyline ``points`` [(x, y), ...] (from where the fish is to the first)."""
        label = text or f'path of {len(points)} point(s){" loop" if loop else ""}'
        try:
            points = check_waypoints(points, self.tank)
            if loop and len({tuple(p) for p in points}) < 2:
                raise PilotError(
                    'a looped path needs two distinct waypoints (use goto X Y hold to stay at one)'
                )
        except PilotError as exc:
            raise self._refuse(label, now, exc) from None
        self._start(Mode.PATH, now, label)
        self.waypoints = points
        self.loop = bool(loop)
        self.arrival = self.config.arrival
        self._segments = []
        self.segment = 0
        self.passed = []
        self.laps = 0

    def set_mode(self, mode, now, text=None):
        if mode not in (Mode.STOP, Mode.IDLE):
            raise self._refuse(
                text or mode,
                now,
                PilotError(f'set_mode takes stop or idle; {mode!r} needs a goal'),
            )
        self._start(Mode(mode), now, text or str(mode))

    def command_velocity(self, speed, yaw_rate, now, ignored=(), source='cmd_vel'):
        """A velocity command (``cmd_vel``): forward ``speed`` m/s and ``yaw_rate`` rad/s
        (counter-clockwise positive), at ``now``; switches to mode ``velocity``.

        ``ignored`` names the Twist's non-zero components the fish cannot follow (see
        :func:`~fish_pilot.velocity.check_twist`); each is said once. Returns the ones
        said for the first time now.

        Raises:
            PilotError: ``speed`` or ``yaw_rate`` not finite (refused: the last good
                command goes on, and its timeout).
        """
        speed, yaw_rate = float(speed), float(yaw_rate)
        if not (math.isfinite(speed) and math.isfinite(yaw_rate)):
            raise self.refuse_velocity(
                f'{source} refused: speed {speed} m/s and yaw rate {yaw_rate} rad/s must be '
                'finite',
                now,
            )
        if self.mode != Mode.VELOCITY:
            self._start(Mode.VELOCITY, now, source)
        new = sorted(set(ignored) - self.velocity_ignored)
        if new:
            self.velocity_ignored.update(new)
            self.velocity_note = (
                f'{source}: ignored {", ".join(new)} (the fish swims forward, linear.x, and '
                'turns about z, angular.z; said once)'
            )
        self.velocity = (speed, yaw_rate)
        self.velocity_time = float(now)
        self.velocity_source = source
        self.velocity_commands += 1
        self.velocity_target = self.velocity_map.nearest(speed, yaw_rate)
        if self.status == Status.TIMEOUT:
            self.status, self.reason = Status.SWIMMING, ''
        return new

    def refuse_velocity(self, reason, now):
        """Count a refused velocity command; returns the :class:`PilotError` to raise."""
        self.velocity_refused += 1
        self.velocity_refusal = str(reason)
        self.velocity_refusal_time = float(now)
        return PilotError(str(reason))

    def add_twist(self, t, vx, vy, yaw_rate):
        """A measured velocity at stamp ``t``: ``vx``, ``vy`` (m/s, in ``tank``) and
        ``yaw_rate`` (rad/s), from ``head_twist`` or the odometry, for the velocity PI. It is
        averaged over whole tail-beat periods (which removes the head's swing) and projected
        on the swimming direction; non-finite or out-of-order samples are dropped (False)."""
        values = (float(t), float(vx), float(vy), float(yaw_rate))
        if not all(math.isfinite(v) for v in values):
            return False
        if self.twists and values[0] <= self.twists[-1][0]:
            return False
        self.twists.append(values)
        horizon = 2.0 * VELOCITY_WINDOW_PERIODS * max(self.period, 1.0)
        while self.twists and self.twists[0][0] < values[0] - horizon:
            self.twists.popleft()
        return True

    def _measured(self, est, now):
        """(forward speed, yaw rate) over the last :data:`VELOCITY_WINDOW_PERIODS` periods:
        the twists' when fresh and the window is full of them, else the poses'."""
        window_s = VELOCITY_WINDOW_PERIODS * self.period
        # over two periods: what a period slightly off the oscillation's leaves of the
        # head's swing is halved
        est = self.filter.estimate(window_s, now) or est
        twists = self.twists
        if twists and now - twists[-1][0] <= self.config.pose_timeout:
            t1 = twists[-1][0]
            if t1 - twists[0][0] >= 0.999 * window_s:
                inside = [s for s in twists if s[0] > t1 - window_s]
                n = len(inside)
                vx, vy, w = (sum(s[i] for s in inside) / n for i in (1, 2, 3))
                return vx * math.cos(est.heading) + vy * math.sin(est.heading), w
        forward = est.vx * math.cos(est.heading) + est.vy * math.sin(est.heading)
        return forward, est.yaw_rate

    def set_gait_frequency(self, frequency):
        """The frequency of the gait the cpg runs (its latched ``gait``), for the filter."""
        if frequency and math.isfinite(frequency) and frequency > 0:
            self.gait_frequency = float(frequency)

    def _start(self, mode, now, text):
        if Mode.VELOCITY in (mode, self.mode) and mode != self.mode:
            new = 'cmd_vel' if mode == Mode.VELOCITY else str(text).split()[0]
            self.switch = f'{new} took over from {self.mode}'
        if mode != Mode.VELOCITY:
            self.velocity = self.velocity_target = None
        self.velocity_ctl.reset()
        self.mode = mode
        self.status = {Mode.IDLE: Status.IDLE, Mode.STOP: Status.STOPPED}.get(
            mode, Status.SWIMMING
        )
        self.reason = ''
        self.goal = self.goal_heading = None
        self.waypoints, self._segments = [], []
        self.turning = 0
        self.fenced = False
        self.started = now
        self.finished = None
        self.loop, self.laps, self.passed, self.lap_start = False, 0, [], 0
        self.last_command = None  # the first command of the new mode is always sent
        self.cross_track = None
        self.heading_ctl.reset()
        self.los.reset()
        self.request_info = Request(self.request_info.count + 1, text, 'accepted', '', now)

    def _refuse(self, text, now, exc):
        self.request_info = Request(
            self.request_info.count + 1, str(text), 'refused', str(exc), now
        )
        return exc

    # --- poses ----------------------------------------------------------------------------
    def add_pose(self, t, x, y, yaw):
        """A head pose (``tank``, the frame's stamp); False when dropped as a jump."""
        kept = self.filter.add(float(t), float(x), float(y), float(yaw))
        if kept:
            self.last_pose_time = float(t)
        return kept

    @property
    def period(self):
        """Tail-beat period of the gait in force, s (the filter's window)."""
        sent = self.last_command
        if sent is not None and sent.get('frequency'):
            period = 1.0 / sent['frequency']
        else:
            period = 1.0 / (self.gait_frequency or self.config.cruise_frequency)
        # the filter keeps two periods (and at least its default)
        self.filter.history = max(self.filter.history, 2.0 * period)
        return period

    # --- the step -------------------------------------------------------------------------
    def step(self, now):
        """Advance to ``now``; returns gait command text to publish, or None."""
        dt = 0.0 if self.last_step is None else min(1.0, max(0.0, now - self.last_step))
        self.last_step = now
        self.policy_ready = False
        newest = self.filter.newest_time
        lost = newest is None or now - newest > self.config.pose_timeout
        if lost and not self.lost and newest is not None:
            self.filter.reset()  # the next poses start a fresh average
        self.lost = lost
        self.estimate = None if lost else self.filter.estimate(self.period, now)
        if self.mode == Mode.IDLE:
            return None
        if self.mode == Mode.STOP:
            return self._send(STOP_COMMAND, now)
        if (
            self.config.goal_timeout
            and self.mode in (Mode.GOTO, Mode.PATH)
            and self.finished is None
            and now - self.started > self.config.goal_timeout
        ):
            self._finish(
                Status.FAILED, f'gave up after goal_timeout {self.config.goal_timeout:g} s', now
            )
        if self.status == Status.FAILED:
            return self._send(STOP_COMMAND, now, urgent=True)
        if self.mode == Mode.VELOCITY and now - self.velocity_time > self.config.cmd_vel_timeout:
            if self.status != Status.TIMEOUT:
                self.status = Status.TIMEOUT
                self.reason = (
                    f'no cmd_vel for more than cmd_vel_timeout {self.config.cmd_vel_timeout:g}'
                    ' s: sent to rest'
                )
                self.velocity_ctl.reset()
                self.fenced = False
                self.turning = 0
            return self._send(STOP_COMMAND, now, urgent=True)
        if newest is None and now - self.started <= self.config.pose_timeout:
            self.status, self.reason = Status.ACQUIRING, 'waiting for the first pose'
            return None
        if lost:
            self.status = Status.LOST_POSE
            self.reason = (
                f'no pose for more than pose_timeout {self.config.pose_timeout:g} s'
                f' (tracker lost the fish?): {self.config.lost_action}'
            )
            self.heading_ctl.reset()
            self.turning = 0  # the turn is judged afresh when poses come back
            if self.config.lost_action == 'stop':
                return self._send(STOP_COMMAND, now, urgent=True)
            return None
        est = self.estimate
        if est is None or not est.full:
            if self.status in (Status.LOST_POSE, Status.ACQUIRING):
                self.status = Status.ACQUIRING
                self.reason = 'averaging one tail-beat period of poses before steering'
            return None
        if self.status in (Status.LOST_POSE, Status.ACQUIRING):
            self.status, self.reason = Status.SWIMMING, ''
        if self.mode == Mode.VELOCITY:
            return self._swim_velocity(est, dt, now)
        desired, frequency = self._guide(est, dt, now)
        if desired is None:  # arrived and stopping
            return self._send(STOP_COMMAND, now)
        learned = self.config.controller == 'learned'
        if learned:
            cross = self.cross_track if self.mode == Mode.PATH else None
            target = self.goal if self.mode == Mode.GOTO else self._segment_end()
            self.observation = observation(est, desired, target, cross, self._gait(), self.tank)
        desired = self._fence(est, desired)
        if self.fenced and self.config.fence_action == 'stop':
            return self._send(STOP_COMMAND, now, urgent=True)
        if learned and not self.fenced:
            self.policy_ready = True
            if self.external_policy:
                return None
            if now - self.last_command_time < 1.0 / self.config.command_rate - 1e-9:
                return None
            return self.apply_action(self.policy.act(self.observation), now)
        return self._send(self._steer(est, desired, frequency, dt), now)

    def _swim_velocity(self, est, dt, now):
        """Mode velocity: the fence first, else the map's gait of the nearest reachable
        velocity, corrected by the PI on the measured one."""
        cfg = self.config
        desired = self._fence(est, est.heading)
        if self.fenced:
            self.velocity_ctl.reset()
            if not self.reason.startswith('the fence overrides'):
                self.reason = f'the fence overrides {self.velocity_source}: {self.reason}'
            if cfg.fence_action == 'stop':
                return self._send(STOP_COMMAND, now, urgent=True)
            return self._send(self._steer(est, desired, cfg.cruise_frequency, dt), now)
        self.turning = 0
        near = self.velocity_target
        self.velocity_measured = self._measured(est, now)
        command = self.velocity_ctl.update(
            (near.speed, near.yaw_rate),
            self.velocity_measured,
            now,
            max(VELOCITY_SETTLE_S, (1.0 + VELOCITY_WINDOW_PERIODS) * self.period),
        )
        if near.clamped:
            v, w = self.velocity
            self.reason = (
                f'{self.velocity_source} ({v:.3f} m/s, {w:.3f} rad/s) is outside the reachable '
                f'set: swimming the nearest reachable point ({near.speed:.3f} m/s, '
                f'{near.yaw_rate:.3f} rad/s)' + (' (rest)' if near.rest else '')
            )
        else:
            self.reason = ''
        if command is None:
            self.status = Status.STOPPED
            return self._send(STOP_COMMAND, now)
        self.status = Status.SWIMMING
        return self._send(command, now)

    def apply_action(self, action, now):
        """The learned controller's ``action`` (-1..1 per entry of
        :data:`fish_pilot.learned.ACTION_LIMITS`) as gait command text, or None: when a
        safety rule steers now (the fence, a lost pose, arrival, no estimate yet), when it
        equals the gait in force, or when it is not finite (the last gait is held, and the
        reason says so)."""
        if not self.policy_ready:
            return None
        command = action_to_command(action)
        if command is None:
            self.policy_faults += 1
            self.reason = (
                f'the policy gave a non-finite action {list(map(float, action))}: holding the '
                f'last safe gait ({self.policy_faults} time(s) so far)'
            )
            self.last_command_time = now  # judged again at the next decision
            return None
        if self.reason.startswith('the policy gave'):
            self.reason = ''
        if self.last_command is not None and _close(command, self.last_command):
            self.last_command_time = now
            return None
        return self._send(command, now, urgent=True)

    def _gait(self):
        g = self.gait
        return {'B': g.B, 'M': g.M, 'frequency': g.frequency, 'R': g.R}

    def _guide(self, est, dt, now):
        """(desired heading or None to stop, frequency) of the mode."""
        cfg = self.config
        if self.mode == Mode.HEADING:
            return self.goal_heading, cfg.cruise_frequency
        if self.mode == Mode.GOTO:
            return self._toward(est, self.goal, now)
        return self._along_path(est, dt, now)

    def _toward(self, est, goal, now):
        cfg = self.config
        d = math.dist(est.position, goal)
        if self.status in ARRIVED:
            if self.arrival == 'stop' or d <= 2 * cfg.goal_tolerance:
                return None, cfg.slow_frequency
            self.status = Status.SWIMMING  # drifted off: come back
        elif d <= cfg.goal_tolerance:
            self._finish(
                Status.REACHED if self.arrival == 'stop' else Status.HOLDING,
                f'within {cfg.goal_tolerance:g} m of the goal',
                now,
            )
            return None, cfg.slow_frequency
        frequency = cfg.slow_frequency + (cfg.cruise_frequency - cfg.slow_frequency) * min(
            1.0, d / cfg.slow_radius if cfg.slow_radius > 0 else 1.0
        )
        return math.atan2(goal[1] - est.y, goal[0] - est.x), frequency

    def _along_path(self, est, dt, now):
        cfg = self.config
        if not self._segments:  # the first segment runs from where the fish is
            points = [est.position, *self.waypoints]
            if self.loop:
                points.append(self.waypoints[0])
            self._segments = [
                (a, b)
                for a, b in zip(points[:-1], points[1:], strict=True)
                if math.dist(a, b) > 1e-9
            ]
            self.segment = 0
            if not self._segments:  # already at the only waypoint
                self.passed.append(now)
                return self._toward(est, self.waypoints[-1], now)
        if self.segment >= len(self._segments):  # the end of an open path
            return self._toward(est, self.waypoints[-1], now)
        a, b = self._segments[self.segment]
        tr = track(est.position, a, b)
        near = math.dist(est.position, b) <= cfg.goal_tolerance
        if not near and tr.to_go <= cfg.switch_distance and abs(tr.cross) > cfg.goal_tolerance:
            # at the waypoint's line but off to the side: swim to the waypoint itself
            self.cross_track = tr.cross
            return math.atan2(b[1] - est.y, b[0] - est.x), cfg.cruise_frequency
        if near or tr.to_go <= cfg.switch_distance:
            self.passed.append(now)
            self.segment += 1
            self.los.reset()
            if self.segment >= len(self._segments):
                if self.loop:
                    self.laps += 1
                    self.lap_start = len(self.passed)
                    lap = [
                        (p, q)
                        for p, q in zip(
                            [*self.waypoints],
                            [*self.waypoints[1:], self.waypoints[0]],
                            strict=True,
                        )
                        if math.dist(p, q) > 1e-9
                    ]
                    self._segments = lap or self._segments
                    self.segment = 0
                else:
                    return self._toward(est, self.waypoints[-1], now)
            a, b = self._segments[self.segment]
            tr = track(est.position, a, b)
        self.cross_track = tr.cross
        return self.los.heading(tr, dt), cfg.cruise_frequency

    def _fence(self, est, desired):
        """The desired heading, or the bearing of the tank centre while the predicted
        position is within the margin (with a hysteresis of a quarter margin)."""
        cfg = self.config
        # the velocity over whole periods spanning at least FENCE_WINDOW_S: a turn in place
        # swings the head fast within a cycle but moves it little over several
        period = self.period
        est = (
            self.filter.estimate(period * max(1, math.ceil(FENCE_WINDOW_S / period - 1e-9)), est.t)
            or est
        )
        # a turn in place swings the head round an arc: its velocity says nothing of where
        # the fish goes, so only the position now is checked
        horizon = 0.0 if self.turning else cfg.fence_horizon
        # no further than the point it is sent to: a goal, or the end of the segment
        target = self.goal if self.mode == Mode.GOTO else self._segment_end()
        if target is not None and est.speed > 1e-6:
            horizon = min(horizon, math.dist(est.position, target) / est.speed)
        ahead = (est.x + est.vx * horizon, est.y + est.vy * horizon)
        margin = self.tank.margin
        if self.fenced:
            # held until the fish has turned (no turn in place under way) and swum a body
            # length clear of the margin: a turn back towards the wall swings the tail, which
            # trails a body length behind the head, at the wall
            clear = margin + FENCE_RELEASE_BODY_LENGTHS * self.body_length
            trip = (
                self.turning
                or min(self.tank.clearance(ahead), self.tank.clearance(est.position)) < clear
            )
        else:
            inward = self.tank.inward(est.position)
            outward = est.vx * math.cos(inward) + est.vy * math.sin(inward) < 0
            trip = self.tank.clearance(ahead) < margin and (
                outward or self.tank.clearance(est.position) < margin
            )
        if trip:
            if not self.fenced:
                self.heading_ctl.reset()
                self.turning = 0  # a new desired heading: the turn's side is chosen afresh
                self.reason = (
                    f'predicted position ({ahead[0]:.2f}, {ahead[1]:.2f}) m within '
                    f'the {margin:g} m margin: '
                    + ('turning to the tank centre' if cfg.fence_action == 'turn' else 'stopped')
                )
            self.fenced = True
            self.status = Status.FENCE
            return self.tank.inward(est.position)
        if self.fenced:
            self.fenced = False
            self.turning = 0
            self.status, self.reason = Status.SWIMMING, ''
        return desired

    def _segment_end(self):
        if self.mode != Mode.PATH or not self.waypoints:
            return None
        if self._segments and self.segment < len(self._segments):
            return self._segments[self.segment][1]
        return self.waypoints[-1]

    def _steer(self, est, desired, frequency, dt):
        """The gait command that turns the swimming direction towards ``desired``."""
        cfg = self.config
        error = wrap(desired - est.heading)
        degrees = abs(math.degrees(error))
        if self.turning and degrees < cfg.turn_exit:
            self.turning = 0
            self.heading_ctl.reset()
        elif not self.turning and degrees > cfg.turn_enter:
            self.turning = 1 if error > 0 else -1
        if self.turning:
            return turn_command(cfg.turn_motion, self.turning, cfg.turn_frequency)
        B = self.heading_ctl.update(error, dt, est.yaw_rate)
        return {
            'motion': 'cruising_straight',
            'B': round(B, DIGITS),
            'M': cfg.cruise_amplitude,
            'frequency': round(frequency, DIGITS),
        }

    def _finish(self, status, reason, now):
        self.status, self.reason = status, reason
        self.finished = now

    def _send(self, command, now, urgent=False):
        """``command`` as text if it differs enough from the last and the rate allows
        (``urgent``: going safe, which does not wait for the rate)."""
        last = self.last_command
        if last is not None and _close(command, last):
            return None
        if not urgent and now - self.last_command_time < 1.0 / self.config.command_rate:
            return None
        self.last_command = dict(command)
        self.last_command_time = now
        self.commands_sent += 1
        self.gait = GaitCommand.from_data(dict(command)).resolve(self.gait)
        return command_text(command) if self.text_commands else dict(command)

    # --- the state ------------------------------------------------------------------------
    def progress(self):
        """(fraction done 0..1 or None, distance to go in m or None)."""
        est = self.estimate
        if self.mode == Mode.GOTO and self.goal is not None:
            if est is None:
                return None, None
            d = math.dist(est.position, self.goal)
            return (1.0 if self.status in ARRIVED else None), d
        if self.mode == Mode.PATH and self.waypoints:
            n = len(self.waypoints)
            if not self._segments or est is None:
                return 0.0, None
            if self.segment >= len(self._segments):
                return 1.0, math.dist(est.position, self.waypoints[-1])
            a, b = self._segments[self.segment]
            rest = polyline_length([b for _, b in self._segments[self.segment :]])
            to_go = max(0.0, track(est.position, a, b).to_go) + rest
            done = (
                min(len(self.passed), n) / n
                if not self.loop
                else (len(self.passed) - self.lap_start) / n
            )
            return min(1.0, done), to_go
        return None, None

    def state(self, now):
        """The state as a plain dict (the node publishes it as YAML on ``pilot/state``)."""
        done, to_go = self.progress()
        est = self.estimate
        out = {
            'time': round(now, 4),
            'mode': self.mode.value,
            'status': self.status.value,
            'reason': self.reason,
            'goal': None if self.goal is None else [round(v, 4) for v in self.goal],
            'heading_goal_deg': (
                None if self.goal_heading is None else round(math.degrees(self.goal_heading), 2)
            ),
            'waypoints': len(self.waypoints),
            'waypoints_passed': len(self.passed),
            'loop': self.loop,
            'laps': self.laps,
            'progress': None if done is None else round(done, 4),
            'distance_to_go_m': None if to_go is None else round(to_go, 4),
            'cross_track_m': None if self.cross_track is None else round(self.cross_track, 4),
            # integral LOS's sigma * y_int: the offset it steers as if the fish were that far
            # further left of the line (positive: it crabs right, into a current from the right)
            'los_integral_m': round(self.los.sigma * self.los.y_int, 4),
            'turning': self.turning != 0,
            'fence': self.fenced,
            'pose': 'lost' if self.lost else 'ok',
            'last_pose_time': self.last_pose_time,
            'position': None if est is None else [round(est.x, 4), round(est.y, 4)],
            'heading_deg': None if est is None else round(math.degrees(wrap(est.heading)), 2),
            'speed_m_s': None if est is None else round(est.speed, 4),
            'poses_dropped': self.filter.dropped,
            'commands_sent': self.commands_sent,
            'controller': self.config.controller,
            'policy_faults': self.policy_faults,
            'command': self.last_command,
            'switch': self.switch,
            'velocity': self._velocity_state(now),
            'request': {
                'count': self.request_info.count,
                'text': self.request_info.text,
                'result': self.request_info.result,
                'reason': self.request_info.reason,
            },
        }
        return out

    def _velocity_state(self, now):
        def pair(p):
            return None if p is None else [round(float(p[0]), 4), round(float(p[1]), 4)]

        near = self.velocity_target
        return {
            'commanded': pair(self.velocity),
            'source': self.velocity_source,
            'age_s': (
                None if self.velocity is None else round(max(0.0, now - self.velocity_time), 3)
            ),
            'target': None if near is None else pair((near.speed, near.yaw_rate)),
            'clamped': bool(near and near.clamped),
            'reference': pair(self.velocity_ctl.reference),
            'measured': pair(self.velocity_measured),
            'commands': self.velocity_commands,
            'ignored': sorted(self.velocity_ignored),
            'note': self.velocity_note,
            'refused': self.velocity_refused,
            'refusal': self.velocity_refusal,
        }

    def path_points(self):
        """The polyline to show: the current segments (or the waypoints), as (x, y)."""
        if self._segments:
            return [self._segments[0][0], *(b for _, b in self._segments)]
        if self.goal is not None:
            return [self.goal]
        return list(self.waypoints)


def command_text(command):
    """A gait command mapping as one line of YAML (flow style)."""
    return yaml.safe_dump(dict(command), default_flow_style=True, sort_keys=False).strip()


def turn_command(motion, direction, frequency):
    """The turn-in-place gait turning left (``direction`` +1) or right (-1)."""
    gait = PRESETS[motion]
    B, R = gait.B, gait.R
    if (direction > 0) == (B > 0):  # a positive B turns right; mirror it: B -> -B, R -> 1/R
        B, R = -B, 1.0 / R
    return {'motion': motion, 'B': B, 'R': round(R, 6), 'frequency': frequency}


def check_waypoints(points, tank):
    """Waypoints as a list of (x, y) floats, or :class:`PilotError` naming the bad one."""
    try:
        points = [(float(p[0]), float(p[1])) for p in points]
    except (TypeError, ValueError, IndexError):
        raise PilotError('waypoints must be pairs of numbers (x, y) in m') from None
    if not points:
        raise PilotError('a path needs at least one waypoint')
    if len(points) > MAX_WAYPOINTS:
        raise PilotError(f'a path holds at most {MAX_WAYPOINTS} waypoints, received {len(points)}')
    for i, p in enumerate(points):
        why = tank.why_not(p, f'waypoint {i + 1}')
        if why:
            raise PilotError(why)
    return points


def load_path(path):
    """Waypoints and the loop flag from a YAML path file.

    The file holds ``waypoints: [[x, y], ...]`` (m, in ``tank``) and optionally
    ``loop: true``; a bare list of pairs is taken too.
    """
    try:
        with open(path) as fh:
            data = yaml.safe_load(fh)
    except OSError as exc:
        raise PilotError(f'cannot read the path file {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise PilotError(f'the path file {path} is not YAML: {exc}') from None
    if isinstance(data, list):
        data = {'waypoints': data}
    if not isinstance(data, dict) or 'waypoints' not in data:
        raise PilotError(
            f'{path}: expected a mapping with waypoints: [[x, y], ...] (m) and '
            'optionally loop: true'
        )
    unknown = sorted(set(data) - {'waypoints', 'loop'})
    if unknown:
        raise PilotError(
            f'{path}: unknown key(s) {", ".join(unknown)}; a path file holds waypoints and loop'
        )
    points = data['waypoints']
    if not isinstance(points, list) or not all(
        isinstance(p, (list, tuple)) and len(p) == 2 for p in points
    ):
        raise PilotError(f'{path}: waypoints must be a list of [x, y] pairs (m)')
    loop = data.get('loop', False)
    if not isinstance(loop, bool):
        raise PilotError(f'{path}: loop must be true or false, received {loop!r}')
    for i, p in enumerate(points):
        if not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in p
        ):
            raise PilotError(f'{path}: waypoint {i + 1} {p} is not a pair of finite numbers')
    return [tuple(map(float, p)) for p in points], loop


def _number(text, what):
    try:
        value = float(text)
    except ValueError:
        raise PilotError(f'{what} must be a number, received {text!r}') from None
    if not math.isfinite(value):
        raise PilotError(f'{what} must be finite, received {text!r}')
    return value


def _close(a, b):
    if set(a) != set(b):
        return False
    for key, value in a.items():
        other = b[key]
        if key == 'B':
            if abs(value - other) >= B_DEADBAND:
                return False
        elif value != other:
            return False
    return True
