"""What to send to the board and when: the driver's safety logic, free of ROS and serial.

The controller turns joint targets (rad) into frames of the board protocol and decides when
to send them. Its states:

``waiting``
    At start-up and after an e-stop is released: nothing is sent until a target arrives or
    :meth:`ServoController.neutral` is called. Nothing moves.
``running``
    Targets are limited (angle and pulse limits, then the per-joint rate limit) and sent,
    at most ``send_rate`` times a second; a target that arrives early is sent when the
    send period has passed.
``timed_out``
    No target for ``command_timeout`` seconds. ``on_timeout`` says what then happens:
    ``hold`` keeps the last commanded pulses (nothing more is sent), ``neutral`` moves every
    joint to its neutral pulse at the rate limit, ``limp`` stops the pulses (the servos go
    slack). The next target resumes ``running`` from where the joints were commanded.
``estop``
    The e-stop is engaged: neutral is sent at once (no rate limit) and targets are ignored
    until it is released, after which the controller waits for a new target.

Every method takes ``timestamp`` (monotonic seconds) so tests can drive it without a clock.
A frame never carries a NaN or infinite pulse: non-finite targets are refused whole.
"""

import math

import numpy as np

from fish_servo_driver.errors import ServoError

ON_TIMEOUT = ('hold', 'neutral', 'limp')
STATES = ('waiting', 'running', 'timed_out', 'estop')


class ServoController:
    """Safety and rate logic between joint targets and board frames.

    Args:
        calibration: a :class:`~fish_servo_driver.calibration.Calibration`.
        protocol: a :class:`~fish_servo_driver.protocols.BoardProtocol`.
        command_timeout: seconds without a target before ``on_timeout`` acts.
        on_timeout: ``'hold'``, ``'neutral'`` or ``'limp'``.
        send_rate: most frames a second (Hz).
    """

    def __init__(self, calibration, protocol, command_timeout=0.5, on_timeout='hold',
                 send_rate=100.0):
        if on_timeout not in ON_TIMEOUT:
            raise ServoError(f'on_timeout must be one of {", ".join(ON_TIMEOUT)}, received '
                             f'{on_timeout!r}')
        if not (math.isfinite(command_timeout) and command_timeout > 0):
            raise ServoError(f'command_timeout must be > 0 s, received {command_timeout}')
        if not (math.isfinite(send_rate) and send_rate > 0):
            raise ServoError(f'send_rate must be > 0 Hz, received {send_rate}')
        low, high = protocol.pulse_range_us
        if np.any(calibration.min_us < low) or np.any(calibration.max_us > high):
            raise ServoError(
                f'calibration pulse limits {list(calibration.min_us)}..{list(calibration.max_us)}'
                f' us exceed what {protocol.name} can send ({low}..{high} us)')
        for ch in calibration.channels:
            protocol.check_channel(ch)
        self.cal = calibration
        self.protocol = protocol
        self.command_timeout = float(command_timeout)
        self.on_timeout = on_timeout
        self.period = 1.0 / float(send_rate)
        self.state = 'waiting'
        n = len(calibration)
        self.desired = np.zeros(n)  # limited targets, rad
        self.commanded = None  # angles last sent, rad (None: nothing sent, or limp)
        self.measured = None  # angles read back, rad
        self.limp_sent = False
        self._pending = False
        self._last_target_time = None
        self._last_send_time = None
        self._target_stamp = None
        self.targets_received = 0
        self.targets_refused = 0
        self.targets_ignored = 0  # while the e-stop is engaged
        self.clamp_events = np.zeros(n, dtype=int)
        self.rate_limit_events = np.zeros(n, dtype=int)
        self.last_clamp = ''
        self.last_refusal = ''
        self.timeouts = 0
        self.frames_sent = 0

    # --- inputs ------------------------------------------------------------------------

    def on_targets(self, angles, timestamp):
        """A new set of joint targets (rad, calibration order). Returns False if refused."""
        angles = np.asarray(angles, dtype=float)
        if angles.shape != self.desired.shape or not np.all(np.isfinite(angles)):
            self.targets_refused += 1
            self.last_refusal = (f'expected {self.desired.size} finite angles, received '
                                 f'{angles.tolist()}')
            return False
        if self.state == 'estop':
            self.targets_ignored += 1
            return True
        limited, clamped = self.cal.limit_angles(angles)
        if np.any(clamped):
            self.clamp_events += clamped
            j = [self.cal.names[i] for i in np.flatnonzero(clamped)]
            self.last_clamp = (f'{", ".join(j)}: {angles[clamped].round(4).tolist()} rad '
                               f'clamped to {limited[clamped].round(4).tolist()}')
        self.desired = limited
        self.targets_received += 1
        self._last_target_time = timestamp
        self._target_stamp = timestamp
        self._pending = True
        if self.state in ('waiting', 'timed_out'):
            self.state = 'running'
        return True

    def on_estop(self, engaged, timestamp):
        """Engage or release the e-stop. Engaging returns the neutral frame to send now."""
        if engaged:
            was = self.state
            self.state = 'estop'
            if was != 'estop' or self.commanded is None or np.any(self.commanded != 0):
                return self._frame_for(np.zeros_like(self.desired), timestamp)
            return None
        if self.state == 'estop':
            self.state = 'waiting'
            self._pending = False
        return None

    def neutral(self, timestamp):
        """An explicit neutral (a service call): send neutral now, then wait for targets."""
        if self.state == 'estop':
            return None
        self.state = 'waiting'
        self._pending = False
        return self._frame_for(np.zeros_like(self.desired), timestamp)

    def on_positions(self, pulses_by_channel):
        """Positions read back from the board ({channel: us}; 0 = no pulses)."""
        pulses = np.array([pulses_by_channel.get(ch, np.nan) for ch in self.cal.channels])
        angles = self.cal.to_angles(pulses)
        angles[pulses == 0] = np.nan
        self.measured = angles

    # --- output ------------------------------------------------------------------------

    def poll(self, timestamp):
        """The frame to send now, or None. Call it on every target and at the send rate."""
        if self.state == 'estop' or self.state == 'waiting':
            return None
        if self.state == 'running' and timestamp - self._last_target_time >= (
                self.command_timeout):
            self.state = 'timed_out'
            self.timeouts += 1
            if self.on_timeout == 'limp':
                return self._limp_frame(timestamp)
            if self.on_timeout == 'neutral':
                self.desired = np.zeros_like(self.desired)
                self._pending = True
            else:
                self._pending = False
        if self.state == 'timed_out' and self.on_timeout != 'neutral':
            return None
        if not self._pending:
            return None
        if self._last_send_time is not None and (
                timestamp - self._last_send_time < self.period * (1 - 1e-6)):
            return None
        return self._step(timestamp)

    def age_of_sent_target(self, timestamp):
        return None if self._target_stamp is None else timestamp - self._target_stamp

    def _start_angles(self):
        if self.commanded is not None:
            return self.commanded
        if self.measured is not None and np.all(np.isfinite(self.measured)):
            return self.measured
        return np.zeros_like(self.desired)

    def _step(self, timestamp):
        previous = self._start_angles()
        dt = self.period if self._last_send_time is None else min(
            timestamp - self._last_send_time, self.command_timeout)
        angles, slowed = self.cal.rate_limit(previous, self.desired, dt)
        self.rate_limit_events += slowed
        self._pending = bool(np.any(slowed))
        return self._frame_for(angles, timestamp)

    def _frame_for(self, angles, timestamp):
        pulses = self.cal.to_pulses(angles)
        if not np.all(np.isfinite(pulses)):  # cannot happen after the checks; never send it
            raise ServoError(f'refusing to send non-finite pulses {pulses.tolist()}')
        frame = self.protocol.set_targets(dict(zip(self.cal.channels, pulses.tolist(),
                                                   strict=True)))
        self.commanded = self.cal.to_angles(pulses)
        self.limp_sent = False
        self._last_send_time = timestamp
        self.frames_sent += 1
        return frame

    def _limp_frame(self, timestamp):
        self.commanded = None
        self.limp_sent = True
        self._pending = False
        self._last_send_time = timestamp
        self.frames_sent += 1
        return self.protocol.limp(self.cal.channels)

    def commanded_pulses(self):
        return None if self.commanded is None else self.cal.to_pulses(self.commanded)
