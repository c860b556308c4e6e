"""Per-joint calibration: radians on the wire <-> pulse widths on the board.

A joint's pulse is ``neutral_us + direction * us_per_rad * angle``. ``direction`` is +1 when
a longer pulse turns the link behind the joint to the fish's right, which is the suite's
positive joint angle (see :mod:`fish_msgs_py.contract`); mount a servo the other way round
and set -1. A target is first limited in angle (``min_rad``, ``max_rad``), then in pulse
(``min_us``, ``max_us``); each limit that bites is reported. The rate limit
(``max_speed_rad_s``) caps the change of the commanded angle per send.
"""

import math
from dataclasses import asdict, dataclass, fields

import numpy as np
import yaml

from fish_msgs_py import contract
from fish_msgs_py.robot import check_keys
from fish_servo_driver.errors import CalibrationError

#: us per rad of a common 180-degree servo (500-2500 us over pi rad).
DEFAULT_US_PER_RAD = 2000.0 / math.pi


#: The per-joint numbers of a calibration (all but ``channel`` and ``direction``).
NUMBER_FIELDS = (
    'neutral_us',
    'us_per_rad',
    'min_rad',
    'max_rad',
    'min_us',
    'max_us',
    'max_speed_rad_s',
)
#: Every per-joint field of a calibration, in its table's order.
JOINT_FIELDS = ('channel', 'neutral_us', 'direction', *NUMBER_FIELDS[1:])


@dataclass(frozen=True)
class JointCalibration:
    """One joint's servo: channel, neutral, direction, scale, limits (us, rad, rad/s)."""

    channel: int
    neutral_us: float = 1500.0
    direction: int = 1
    us_per_rad: float = DEFAULT_US_PER_RAD
    min_rad: float = -1.2
    max_rad: float = 1.2
    min_us: float = 500.0
    max_us: float = 2500.0
    max_speed_rad_s: float = 20.0

    def check(self, name='joint'):
        def bad(field, rule, value):
            raise CalibrationError(
                f'calibration of {name}: {field} must be {rule}, received {value!r}'
            )

        if not (isinstance(self.channel, int) and 0 <= self.channel <= 255):
            bad('channel', 'an integer 0..255', self.channel)
        if self.direction not in (1, -1):
            bad('direction', '1 or -1', self.direction)
        for f in NUMBER_FIELDS:
            value = getattr(self, f)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value))
            ):
                bad(f, 'a finite number', value)
        if self.us_per_rad <= 0:
            bad('us_per_rad', '> 0', self.us_per_rad)
        if self.max_speed_rad_s <= 0:
            bad('max_speed_rad_s', '> 0', self.max_speed_rad_s)
        if not self.min_rad < self.max_rad:
            bad('min_rad', f'below max_rad ({self.max_rad})', self.min_rad)
        if not self.min_rad <= 0.0 <= self.max_rad:
            bad(
                'min_rad..max_rad',
                'a range that holds 0 rad (neutral: where the timeout, '
                'the e-stop and the shutdown take the joint)',
                (self.min_rad, self.max_rad),
            )
        if not 0 < self.min_us < self.max_us:
            bad('min_us', f'> 0 and below max_us ({self.max_us})', self.min_us)
        if not self.min_us <= self.neutral_us <= self.max_us:
            bad(
                'neutral_us',
                f'within min_us..max_us ({self.min_us}..{self.max_us})',
                self.neutral_us,
            )
        return self


#: Calibration fields that are per joint arrays in the node's parameters.
ARRAY_FIELDS = tuple(f.name for f in fields(JointCalibration))


class Calibration:
    """The calibration of every joint, head to tail, with vectorised conversions.

    Args:
        joints: mapping joint name -> :class:`JointCalibration` (names ``joint_1`` ..).
    """

    def __init__(self, joints):
        self.names = list(joints)
        if not self.names:
            raise CalibrationError('a calibration needs at least one joint')
        self.joints = [joints[n].check(n) for n in self.names]
        channels = [j.channel for j in self.joints]
        if len(set(channels)) != len(channels):
            raise CalibrationError(f'calibration: two joints share a channel: {channels}')
        for attr in ARRAY_FIELDS:
            setattr(self, attr, np.array([getattr(j, attr) for j in self.joints], dtype=float))
        self.channel = np.array(channels, dtype=int)

    @property
    def channels(self):
        return [int(c) for c in self.channel]

    def __len__(self):
        return len(self.names)

    # --- construction ------------------------------------------------------------------

    @classmethod
    def default(cls, n=contract.N_JOINTS):
        """Joints ``joint_1`` .. on channels 0 .. n-1 with the dataclass defaults."""
        return cls(
            {name: JointCalibration(channel=i) for i, name in enumerate(contract.joint_names(n))}
        )

    @classmethod
    def from_arrays(cls, names, **arrays):
        """From per-joint arrays named like the fields (missing fields take defaults)."""
        unknown = set(arrays) - set(ARRAY_FIELDS)
        if unknown:
            raise CalibrationError(
                f'calibration: unknown field(s) {sorted(unknown)}; known: '
                f'{", ".join(ARRAY_FIELDS)}'
            )
        joints = {}
        for i, name in enumerate(names):
            values = {}
            for field, array in arrays.items():
                if array is None:
                    continue
                if len(array) != len(names):
                    raise CalibrationError(
                        f'calibration: {field} has {len(array)} values for {len(names)} joints '
                        f'({", ".join(names)})'
                    )
                values[field] = array[i]
            values.setdefault('channel', i)
            joints[name] = _joint(name, values)
        return cls(joints)

    @classmethod
    def from_mapping(cls, data, source='calibration'):
        """From ``{'joints': {joint_1: {channel: 0, ...}, ...}}`` (a YAML file's content)."""
        if not isinstance(data, dict) or not isinstance(data.get('joints'), dict):
            raise CalibrationError(
                f'{source}: expected a mapping with a "joints" mapping (joint_1: {{channel: 0, '
                f'neutral_us: 1500, ...}}), received {type(data).__name__}'
            )
        joints = {}
        for i, (name, values) in enumerate(data['joints'].items()):
            if not isinstance(values, dict):
                raise CalibrationError(f'{source}: {name} must map fields to values')
            check_keys(values, ARRAY_FIELDS, f'{source}: {name}', CalibrationError, 'field')
            joints[str(name)] = _joint(name, {'channel': i, **values})
        return cls(joints)

    @classmethod
    def from_yaml(cls, path):
        try:
            with open(path, encoding='utf-8') as f:
                data = yaml.safe_load(f)
        except OSError as exc:
            raise CalibrationError(f'calibration file {path}: {exc.strerror}') from None
        except yaml.YAMLError as exc:
            raise CalibrationError(f'calibration file {path} is not valid YAML: {exc}') from None
        return cls.from_mapping(data, source=f'calibration file {path}')

    def to_mapping(self):
        return {'joints': {n: asdict(j) for n, j in zip(self.names, self.joints, strict=True)}}

    # --- conversions -------------------------------------------------------------------

    def limit_angles(self, angles):
        """Angles clamped to ``min_rad..max_rad`` and to what the pulse limits allow.

        Returns:
            (angles, clamped): the limited angles and a bool mask of the joints limited.
        """
        angles = np.asarray(angles, dtype=float)
        # the angle range the pulse limits allow (direction decides which end is which)
        a = (self.min_us - self.neutral_us) / (self.direction * self.us_per_rad)
        b = (self.max_us - self.neutral_us) / (self.direction * self.us_per_rad)
        low = np.maximum(self.min_rad, np.minimum(a, b))
        high = np.minimum(self.max_rad, np.maximum(a, b))
        limited = np.clip(angles, low, high)
        return limited, limited != angles

    def rate_limit(self, previous, angles, dt):
        """Angles moved from ``previous`` by at most ``max_speed_rad_s * dt``.

        Returns:
            (angles, limited): the result and a bool mask of the joints slowed.
        """
        step = self.max_speed_rad_s * max(float(dt), 0.0)
        previous = np.asarray(previous, dtype=float)
        angles = np.asarray(angles, dtype=float)
        out = np.clip(angles, previous - step, previous + step)
        # within rounding of a whole step: the goal itself (no crumb of a frame after it)
        out = np.where(np.abs(angles - previous) <= step * (1 + 1e-9), angles, out)
        return out, out != angles

    def to_pulses(self, angles):
        """Angles (rad, already limited) -> pulses (us), clipped to the pulse limits."""
        pulses = self.neutral_us + self.direction * self.us_per_rad * np.asarray(angles, float)
        return np.clip(pulses, self.min_us, self.max_us)

    def to_angles(self, pulses):
        """Pulses (us) -> angles (rad)."""
        return (np.asarray(pulses, dtype=float) - self.neutral_us) / (
            self.direction * self.us_per_rad
        )

    def speeds_us_s(self):
        """The rate limit in us/s per joint (for boards with their own speed limit)."""
        return self.max_speed_rad_s * self.us_per_rad


def _joint(name, values):
    try:
        v = dict(values)
        v['channel'] = _as_int(v['channel'], name, 'channel')
        if 'direction' in v:
            v['direction'] = _as_int(v['direction'], name, 'direction')
        for key in v:
            if key not in ('channel', 'direction'):
                if isinstance(v[key], bool) or not isinstance(v[key], (int, float, np.number)):
                    raise CalibrationError(
                        f'calibration of {name}: {key} must be a number, received {v[key]!r}'
                    )
                v[key] = float(v[key])
        return JointCalibration(**v)
    except TypeError as exc:
        raise CalibrationError(f'calibration of {name}: {exc}') from None


def _as_int(value, name, field):
    try:
        ok = not isinstance(value, bool) and float(value).is_integer()
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise CalibrationError(
            f'calibration of {name}: {field} must be an integer, received {value!r}'
        )
    return int(value)
