"""Lynxmotion SSC-32 / SSC-32U text commands (SSC-32U user guide, "Command Formatting").

Commands are ASCII and end with a carriage return (``\\r``); spaces between fields are
allowed. The board does not acknowledge commands; only queries answer.

=============================================  ==========================================
command                                        does
=============================================  ==========================================
``#<ch>P<pw>[S<spd>] ... [T<time>]\\r``         group move: pulse 500-2500 us per channel,
                                               optional speed (us/s), the whole group
                                               arriving together after ``time`` ms
``#<ch>P0\\r``                                  pulse width 0: no pulses (the servo goes
                                               limp; ``#<ch>L``, output low, does the same)
``QP<ch> [QP<ch> ...]\\r``                       one reply byte per channel: pulse / 10 us
``Q\\r``                                        reply ``.`` (move done) or ``+`` (moving)
``VER\\r``                                      the firmware version text
=============================================  ==========================================
"""

from fish_servo_driver.errors import ProtocolError
from fish_servo_driver.protocols import BoardProtocol, Query

CR = b'\r'
PULSE_MIN_US = 500
PULSE_MAX_US = 2500
MAX_TIME_MS = 65535
#: Largest speed ``S`` the driver writes, us/s (the board takes 16 bits).
MAX_SPEED_US_S = 65535
#: QP replies in units of this many us.
QUERY_UNIT_US = 10


def decode_pulse_byte(byte):
    """A QP reply byte -> pulse in us (the board reports pulse / 10)."""
    pulse = byte * QUERY_UNIT_US
    if not (PULSE_MIN_US <= pulse <= PULSE_MAX_US) and byte != 0:
        raise ProtocolError(
            f'ssc32: QP byte {byte} means {pulse} us, outside {PULSE_MIN_US}-{PULSE_MAX_US} '
            'us: the reply is garbled'
        )
    return float(pulse)


def decode_motion(reply):
    """``Q`` reply -> True while a move is in progress."""
    reply = bytes(reply)
    if reply == b'+':
        return True
    if reply == b'.':
        return False
    raise ProtocolError(f"ssc32: a Q reply is '.' or '+', received {reply!r}")


class Ssc32Protocol(BoardProtocol):
    """The SSC-32's group move, discrete output and queries."""

    name = 'ssc32'
    resolution_us = 1.0
    pulse_range_us = (float(PULSE_MIN_US), float(PULSE_MAX_US))
    channels = 32
    move_speed = True
    board_ramp = 'S<us per second> on every move: the board ramps between frames at the rate limit'

    def set_targets(self, pulses_us, move_time_s=None, speeds_us_s=None):
        parts = []
        for ch, pulse in pulses_us.items():
            self.check_channel(ch)
            pw = int(round(pulse))
            if not (PULSE_MIN_US <= pw <= PULSE_MAX_US):
                raise ProtocolError(
                    f'ssc32: pulse on channel {ch} must be {PULSE_MIN_US}-{PULSE_MAX_US} us, '
                    f'received {pulse}'
                )
            part = f'#{ch}P{pw}'
            if speeds_us_s is not None and ch in speeds_us_s:
                speed = speeds_us_s[ch]
                if not speed > 0:
                    raise ProtocolError(
                        f'ssc32: speed on channel {ch} must be > 0 us/s, received {speed}'
                    )
                part += f'S{min(max(int(round(speed)), 1), MAX_SPEED_US_S)}'
            parts.append(part)
        if move_time_s is not None:
            parts.append(f'T{min(max(int(round(move_time_s * 1000)), 0), MAX_TIME_MS)}')
        return ''.join(parts).encode('ascii') + CR

    def limp(self, channels):
        parts = []
        for ch in channels:
            self.check_channel(ch)
            parts.append(f'#{ch}P0')
        return ''.join(parts).encode('ascii') + CR

    def position_query(self, channels):
        channels = list(channels)
        for ch in channels:
            self.check_channel(ch)
        request = ' '.join(f'QP{ch}' for ch in channels).encode('ascii') + CR

        def decode(reply):
            reply = bytes(reply)
            if len(reply) != len(channels):
                raise ProtocolError(
                    f'ssc32: {len(channels)} QP queries answer {len(channels)} bytes, '
                    f'received {len(reply)}'
                )
            return {ch: decode_pulse_byte(b) for ch, b in zip(channels, reply, strict=True)}

        return Query(request, len(channels), decode, 'positions')

    def motion_query(self):
        return Query(b'Q' + CR, 1, decode_motion, 'motion')
