"""`fish teleop`'s keyboard, without the terminal or ROS: keys in, cmd_vel values out.

:func:`decode` turns the bytes a terminal sends into key names (the arrow keys' escape
sequences included). :class:`TeleopKeys` is fed keys with the time they came
(:meth:`~TeleopKeys.press`) and asked at every tick what to publish
(:meth:`~TeleopKeys.tick`): the held key's (speed, yaw rate) at ``rate`` while the key
holds, that is until ``key_timeout`` after its last repeat (a terminal sends no key-up: a
held key repeats), then one zero Twist; a stop key sends the zero at once.

The keys are teleop_twist_keyboard's (``u i o / j k l / m , .``) and the arrows; ``w``/``x``
step the speed and ``e``/``c`` the turn by 10 %; space or ``k`` stops; ``q`` stops and quits.
"""

from dataclasses import dataclass

#: key -> (forward sign, turn sign): teleop_twist_keyboard's move keys and the arrows.
MOVES = {
    'i': (1, 0),
    'o': (1, -1),
    'j': (0, 1),
    'l': (0, -1),
    'u': (1, 1),
    ',': (-1, 0),
    '.': (-1, 1),
    'm': (-1, -1),
    'up': (1, 0),
    'down': (-1, 0),
    'left': (0, 1),
    'right': (0, -1),
}
#: key -> (factor of the speed, factor of the turn).
STEPS = {'w': (1.1, 1.0), 'x': (0.9, 1.0), 'e': (1.0, 1.1), 'c': (1.0, 0.9)}
STOP_KEYS = (' ', 'k')
QUIT_KEYS = ('q', '\x03')  # q, Ctrl-C
#: The escape sequences of the arrow keys (normal and application cursor mode).
ARROWS = {
    '\x1b[A': 'up',
    '\x1b[B': 'down',
    '\x1b[C': 'right',
    '\x1b[D': 'left',
    '\x1bOA': 'up',
    '\x1bOB': 'down',
    '\x1bOC': 'right',
    '\x1bOD': 'left',
}

KEY_HELP = """keys:
   u    i    o        forward and left, forward, forward and right
   j    k    l        turn left, stop, turn right (in place: the fish swims while turning)
   m    ,    .        back (the fish cannot: it stops), ...
   arrow keys         up forward, down back, left and right turn
   w / x              speed +10 % / -10 %
   e / c              turn +10 % / -10 %
   space or k         stop
   q                  stop and quit
A key moves while it is held (the terminal's key repeat), then the fish is sent to rest."""


def decode(data):
    """The key names in ``data`` (text a terminal sent): one character each, or an arrow's
    name for its escape sequence; another escape sequence is dropped."""
    keys, i = [], 0
    while i < len(data):
        if data[i] == '\x1b':
            seq = data[i : i + 3]
            if seq in ARROWS:
                keys.append(ARROWS[seq])
                i += 3
                continue
            i += 1
            if i < len(data) and data[i] in '[O':  # skip an unknown CSI/SS3 sequence
                i += 1
                while i < len(data) and not (data[i].isalpha() or data[i] == '~'):
                    i += 1
                i += 1
            continue
        keys.append(data[i].lower() if data[i].isalpha() else data[i])
        i += 1
    return keys


@dataclass
class Tick:
    """What to publish at a tick: ``speed`` m/s and ``yaw_rate`` rad/s, or nothing (None)."""

    speed: float
    yaw_rate: float


class TeleopKeys:
    """Keys to cmd_vel values (see the module doc).

    Args:
        speed: forward speed of a move key, m/s.
        turn: yaw rate of a move key, rad/s (counter-clockwise positive).
        rate: Twists per second while a key holds.
        key_timeout: how long a key counts as held after its last repeat, s.
    """

    def __init__(self, speed=0.15, turn=0.2, rate=10.0, key_timeout=0.6):
        if not (speed > 0 and turn > 0 and rate > 0 and key_timeout > 0):
            raise ValueError(
                f'speed, turn, rate and key_timeout must be > 0, received {speed}, {turn}, '
                f'{rate}, {key_timeout}'
            )
        self.speed, self.turn = float(speed), float(turn)
        self.period = 1.0 / float(rate)
        self.key_timeout = float(key_timeout)
        self.direction = (0, 0)
        self.last_key = None  # time of the last move key
        self.next_publish = None
        self.zero_pending = False
        self.quit = False
        self.last_sent = Tick(0.0, 0.0)

    @property
    def command(self):
        """(speed, yaw rate) the held key asks for."""
        return self.direction[0] * self.speed, self.direction[1] * self.turn

    def press(self, key, now):
        """A key at time ``now`` (s); returns True when it was one of the keys."""
        if key in MOVES:
            new = MOVES[key]
            if new != self.direction or self.last_key is None:
                self.next_publish = now  # a new command goes out at once
            self.direction = new
            self.last_key = now
            self.zero_pending = False
            return True
        if key in STEPS:
            fs, ft = STEPS[key]
            self.speed *= fs
            self.turn *= ft
            if self.last_key is not None:
                self.next_publish = now
            return True
        if key in STOP_KEYS or key in QUIT_KEYS:
            self._stop()
            self.quit = key in QUIT_KEYS
            return True
        return False

    def _stop(self):
        self.direction = (0, 0)
        self.last_key = None
        self.next_publish = None
        self.zero_pending = True

    def held(self, now):
        """Whether a move key holds at ``now``."""
        return self.last_key is not None and now - self.last_key <= self.key_timeout

    def tick(self, now):
        """The :class:`Tick` to publish at ``now``, or None."""
        if self.last_key is not None and not self.held(now):
            self._stop()  # released: one zero Twist
        if self.zero_pending:
            self.zero_pending = False
            self.last_sent = Tick(0.0, 0.0)
            return self.last_sent
        # on a fixed schedule from the first: 10 Hz whatever the tick rate (to a microsecond,
        # which the sums of 0.1 s miss by rounding)
        if self.last_key is None or self.next_publish is None or now < self.next_publish - 1e-6:
            return None
        while self.next_publish <= now + 1e-6:
            self.next_publish += self.period
        self.last_sent = Tick(*self.command)
        return self.last_sent
