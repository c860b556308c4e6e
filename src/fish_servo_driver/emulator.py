"""Board emulators that speak the real protocols, on a real pseudo-terminal.

:class:`MaestroBoard` and :class:`Ssc32Board` are byte-in, byte-out models of the boards:
they accept what the real board accepts, answer queries as it does (a Maestro's positions
move towards its targets at the channel's speed limit; an SSC-32's group move takes its
``T`` time), flag what the real board would flag (the Maestro's serial protocol error bit;
the SSC-32 ignores what it cannot parse) and record every command received, with its arrival
time. :class:`PtyEmulator` puts a board on a pseudo-terminal, optionally behind a stable
symlink, and injects faults: dropped or garbled bytes, reply delays, and unplugging (the
port and its symlink vanish, then reappear at the same path).

``fish-servo-emulator --protocol maestro|maestro_pololu|ssc32`` runs one from the shell.
"""

import argparse
import logging
import os
import random
import re
import select
import signal
import sys
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass

from fish_servo_driver.protocols import PROTOCOLS, maestro, ssc32

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Received:
    """One command the board took: arrival time (monotonic s), command, channel, value.

    ``value`` is in the board's own unit: quarter-us for the Maestro's targets and speeds,
    us for the SSC-32's pulses (None for commands without one).
    """

    time: float
    command: str
    channel: int | None = None
    value: float | None = None
    speed: float | None = None  # the SSC-32's S of a move, us/s
    move_time: float | None = None  # the SSC-32's T of a move, s


class _Board:
    def __init__(self, channels, clock):
        self.n_channels = channels
        self.clock = clock
        self.received = deque(maxlen=200_000)
        self.rejected = 0  # bytes or commands the board could not take

    def commands(self, command=None):
        return [r for r in list(self.received) if command is None or r.command == command]

    def _record(self, command, channel=None, value=None, speed=None, move_time=None):
        self.received.append(Received(self.clock(), command, channel, value, speed, move_time))


class MaestroBoard(_Board):
    """A Pololu Maestro (compact and Pololu protocol) as a byte parser.

    Args:
        channels: 6, 12, 18 or 24 like the real boards.
        device_number: answers Pololu-protocol packets addressed to this number only.
        min_us: the channels' lowest target as set in the Maestro Control Center (targets
            beyond are clamped, as the board does).
        max_us: the channels' highest target, likewise.
        clock: monotonic seconds.
    """

    def __init__(
        self,
        channels=24,
        device_number=maestro.DEFAULT_DEVICE_NUMBER,
        min_us=500.0,
        max_us=2500.0,
        clock=time.monotonic,
    ):
        super().__init__(channels, clock)
        self.device_number = device_number
        self.min_q = int(min_us * 4)
        self.max_q = int(max_us * 4)
        self.target = [0] * channels  # quarter-us; 0 = no pulses
        self.position = [0.0] * channels
        self.speed = [0] * channels  # 0.25 us / 10 ms
        self.acceleration = [0] * channels
        self.errors = 0
        self._t = clock()
        self._buf = []  # the command being assembled: [cmd, data...]
        self._pololu = None  # None, or the bytes of a 0xAA packet so far

    def _protocol_error(self):
        self.errors |= 1 << 4
        self.rejected += 1

    def _advance(self):
        now = self.clock()
        dt = now - self._t
        self._t = now
        for ch in range(self.n_channels):
            tgt = self.target[ch]
            if tgt == 0:
                self.position[ch] = 0.0
            elif self.speed[ch] == 0 or self.position[ch] == 0:
                self.position[ch] = float(tgt)
            else:
                step = self.speed[ch] * dt / 0.010
                pos = self.position[ch]
                self.position[ch] = min(pos + step, tgt) if tgt > pos else max(pos - step, tgt)

    def output(self, ch):
        """The pulse the board puts out on channel ``ch`` now, us (0: no pulses)."""
        self._advance()
        return self.position[ch] / 4.0

    def feed(self, data):
        """Bytes from the host -> the bytes the board answers."""
        out = bytearray()
        for byte in bytes(data):
            out += self._byte(byte)
        return bytes(out)

    def _byte(self, byte):
        if self._pololu is not None:
            return self._pololu_byte(byte)
        if byte & 0x80:
            if self._buf:  # a command byte where data was expected
                self._protocol_error()
                self._buf = []
            if byte == maestro.POLOLU_START:
                self._pololu = []
                return b''
            if byte not in maestro.DATA_LENGTH:
                self._protocol_error()
                return b''
            self._buf = [byte]
        elif not self._buf:
            self._protocol_error()  # a data byte with no command
            return b''
        else:
            self._buf.append(byte)
        if len(self._buf) == 1 + maestro.DATA_LENGTH[self._buf[0]]:
            cmd, self._buf = self._buf, []
            return self._execute(cmd[0], cmd[1:])
        return b''

    def _pololu_byte(self, byte):
        packet = self._pololu
        if byte & 0x80:  # a new start (or a stray command byte) ends the packet
            self._pololu = None
            self._protocol_error()
            return self._byte(byte)
        packet.append(byte)
        if len(packet) == 1:
            return b''
        command = packet[1] | 0x80
        if command not in maestro.DATA_LENGTH:
            self._pololu = None
            self._protocol_error()
            return b''
        if len(packet) < 2 + maestro.DATA_LENGTH[command]:
            return b''
        self._pololu = None
        if packet[0] != self.device_number:
            return b''  # for another board on the line
        return self._execute(command, packet[2:])

    def _execute(self, command, data):
        if (
            command
            in (
                maestro.SET_TARGET,
                maestro.SET_SPEED,
                maestro.SET_ACCELERATION,
                maestro.GET_POSITION,
            )
            and data[0] >= self.n_channels
        ):
            self._protocol_error()
            return b''
        self._advance()
        if command == maestro.SET_TARGET:
            ch, value = data[0], data[1] | (data[2] << 7)
            if value != 0:
                value = min(max(value, self.min_q), self.max_q)
            self.target[ch] = value
            self._record('target', ch, value)
        elif command == maestro.SET_SPEED:
            self.speed[data[0]] = data[1] | (data[2] << 7)
            self._record('speed', data[0], self.speed[data[0]])
        elif command == maestro.SET_ACCELERATION:
            self.acceleration[data[0]] = min(data[1] | (data[2] << 7), 255)
            self._record('acceleration', data[0], self.acceleration[data[0]])
        elif command == maestro.GET_POSITION:
            self._record('get_position', data[0])
            value = int(round(self.position[data[0]]))
            return bytes([value & 0xFF, value >> 8])
        elif command == maestro.GET_MOVING_STATE:
            self._record('get_moving_state')
            moving = any(
                t and abs(p - t) > 0.5 for p, t in zip(self.position, self.target, strict=True)
            )
            return bytes([int(moving)])
        elif command == maestro.GET_ERRORS:
            self._record('get_errors')
            code, self.errors = self.errors, 0
            return bytes([code & 0xFF, code >> 8])
        elif command == maestro.GO_HOME:
            self._record('go_home')
            self.target = [0] * self.n_channels
        return b''


_SSC32_TOKEN = re.compile(
    r'\s*(?:#(?P<ch>\d+)\s*(?:P\s*(?P<pw>\d+)(?:\s*S\s*(?P<spd>\d+))?|(?P<lvl>[HL]))'
    r'|T\s*(?P<time>\d+)|QP\s*(?P<qp>\d+)|(?P<q>Q)(?![A-Z])|(?P<ver>VER)|STOP\s*(?P<stop>\d+))',
    re.IGNORECASE,
)


class Ssc32Board(_Board):
    """A Lynxmotion SSC-32U as a line parser (commands end with a carriage return).

    A line that does not parse whole is ignored, as the board ignores it (``rejected``
    counts them). Pulses outside 500-2500 us are ignored too, except ``P0``, which stops the
    channel's pulses (as ``#<ch>L`` does).

    Motion, as the SSC-32U guide describes the group move: a line's moves start together and
    arrive together, after the longest of its ``T`` time and of each channel's distance over
    its ``S`` speed (us/s); a move with neither jumps. A channel that had no pulses jumps to
    its first pulse (the board cannot know where the servo is). :meth:`output` is the pulse
    the board puts out on a channel at any moment, so a test can tell a ramp the board does
    from a jump it shows.
    """

    VERSION = b'SSC32-V2.50USB\r'

    def __init__(self, channels=32, clock=time.monotonic):
        super().__init__(channels, clock)
        self.pulse = [0.0] * channels  # commanded, us; 0 = no pulses
        self._from = [0.0] * channels
        self._start = [0.0] * channels
        self._duration = [0.0] * channels
        self._line = bytearray()

    def position(self, ch, now=None):
        """The pulse now on channel ``ch``, us (a move interpolates over its duration)."""
        now = self.clock() if now is None else now
        end = self._start[ch] + self._duration[ch]
        if self._duration[ch] <= 0 or now >= end or self._from[ch] == 0 or self.pulse[ch] == 0:
            return self.pulse[ch]
        w = (now - self._start[ch]) / self._duration[ch]
        return self._from[ch] + w * (self.pulse[ch] - self._from[ch])

    output = position

    def moving(self, now=None):
        now = self.clock() if now is None else now
        return any(
            d > 0 and now < s + d and f and p
            for s, d, f, p in zip(self._start, self._duration, self._from, self.pulse, strict=True)
        )

    def feed(self, data):
        out = bytearray()
        for byte in bytes(data):
            if byte == 0x0D:
                line, self._line = bytes(self._line), bytearray()
                out += self._execute(line)
            elif byte == 0x0A:
                continue
            elif len(self._line) < 4096:
                self._line.append(byte)
            else:
                self._line = bytearray()
                self.rejected += 1
        return bytes(out)

    def _execute(self, line):
        try:
            text = line.decode('ascii')
        except UnicodeDecodeError:
            self.rejected += 1
            return b''
        pos, tokens = 0, []
        while pos < len(text):
            if text[pos:].strip() == '':
                break
            m = _SSC32_TOKEN.match(text, pos)
            if m is None or m.end() == pos:
                self.rejected += 1
                return b''
            tokens.append(m)
            pos = m.end()
        moves, speeds, move_time, reply = {}, {}, None, bytearray()
        for m in tokens:
            if m['ch'] is not None:
                ch = int(m['ch'])
                if ch >= self.n_channels:
                    self.rejected += 1
                    return b''
                if m['lvl'] is not None:
                    moves[ch] = 0.0
                else:
                    pw = int(m['pw'])
                    if pw != 0 and not (ssc32.PULSE_MIN_US <= pw <= ssc32.PULSE_MAX_US):
                        self.rejected += 1
                        return b''
                    moves[ch] = float(pw)
                    if m['spd'] is not None and int(m['spd']) > 0:
                        speeds[ch] = float(m['spd'])
            elif m['time'] is not None:
                move_time = min(int(m['time']), ssc32.MAX_TIME_MS) / 1000.0
            elif m['qp'] is not None:
                ch = int(m['qp'])
                if ch >= self.n_channels:
                    self.rejected += 1
                    return b''
                self._record('query_pulse', ch)
                reply.append(int(round(self.position(ch) / ssc32.QUERY_UNIT_US)) & 0xFF)
            elif m['q'] is not None:
                self._record('query_motion')
                reply += b'+' if self.moving() else b'.'
            elif m['ver'] is not None:
                reply += self.VERSION
            elif m['stop'] is not None:
                ch = int(m['stop'])
                if ch < self.n_channels:
                    self.pulse[ch] = self.position(ch)
                    self._duration[ch] = 0.0
                    self._record('stop', ch)
        if moves:
            now = self.clock()
            start = {ch: self.position(ch, now) for ch in moves}
            duration = move_time or 0.0
            for ch, speed in speeds.items():
                if start[ch] and moves[ch]:
                    duration = max(duration, abs(moves[ch] - start[ch]) / speed)
            for ch, pw in moves.items():
                self._from[ch], self._start[ch], self._duration[ch] = start[ch], now, duration
                self.pulse[ch] = pw
                self._record(
                    'pulse' if pw else 'off', ch, pw if pw else None, speeds.get(ch), move_time
                )
        return bytes(reply)


def make_board(protocol, **kwargs):
    """A board for a protocol name of :data:`~fish_servo_driver.protocols.PROTOCOLS`."""
    if protocol in ('maestro', 'maestro_pololu'):
        return MaestroBoard(**kwargs)
    if protocol == 'ssc32':
        return Ssc32Board(**kwargs)
    raise ValueError(f'unknown protocol {protocol!r}; known: {", ".join(PROTOCOLS)}')


@dataclass
class Faults:
    """Faults to inject (probabilities per byte; delay in seconds before each reply)."""

    drop_rx: float = 0.0  # host -> board bytes lost
    garble_tx: float = 0.0  # board -> host bytes with a flipped bit
    drop_tx: float = 0.0  # board -> host bytes lost (a truncated reply)
    reply_delay_s: float = 0.0


class PtyEmulator:
    """A board behind a pseudo-terminal (``path``), with faults and unplugging.

    Args:
        board: a :class:`MaestroBoard` or :class:`Ssc32Board`.
        link: a stable symlink to create (and re-create on each reconnect), or None.
        faults: a :class:`Faults`.
        seed: seed of the fault injection.
    """

    def __init__(self, board, link=None, faults=None, seed=0):
        self.board = board
        self.link = os.path.abspath(link) if link else None
        self.faults = faults or Faults()
        self.rng = random.Random(seed)
        self._master = self._slave = None
        self.device = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = None
        self.bytes_in = 0
        self.bytes_out = 0
        self.plugged = False

    @property
    def path(self):
        """Where a driver opens the board: the symlink if any, else the pty's device."""
        return self.link or self.device

    def start(self):
        self._plug()
        self._thread = threading.Thread(target=self._serve, name='board emulator', daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self._unplug()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def unplug(self, reconnect_after=None):
        """Close the port (the host sees EIO) and remove the symlink; optionally come back
        at the same path after ``reconnect_after`` seconds."""
        self._unplug()
        if reconnect_after is not None:
            timer = threading.Timer(reconnect_after, self._replug)
            timer.daemon = True
            timer.start()

    def _replug(self):
        if not self._stop.is_set():
            self._plug()

    def _plug(self):
        with self._lock:
            master, slave = os.openpty()
            tty.setraw(slave)
            self._master, self._slave = master, slave
            self.device = os.ttyname(slave)
            if self.link:
                tmp = f'{self.link}.tmp{os.getpid()}'
                if os.path.lexists(tmp):
                    os.unlink(tmp)
                os.symlink(self.device, tmp)
                os.replace(tmp, self.link)
            self.plugged = True
        log.info('board emulator plugged in at %s', self.path)

    def _unplug(self):
        with self._lock:
            if self.link and os.path.islink(self.link):
                os.unlink(self.link)
            for fd in (self._master, self._slave):
                if fd is not None:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
            self._master = self._slave = None
            self.plugged = False

    def _serve(self):
        while not self._stop.is_set():
            master = self._master
            if master is None:
                time.sleep(0.005)
                continue
            try:
                ready, _, _ = select.select([master], [], [], 0.02)
                if not ready:
                    continue
                data = os.read(master, 4096)
            except (OSError, ValueError):
                time.sleep(0.005)  # unplugged under us
                continue
            self.bytes_in += len(data)
            if self.faults.drop_rx:
                data = bytes(b for b in data if self.rng.random() >= self.faults.drop_rx)
            reply = self.board.feed(data)
            if not reply:
                continue
            if self.faults.drop_tx:
                reply = bytes(b for b in reply if self.rng.random() >= self.faults.drop_tx)
            if self.faults.garble_tx:
                reply = bytes(
                    b ^ (1 << self.rng.randrange(8))
                    if self.rng.random() < self.faults.garble_tx
                    else b
                    for b in reply
                )
            if self.faults.reply_delay_s:
                time.sleep(self.faults.reply_delay_s)
            try:
                os.write(master, reply)
                self.bytes_out += len(reply)
            except OSError:
                continue


def main(args=None):
    """Entry point of ``fish-servo-emulator``."""
    parser = argparse.ArgumentParser(
        prog='fish-servo-emulator',
        description='A servo board on a pseudo-terminal, speaking the real protocol, for '
        'dry runs of fish-servo-driver and for tests. Prints the device path, '
        'then serves until Ctrl-C.',
        epilog='Signals: SIGUSR1 unplugs the board for --reconnect-after seconds (the port '
        'and the symlink vanish, then come back at the same path). Example: '
        'fish-servo-emulator --protocol maestro --link /tmp/fish-servo & '
        'fish-servo-driver --ros-args -p port:=/tmp/fish-servo',
    )
    parser.add_argument(
        '--protocol',
        choices=sorted(PROTOCOLS),
        default='maestro',
        help='board to emulate (default: %(default)s)',
    )
    parser.add_argument('--link', help='stable symlink to the pty (kept across unplugging)')
    parser.add_argument(
        '--device-number',
        type=int,
        default=maestro.DEFAULT_DEVICE_NUMBER,
        help='Maestro device number for the Pololu protocol (default 12)',
    )
    parser.add_argument(
        '--drop', type=float, default=0.0, help='probability of losing each byte from the host'
    )
    parser.add_argument(
        '--garble',
        type=float,
        default=0.0,
        help='probability of flipping a bit of each reply byte',
    )
    parser.add_argument('--delay', type=float, default=0.0, help='seconds before each reply')
    parser.add_argument(
        '--reconnect-after',
        type=float,
        default=2.0,
        help='seconds unplugged on SIGUSR1 (default 2)',
    )
    parser.add_argument('--seed', type=int, default=0, help='seed of the faults')
    parser.add_argument(
        '--verbose', '-v', action='store_true', help='print every command the board takes'
    )
    opts = parser.parse_args(args)
    for name in ('drop', 'garble'):
        if not 0 <= getattr(opts, name) <= 1:
            parser.error(f'--{name} is a probability 0..1, received {getattr(opts, name)}')
    kwargs = {'device_number': opts.device_number} if opts.protocol != 'ssc32' else {}
    board = make_board(opts.protocol, **kwargs)
    emu = PtyEmulator(
        board,
        link=opts.link,
        faults=Faults(drop_rx=opts.drop, garble_tx=opts.garble, reply_delay_s=opts.delay),
        seed=opts.seed,
    )
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGUSR1, lambda *_: emu.unplug(opts.reconnect_after))
    emu.start()
    print(
        f'{opts.protocol} board emulator at {emu.path}'
        + (f' -> {emu.device}' if opts.link else ''),
        flush=True,
    )
    shown = 0
    try:
        while not stop.wait(0.1):
            if opts.verbose:
                items = list(board.received)
                for r in items[shown:]:
                    print(f'{r.time:.4f} {r.command} ch={r.channel} value={r.value}', flush=True)
                shown = len(items)
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
