"""Servo-board protocols as pure encode and decode functions.

A protocol is a module-level object with the interface of :class:`BoardProtocol`; the
registry :data:`PROTOCOLS` maps the names the driver accepts to factories. A new board (a
Dynamixel 2.0 bus, say) is a new module that subclasses :class:`BoardProtocol` and one line
in :func:`make_protocol`; the transport, the calibration and the node do not change.

Every query is a :class:`Query`: the request bytes, the exact length of the reply, and the
function that decodes it (raising :class:`~fish_servo_driver.errors.ProtocolError` on bytes
that do not decode). Pulse widths cross this interface in microseconds (float); each protocol
rounds to its own resolution.
"""

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

from fish_servo_driver.errors import ServoError


@dataclass(frozen=True)
class Query:
    """A request and how to read its reply.

    Attributes:
        request: bytes to write.
        reply_length: exact number of bytes the board answers with.
        decode: ``decode(reply_bytes) -> value``; raises ProtocolError.
        what: a short name for diagnostics (``'positions'``, ``'errors'``).
    """

    request: bytes
    reply_length: int
    decode: Callable[[bytes], object]
    what: str


class BoardProtocol(ABC):
    """Interface of a servo-board protocol (subclass it; see :mod:`.maestro`, :mod:`.ssc32`).

    Attributes:
        name: the name the driver's ``protocol`` parameter takes.
        resolution_us: the smallest pulse step the board takes, us.
        pulse_range_us: (lowest, highest) pulse the protocol can express, us.
        channels: number of channels addressable.
        move_speed: True if a move can carry its own speed (``set_targets(speeds_us_s=)``),
            so the board ramps between frames; False if the protocol ignores it.
        board_ramp: how the board itself limits the servo speed, for the docs and
            diagnostics.
    """

    name = ''
    resolution_us = 1.0
    pulse_range_us = (500.0, 2500.0)
    channels = 24
    move_speed = False
    board_ramp = "none: the driver's ramp alone"

    @abstractmethod
    def set_targets(self, pulses_us, move_time_s=None, speeds_us_s=None):
        """Bytes that set ``{channel: pulse_us}`` in one go.

        ``move_time_s``: the whole move takes this long, where the board can time a move;
        ``speeds_us_s``: ``{channel: us per second}``, each channel's speed for this move,
        where the board takes one (see :attr:`move_speed`); others ignore both.
        """

    @abstractmethod
    def limp(self, channels):
        """Bytes that stop the pulses on ``channels`` (the servos go limp)."""

    def set_speeds(self, speeds_us_s):
        """Bytes that set a board-side speed limit ``{channel: us per s}`` (b'' if none)."""
        return b''

    def position_query(self, channels):
        """A :class:`Query` whose decode gives ``{channel: pulse_us}`` (None if unsupported)."""
        return None

    def error_query(self):
        """A :class:`Query` whose decode gives ``(code, [texts])`` (None if unsupported)."""
        return None

    def check_channel(self, channel):
        if not (isinstance(channel, int) and 0 <= channel < self.channels):
            raise ServoError(
                f'{self.name}: channel must be an integer 0..{self.channels - 1}, '
                f'received {channel!r}'
            )


def make_protocol(name, device_number=12):
    """The protocol called ``name`` (one of :data:`PROTOCOLS`)."""
    from fish_servo_driver.protocols import maestro, ssc32

    factories = {
        'maestro': lambda: maestro.MaestroProtocol(),
        'maestro_pololu': lambda: maestro.MaestroProtocol(device_number=device_number),
        'ssc32': lambda: ssc32.Ssc32Protocol(),
    }
    try:
        return factories[name]()
    except KeyError:
        raise ServoError(f'unknown protocol {name!r}; known: {", ".join(PROTOCOLS)}') from None


#: name -> what it is (the driver's ``protocol`` parameter, the emulator's ``--protocol``).
PROTOCOLS = {
    'maestro': 'Pololu Maestro, compact protocol (quarter-microsecond targets)',
    'maestro_pololu': 'Pololu Maestro, Pololu protocol (0xAA, device number; daisy chains)',
    'ssc32': 'Lynxmotion SSC-32 / SSC-32U text commands (1 us pulses, 10 us read-back)',
}
