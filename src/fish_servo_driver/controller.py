"""What to send to the board and when: the driver's safety logic, free of ROS and serial.

The controller turns joint targets (rad) into frames of the board protocol and decides when
to send them. At its heart is a motion generator: the commanded angle of every joint moves
towards its goal by at most ``max_speed_rad_s`` times the time since the last frame, that
time capped at one send period, and frames keep going out at ``send_rate`` while any joint
is still on its way. So between any two consecutive frames no joint moves more than
``max_speed_rad_s / send_rate`` (plus the board's pulse resolution), whatever the targets
do: a target after a pause, a burst, a clamp or a timeout starts a ramp, never a jump.

Its states:

``waiting``
    At start-up and after an e-stop is released: nothing is sent until a target arrives or
    :meth:`ServoController.neutral` is called (which ramps to neutral). Nothing moves.
``running``
    Targets are limited (angle and pulse limits) and ramped towards at the rate limit.
``timed_out``
    No target for ``command_timeout`` seconds. ``on_timeout`` says what then happens:
    ``hold`` stops the ramp where it is and keeps the pulses (nothing more is sent),
    ``neutral`` ramps every joint to its neutral pulse at the rate limit, ``limp`` stops the
    pulses (the servos go slack). The next target resumes ``running`` and ramps from where
    the joints were commanded.
``estop``
    The e-stop is engaged: neutral is sent at once and targets are ignored until it is
    released, after which the controller waits for a new target (which ramps from neutral).
    This is the one move that is not rate limited: an e-stop is pressed when the fish must
    stop *now* (a hand in the tank, a tangled tether, a runaway gait), so reaching the rest
    shape in one frame outranks sparing the servos, and it must not depend on the driver
    keeping a ramp going. On a Maestro with ``board_speed_limit`` the board still limits it.
``stopping``, ``stopped``
    :meth:`ServoController.shutdown` (the driver is stopping) with ``on_shutdown``:
    ``neutral`` ramps to neutral at the rate limit, waits ``SETTLE_S`` for the servos to get
    there, then stops the pulses; ``limp`` stops the pulses at once; ``hold`` sends nothing
    (the servos keep their last pulse, powered). ``stopped`` sends nothing more.

Every method takes ``timestamp`` (monotonic seconds) so tests drive it with a made-up clock.
A frame never carries a NaN or infinite pulse: non-finite targets are refused whole.
"""

import math

import numpy as np

from fish_msgs_py.diagnostics import Refusals
from fish_servo_driver.errors import ServoError

ON_TIMEOUT = ('hold', 'neutral', 'limp')
ON_SHUTDOWN = ('neutral', 'limp', 'hold')
STATES = ('waiting', 'running', 'timed_out', 'estop', 'stopping', 'stopped')
#: A frame is due this fraction of a period early (timer jitter), its step still as short
#: as the time since the last frame allows.
DUE_EARLY = 0.25
#: Seconds at neutral before the shutdown ramp stops the pulses (the servo's own travel of
#: the last step: 0.2 rad at 60 degrees per 0.1 s is 20 ms).
SETTLE_S = 0.1
#: One frame may move a joint by at most this fraction of its pulse span (``min_us`` ..
#: ``max_us``): a slower send rate is no ramp but a series of jumps, refused at start-up.
MAX_STEP_FRACTION = 0.1
#: Longest ``shutdown_timeout`` of the node (s); ``fish up`` waits this long and a second
#: more after SIGINT before it escalates to SIGTERM.
MAX_SHUTDOWN_S = 5.0


class ServoController:
    """Safety and rate logic between joint targets and board frames.

    Args:
        calibration: a :class:`~fish_servo_driver.calibration.Calibration`.
        protocol: a :class:`~fish_servo_driver.protocols.BoardProtocol`.
        command_timeout: seconds without a target before ``on_timeout`` acts.
        on_timeout: ``'hold'``, ``'neutral'`` or ``'limp'``.
        send_rate: frames a second while a joint moves (Hz).
        on_shutdown: ``'neutral'``, ``'limp'`` or ``'hold'`` (see :meth:`shutdown`).
        board_ramp: also give each ramp frame the rate limit as the board's own per-move
            speed, where the protocol has one (the SSC-32's ``S``), so the board ramps
            between frames too.
        position_wait_s: with a board that reports its positions, how long the first ramp
            (at start-up, after a reconnect) waits for a read-back to start from, s; the
            servos may still hold a pose (a driver restarted mid-swim). 0: no wait.
    """

    def __init__(
        self,
        calibration,
        protocol,
        command_timeout=0.5,
        on_timeout='hold',
        send_rate=100.0,
        on_shutdown='neutral',
        board_ramp=True,
        position_wait_s=0.0,
    ):
        if on_timeout not in ON_TIMEOUT:
            raise ServoError(
                f'on_timeout must be one of {", ".join(ON_TIMEOUT)}, received {on_timeout!r}'
            )
        if on_shutdown not in ON_SHUTDOWN:
            raise ServoError(
                f'on_shutdown must be one of {", ".join(ON_SHUTDOWN)}, received {on_shutdown!r}'
            )
        if not (math.isfinite(command_timeout) and command_timeout > 0):
            raise ServoError(f'command_timeout must be > 0 s, received {command_timeout}')
        if not (math.isfinite(send_rate) and send_rate > 0):
            raise ServoError(f'send_rate must be > 0 Hz, received {send_rate}')
        low, high = protocol.pulse_range_us
        if np.any(calibration.min_us < low) or np.any(calibration.max_us > high):
            raise ServoError(
                f'calibration pulse limits {list(calibration.min_us)}..{list(calibration.max_us)}'
                f' us exceed what {protocol.name} can send ({low}..{high} us)'
            )
        for ch in calibration.channels:
            protocol.check_channel(ch)
        _check_ramp(calibration, float(send_rate))
        self.cal = calibration
        self.protocol = protocol
        self.command_timeout = float(command_timeout)
        self.on_timeout = on_timeout
        self.on_shutdown = on_shutdown
        self.period = 1.0 / float(send_rate)
        self.speeds_us_s = calibration.speeds_us_s()
        self.board_ramp = bool(board_ramp) and protocol.move_speed
        self.state = 'waiting'
        n = len(calibration)
        self.desired = np.zeros(n)  # the goal of the ramp: limited targets or neutral, rad
        self.commanded = None  # the ramp's angles, last sent, rad (None: nothing sent, limp)
        self.measured = None  # angles read back, rad
        self.limp_sent = False
        self._goal = None  # None (send nothing), 'targets' or 'neutral'
        self._new_target = False
        self._resume = None  # the commanded angles before the servos went limp
        self._reached_at = None  # when the shutdown ramp reached neutral
        self._last_target_time = None
        self._last_send_time = None
        self.position_wait_s = float(position_wait_s)
        self._wait_position_until = None  # set by :meth:`expect_position`
        self._wait_position_since = None
        self.measured_at = None
        self.reconnects = 0
        self.targets_received = 0
        self.refusals = Refusals()
        self.targets_ignored = 0  # while the e-stop is engaged or the driver stops
        self.clamp_events = np.zeros(n, dtype=int)
        self.rate_limit_events = np.zeros(n, dtype=int)
        self.last_clamp = ''
        self.timeouts = 0
        self.frames_sent = 0

    @property
    def targets_refused(self):
        return self.refusals.count

    @property
    def last_refusal(self):
        return self.refusals.last

    # --- inputs ------------------------------------------------------------------------

    def on_targets(self, angles, timestamp):
        """A new set of joint targets (rad, calibration order). Returns False if refused."""
        angles = np.asarray(angles, dtype=float)
        if angles.shape != self.desired.shape or not np.all(np.isfinite(angles)):
            self.refusals.note(
                f'expected {self.desired.size} finite angles, received {angles.tolist()}'
            )
            return False
        if self.state in ('estop', 'stopping', 'stopped'):
            self.targets_ignored += 1
            return True
        limited, clamped = self.cal.limit_angles(angles)
        if np.any(clamped):
            self.clamp_events += clamped
            j = [self.cal.names[i] for i in np.flatnonzero(clamped)]
            self.last_clamp = (
                f'{", ".join(j)}: {angles[clamped].round(4).tolist()} rad '
                f'clamped to {limited[clamped].round(4).tolist()}'
            )
        self.desired = limited
        self.targets_received += 1
        self._last_target_time = timestamp
        self._goal = 'targets'
        self._new_target = True
        self.state = 'running'
        return True

    def on_estop(self, engaged, timestamp):
        """Engage or release the e-stop. Engaging returns the neutral frame to send now."""
        if engaged:
            if self.state == 'stopped':
                return None
            was = self.state
            self.state = 'estop'
            self._goal = None
            self.desired = np.zeros_like(self.desired)
            if was != 'estop' or self.commanded is None or np.any(self.commanded != 0):
                return self._frame_for(self.desired.copy(), timestamp, board_ramp=False)
            return None
        if self.state == 'estop':
            self.state = 'waiting'
            self._new_target = False
        return None

    def neutral(self, timestamp):
        """An explicit neutral (a service call): ramp to neutral, then wait for targets.

        :meth:`poll` sends the ramp; raises :class:`ServoError` while the e-stop is engaged
        or the driver stops.
        """
        if self.state in ('estop', 'stopping', 'stopped'):
            raise ServoError(
                'e-stop engaged: release it first'
                if self.state == 'estop'
                else 'the driver is stopping'
            )
        self.state = 'waiting'
        self._goal = 'neutral'
        self._new_target = False
        self.desired = np.zeros_like(self.desired)

    def shutdown(self, timestamp):
        """The driver stops: begin ``on_shutdown``. Returns the first frame (or None).

        Call :meth:`poll` at the send rate until :attr:`done`; :meth:`shutdown_time` bounds
        how long that takes.
        """
        if self.state in ('stopping', 'stopped'):
            return None
        if self.on_shutdown == 'hold' or (self.on_shutdown == 'limp' and self.limp_sent):
            self.state, self._goal = 'stopped', None
            return None
        if self.on_shutdown == 'limp' or self.commanded is None:
            # nothing is powered (never sent, or already limp): pulses off is all there is
            self.state, self._goal = 'stopped', None
            return self._limp_frame(timestamp)
        self.state, self._goal = 'stopping', 'neutral'
        self.desired = np.zeros_like(self.desired)
        self._reached_at = None
        return self.poll(timestamp)

    @property
    def done(self):
        """True once the shutdown has sent all it will send."""
        return self.state == 'stopped'

    def shutdown_time(self):
        """Seconds :meth:`shutdown` needs from now at most (the ramp, the settle, a frame)."""
        if self.on_shutdown != 'neutral' or self.commanded is None:
            return self.period
        ramp = np.max(np.abs(self.commanded - 0.0) / self.cal.max_speed_rad_s)
        frames = math.ceil(ramp / self.period + 1e-9)
        return (frames + 2) * self.period + SETTLE_S

    def on_positions(self, pulses_by_channel, timestamp=None):
        """Positions read back from the board ({channel: us}; 0 = no pulses).

        Called from the serial link's thread: the array is built whole, then swapped in.
        """
        pulses = np.array([pulses_by_channel.get(ch, np.nan) for ch in self.cal.channels])
        angles = self.cal.to_angles(pulses)
        angles[pulses == 0] = np.nan
        self.measured = angles
        self.measured_at = timestamp

    def expect_position(self, timestamp):
        """A ramp about to start from unknown servos (start-up, a reconnect): wait up to
        ``position_wait_s`` for a read-back newer than ``timestamp`` to start from."""
        if self.position_wait_s > 0:
            self._wait_position_until = timestamp + self.position_wait_s
            self._wait_position_since = timestamp

    def on_reconnect(self, timestamp):
        """The link came back: the board may have lost power and its pulses, or missed the
        frames written into the failing port. Start the next ramp afresh: from a read-back
        (waiting for one as at start-up), else from where the joints were last commanded."""
        self.reconnects += 1
        if self.commanded is not None:
            self._resume = self.commanded
        self.commanded = None
        self.measured = None
        self.expect_position(timestamp)

    # --- output ------------------------------------------------------------------------

    def poll(self, timestamp):
        """The frame to send now, or None. Call it on every target and at the send rate."""
        if self.state == 'running' and timestamp - self._last_target_time >= (
            self.command_timeout
        ):
            self.state = 'timed_out'
            self.timeouts += 1
            self._new_target = False
            if self.on_timeout == 'limp':
                self._goal = None
                return self._limp_frame(timestamp)
            if self.on_timeout == 'neutral':
                self._goal = 'neutral'
                self.desired = np.zeros_like(self.desired)
            else:  # hold: stop the ramp where it is
                self._goal = None
                if self.commanded is not None:
                    self.desired = self.commanded.copy()
        if self._goal is None or self.state in ('estop', 'stopped'):
            return None
        if self._last_send_time is not None and (
            timestamp - self._last_send_time < self.period * (1 - DUE_EARLY)
        ):
            return None
        moving = self.commanded is None or bool(np.any(self.commanded != self.desired))
        if self.state == 'stopping' and not moving:
            if self._reached_at is None:
                self._reached_at = timestamp
            if timestamp - self._reached_at < SETTLE_S:
                return None
            self.state, self._goal = 'stopped', None
            return self._limp_frame(timestamp)
        if not (moving or self._new_target):
            return None
        if self.commanded is None and self._waiting_for_position(timestamp):
            return None
        return self._step(timestamp)

    def _waiting_for_position(self, timestamp):
        until = self._wait_position_until
        if until is None:
            return False
        at = self.measured_at
        fresh = self.measured is not None and at is not None and at >= self._wait_position_since
        if fresh or timestamp >= until:
            self._wait_position_until = None
            return False
        return True

    def _start_angles(self):
        if self.commanded is not None:
            return self.commanded
        measured = self.measured  # once: the link thread may swap in a new array
        if measured is not None and np.all(np.isfinite(measured)):
            start = measured
        elif self._resume is not None:  # limp servos in water mostly stay where they were
            start = self._resume
        else:
            start = np.zeros_like(self.desired)
        # a read-back beyond the limits: start at the nearest sendable angle (the board is
        # beyond what this driver may send; the first frame brings it inside, the one step
        # of the ramp that cannot be helped)
        return self.cal.limit_angles(start)[0]

    def _step(self, timestamp):
        previous = self._start_angles()
        dt = (
            self.period
            if self._last_send_time is None
            else min(timestamp - self._last_send_time, self.period)
        )
        angles, slowed = self.cal.rate_limit(previous, self.desired, dt)
        self.rate_limit_events += slowed
        self._new_target = False
        frame = self._frame_for(angles, timestamp, board_ramp=self.board_ramp)
        if self.state == 'stopping' and not np.any(angles != self.desired):
            self._reached_at = timestamp
        return frame

    def _frame_for(self, angles, timestamp, board_ramp):
        angles = np.asarray(angles, dtype=float)
        pulses = self.cal.to_pulses(angles)
        if not np.all(np.isfinite(pulses)):  # cannot happen after the checks; never send it
            raise ServoError(f'refusing to send non-finite pulses {pulses.tolist()}')
        speeds = (
            dict(zip(self.cal.channels, self.speeds_us_s.tolist(), strict=True))
            if board_ramp
            else None
        )
        frame = self.protocol.set_targets(
            dict(zip(self.cal.channels, pulses.tolist(), strict=True)), speeds_us_s=speeds
        )
        self.commanded = np.asarray(angles, dtype=float).copy()
        self.limp_sent = False
        self._last_send_time = timestamp
        self.frames_sent += 1
        return frame

    def _limp_frame(self, timestamp):
        if self.commanded is not None:
            self._resume = self.commanded
        self.commanded = None
        self.limp_sent = True
        self._last_send_time = timestamp
        self.frames_sent += 1
        return self.protocol.limp(self.cal.channels)


def _check_ramp(cal, send_rate):
    """Refuse a send rate whose frames would move a joint by more than a tenth of its span."""
    step = cal.max_speed_rad_s * cal.us_per_rad / send_rate
    span = cal.max_us - cal.min_us
    bad = np.flatnonzero(step > MAX_STEP_FRACTION * span)
    if bad.size:
        i = int(bad[0])
        need = cal.max_speed_rad_s[i] * cal.us_per_rad[i] / (MAX_STEP_FRACTION * span[i])
        raise ServoError(
            f'send_rate {send_rate:g} Hz is too low to ramp {cal.names[i]}: at '
            f'max_speed_rad_s {cal.max_speed_rad_s[i]:g} one frame would move it '
            f'{step[i]:.0f} us, more than a tenth of its pulse span ({span[i]:.0f} us); raise '
            f'send_rate to at least {math.ceil(need)} Hz or lower max_speed_rad_s'
        )
