"""Pololu Maestro serial protocol: compact and Pololu forms (Maestro user's guide, 5.e).

Compact protocol: a command byte with its top bit set, then 7-bit data bytes. Pololu protocol:
0xAA, the device number (default 12), the command byte with its top bit cleared, then the same
data; it lets several boards share one line. Targets and positions are in quarter-
microseconds; a 14-bit value goes as its low 7 bits, then its high 7 bits. Replies are
full 8-bit bytes, low byte first.

=================  ======  ==============================  ================================
command            byte    data                            reply
=================  ======  ==============================  ================================
Set Target         0x84    channel, target low7, high7     none (target 0: pulses off)
Set Speed          0x87    channel, speed low7, high7      none (0.25 us / 10 ms; 0 = none)
Set Acceleration   0x89    channel, accel low7, high7      none (0.25 us / 10 ms / 80 ms)
Get Position       0x90    channel                         position low8, high8 (0.25 us)
Get Moving State   0x93    -                               0x00 or 0x01
Get Errors         0xA1    -                               errors low8, high8 (then clear)
Go Home            0xA2    -                               none
=================  ======  ==============================  ================================

The optional 7-bit CRC of the Maestro is not used (it is off by default on the board).
"""

from fish_servo_driver.errors import ProtocolError, ServoError
from fish_servo_driver.protocols import BoardProtocol, Query

SET_TARGET = 0x84
SET_SPEED = 0x87
SET_ACCELERATION = 0x89
GET_POSITION = 0x90
GET_MOVING_STATE = 0x93
GET_ERRORS = 0xA1
GO_HOME = 0xA2
POLOLU_START = 0xAA
DEFAULT_DEVICE_NUMBER = 12

#: Data bytes after each command byte (the board's parser uses the same table).
DATA_LENGTH = {
    SET_TARGET: 3,
    SET_SPEED: 3,
    SET_ACCELERATION: 3,
    GET_POSITION: 1,
    GET_MOVING_STATE: 0,
    GET_ERRORS: 0,
    GO_HOME: 0,
}
#: Reply length of each query command.
REPLY_LENGTH = {GET_POSITION: 2, GET_MOVING_STATE: 1, GET_ERRORS: 2}

#: Bits of the Get Errors reply (Maestro user's guide, 4.e "Errors").
ERROR_BITS = {
    0: 'serial signal error (a stop bit was wrong: check the baud rate and wiring)',
    1: 'serial overrun error (the board could not keep up: lower the send rate)',
    2: 'serial buffer full (the board could not keep up: lower the send rate)',
    3: 'serial CRC error',
    4: 'serial protocol error (bad command or data byte: check the protocol setting)',
    5: 'serial timeout error (the board saw no command for its serial timeout)',
    6: 'script stack error',
    7: 'script call stack error',
    8: 'script program counter error',
}
#: Largest 14-bit value (a target or speed).
MAX_14_BIT = 0x3FFF


def quarter_us(pulse_us):
    """Pulse in us -> the Maestro's integer quarter-microseconds (rounded)."""
    return int(round(float(pulse_us) * 4.0))


def split_14_bit(value):
    """A 14-bit value as its (low 7 bits, high 7 bits) data bytes."""
    if not (0 <= value <= MAX_14_BIT):
        raise ServoError(f'maestro: a value must fit 14 bits (0..{MAX_14_BIT}), received {value}')
    return value & 0x7F, (value >> 7) & 0x7F


def decode_u16(reply, what):
    """A little-endian 16-bit reply (two full bytes, low first)."""
    reply = bytes(reply)
    if len(reply) != 2:
        raise ProtocolError(
            f'maestro: a {what} reply is 2 bytes, received {len(reply)} ({reply.hex(" ")}): '
            'the board answered late or the line dropped bytes'
        )
    return reply[0] | (reply[1] << 8)


def decode_position(reply):
    """Get Position reply -> pulse in us (0.0 means the channel sends no pulses)."""
    value = decode_u16(reply, 'position')
    if value > MAX_14_BIT:
        raise ProtocolError(
            f'maestro: position {value} quarter-us is beyond any 14-bit target: the reply '
            f'is garbled ({bytes(reply).hex(" ")})'
        )
    return value / 4.0


def decode_errors(reply):
    """Get Errors reply -> (code, [descriptions of the bits set])."""
    code = decode_u16(reply, 'errors')
    unknown = code & ~((1 << (max(ERROR_BITS) + 1)) - 1)
    if unknown:
        raise ProtocolError(
            f'maestro: error bits 0x{unknown:04x} are not defined: the reply is garbled '
            f'({bytes(reply).hex(" ")})'
        )
    return code, [text for bit, text in ERROR_BITS.items() if code & (1 << bit)]


def decode_moving_state(reply):
    reply = bytes(reply)
    if len(reply) != 1 or reply[0] not in (0, 1):
        raise ProtocolError(
            f'maestro: a moving-state reply is one byte 0 or 1, received '
            f'{reply.hex(" ") or "nothing"}'
        )
    return bool(reply[0])


class MaestroProtocol(BoardProtocol):
    """The Maestro's serial commands; ``device_number`` selects the Pololu protocol form.

    Args:
        device_number: None for the compact protocol, else 0..127 (Pololu protocol).
    """

    resolution_us = 0.25
    pulse_range_us = (0.25, MAX_14_BIT / 4.0)
    channels = 24
    board_ramp = (
        'Set Speed per channel on every connect (board_speed_limit): the board '
        'ramps at the rate limit'
    )

    def __init__(self, device_number=None):
        if device_number is not None and not (
            isinstance(device_number, int) and 0 <= device_number <= 127
        ):
            raise ServoError(f'maestro: device number must be 0..127, received {device_number!r}')
        self.device_number = device_number
        self.name = 'maestro' if device_number is None else 'maestro_pololu'

    def command(self, command_byte, *data):
        """One command in this protocol's form (compact or Pololu)."""
        if any(not (0 <= d <= 0x7F) for d in data):
            raise ServoError(f'maestro: data bytes are 7-bit, received {list(data)}')
        if self.device_number is None:
            return bytes([command_byte, *data])
        return bytes([POLOLU_START, self.device_number, command_byte & 0x7F, *data])

    def set_target(self, channel, pulse_us):
        """Set Target (0x84) in quarter-us; pulse 0 stops the channel's pulses."""
        self.check_channel(channel)
        return self.command(SET_TARGET, channel, *split_14_bit(quarter_us(pulse_us)))

    def set_targets(self, pulses_us, move_time_s=None, speeds_us_s=None):
        return b''.join(self.set_target(ch, p) for ch, p in pulses_us.items())

    def limp(self, channels):
        return b''.join(self.set_target(ch, 0.0) for ch in channels)

    def set_speed(self, channel, us_per_s):
        """Set Speed (0x87): a limit in 0.25 us per 10 ms (us/s / 25); 0 = no limit."""
        self.check_channel(channel)
        # at least 1 unit: 0 would mean no limit at all
        units = min(max(int(round(us_per_s / 25.0)), 1), MAX_14_BIT) if us_per_s > 0 else 0
        return self.command(SET_SPEED, channel, *split_14_bit(units))

    def set_speeds(self, speeds_us_s):
        return b''.join(self.set_speed(ch, s) for ch, s in speeds_us_s.items())

    def set_acceleration(self, channel, units):
        """Set Acceleration (0x89), 0..255 in 0.25 us / 10 ms / 80 ms; 0 = no limit."""
        self.check_channel(channel)
        if not (isinstance(units, int) and 0 <= units <= 255):
            raise ServoError(f'maestro: acceleration is 0..255, received {units!r}')
        return self.command(SET_ACCELERATION, channel, *split_14_bit(units))

    def go_home(self):
        return self.command(GO_HOME)

    def position_query(self, channels):
        channels = list(channels)
        for ch in channels:
            self.check_channel(ch)
        request = b''.join(self.command(GET_POSITION, ch) for ch in channels)

        def decode(reply):
            reply = bytes(reply)
            if len(reply) != 2 * len(channels):
                raise ProtocolError(
                    f'maestro: {len(channels)} positions need {2 * len(channels)} reply '
                    f'bytes, received {len(reply)}'
                )
            return {ch: decode_position(reply[2 * i : 2 * i + 2]) for i, ch in enumerate(channels)}

        return Query(request, 2 * len(channels), decode, 'positions')

    def error_query(self):
        return Query(self.command(GET_ERRORS), 2, decode_errors, 'errors')

    def moving_query(self):
        return Query(self.command(GET_MOVING_STATE), 1, decode_moving_state, 'moving')
