"""Gaits and gait commands: parse, validate, serialise (no ROS imports).

A :class:`Gait` is a complete, valid set of the general kinematic model's inputs: the four
commands B, M, omega (as ``frequency`` in Hz) and R, the wave number k, the convergence rates
k_b and k_m (eqs. 2-3), the envelope c0, c1, c2 (eq. 7) and which joints are driven.

A :class:`GaitCommand` is what a user sends on ``gait_command``: a preset name, or a mapping
that may name a preset under ``motion`` and override some fields. A command with a preset is
filled from the preset; one without changes only the fields it names and keeps the rest of
the running gait (so ``{B: 3, R: 0.7}`` switches Cruising-straight to an S-turn, as in the
paper's section IV-B).

Every field's rule lives in :data:`FIELDS`, the single table that the parser, the cpg node's
ROS parameter descriptors and the documentation are generated from.
"""

import dataclasses
import math
from dataclasses import dataclass

import yaml

from fish_msgs_py.errors import GaitCommandError, ParameterFileError
from fish_msgs_py.parameter_file import is_parameter_file, parameter_sections, read_yaml_file

#: Longest gait command text accepted, in characters.
MAX_COMMAND_LENGTH = 16384


@dataclass(frozen=True)
class FieldSpec:
    """The rule and documentation of one gait field.

    Attributes:
        name: the key in YAML and the ROS parameter name.
        kind: ``float`` or ``int``.
        minimum, maximum: inclusive limits, unless ``minimum_exclusive``.
        minimum_exclusive: the value must be strictly above ``minimum``.
        unit: SI unit, or ``'1'`` when dimensionless.
        description: one line for ``--help``, parameter descriptors and docs.
    """

    name: str
    kind: type
    minimum: float
    maximum: float
    minimum_exclusive: bool
    unit: str
    description: str

    def limits_text(self):
        low = '>' if self.minimum_exclusive else '>='
        return f'{low} {self.minimum:g} and <= {self.maximum:g}'

    def check(self, value):
        """Return ``value`` as the field's type, or raise :class:`GaitCommandError`."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise GaitCommandError(
                f'field {self.name!r} must be a number ({self.limits_text()}), '
                f'received {value!r} of type {type(value).__name__}',
                self.name,
            )
        if self.kind is int:
            if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
                raise GaitCommandError(
                    f'field {self.name!r} must be a whole number ({self.limits_text()}), '
                    f'received {value!r}',
                    self.name,
                )
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise GaitCommandError(
                    f'field {self.name!r} must be a finite number ({self.limits_text()}), '
                    f'received {value!r}',
                    self.name,
                )
        too_low = value <= self.minimum if self.minimum_exclusive else value < self.minimum
        if too_low or value > self.maximum:
            unit = '' if self.unit == '1' else f' ({self.unit})'
            raise GaitCommandError(
                f'field {self.name!r} must be {self.limits_text()}{unit}, received {value!r}',
                self.name,
            )
        return value


_F = FieldSpec
#: The gait fields, their limits and meaning (the single source of truth).
FIELDS = {
    spec.name: spec
    for spec in (
        _F(
            'B',
            float,
            -100.0,
            100.0,
            False,
            '1',
            'offset command B (eq. 2); B > 0 bends the body to the right and turns the fish '
            'clockwise',
        ),
        _F('M', float, 0.0, 100.0, False, '1', 'amplitude command M (eq. 3)'),
        _F(
            'R',
            float,
            0.0,
            1000.0,
            True,
            '1',
            'time ratio R (eq. 4): time with sin(phi) > 0 over time with sin(phi) < 0; '
            '1 for cruising, > 1 for C- and small radius turns, < 1 for S-turns',
        ),
        _F(
            'k',
            float,
            0.0,
            100.0,
            False,
            'rad',
            'body wave number k (eq. 7), per driven body length (x is normalised so L = 1)',
        ),
        _F(
            'frequency',
            float,
            0.0,
            10.0,
            True,
            'Hz',
            "oscillation frequency f; the paper's omega = 2 pi f (eq. 4)",
        ),
        _F(
            'k_b',
            float,
            0.0,
            1000.0,
            True,
            '1/s',
            'convergence rate k_b of the offset b to B (eq. 2); |b - B| < 1 % of a step '
            'after 15.8 / k_b s',
        ),
        _F(
            'k_m',
            float,
            0.0,
            1000.0,
            True,
            '1/s',
            'convergence rate k_m of the amplitude m to M (eq. 3)',
        ),
        _F('c0', float, -100.0, 100.0, False, '1', 'envelope constant term c0 (eq. 7)'),
        _F(
            'c1',
            float,
            -100.0,
            100.0,
            False,
            '1',
            'envelope linear term c1 (eq. 7), per driven body length',
        ),
        _F(
            'c2',
            float,
            -100.0,
            100.0,
            False,
            '1',
            'envelope quadratic term c2 (eq. 7), per driven body length squared',
        ),
        _F(
            'driven_joints',
            int,
            0.0,
            64.0,
            False,
            '1',
            'number of joints, counted from the tail, that follow the curve; the others are '
            'held at 0; 0 drives them all (Table III drives the last two for C- and small '
            'radius turns)',
        ),
    )
}

#: Keys a gait command may hold: the preset selector and every field.
COMMAND_KEYS = ('motion', *FIELDS)


@dataclass(frozen=True)
class Gait:
    """A complete, validated set of inputs of the general kinematic model.

    Attributes are documented in :data:`FIELDS`. Construction validates every field and
    raises :class:`GaitCommandError` on the first bad one.
    """

    B: float = 0.0
    M: float = 3.0
    R: float = 1.0
    k: float = math.pi
    frequency: float = 1.0
    k_b: float = 10.0
    k_m: float = 10.0
    c0: float = 0.0
    c1: float = 0.05
    c2: float = 0.15
    driven_joints: int = 0

    def __post_init__(self):
        for name, spec in FIELDS.items():
            object.__setattr__(self, name, spec.check(getattr(self, name)))

    @property
    def omega(self):
        """Angular frequency omega = 2 pi f, rad/s (eq. 4)."""
        return 2.0 * math.pi * self.frequency

    @property
    def period(self):
        """Oscillation period 2 pi / omega, s."""
        return 1.0 / self.frequency

    def replace(self, **changes):
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self):
        """The fields as a plain dict, in :data:`FIELDS` order."""
        return {name: getattr(self, name) for name in FIELDS}

    def to_yaml(self, **extra):
        """YAML text of the fields (plus ``extra`` keys such as ``motion_class``)."""
        return dump_yaml({**extra, **self.as_dict()})

    @classmethod
    def from_dict(cls, mapping):
        """A gait from a mapping of field names; unknown keys are refused."""
        unknown = sorted(set(mapping) - set(FIELDS))
        if unknown:
            raise GaitCommandError(
                f'unknown gait field(s) {", ".join(map(repr, unknown))}; '
                f'valid fields: {", ".join(FIELDS)}',
                unknown[0],
            )
        return cls(**mapping)


_COMMON = dict(c0=0.0, c1=0.05, c2=0.15, frequency=1.0, k_b=10.0, k_m=10.0)
#: The paper's presets. Plain names are Table III (free swimming, 1 Hz, only the last two
#: joints driven for the C- and small radius turns); ``*_stationary`` are Table II
#: (stationary tests, all joints driven).
PRESETS = {
    'cruising_straight': Gait(M=3, B=0, R=1, k=math.pi, driven_joints=0, **_COMMON),
    'cruising_turn': Gait(M=3, B=1, R=1, k=math.pi, driven_joints=0, **_COMMON),
    'c_turn': Gait(M=5, B=5, R=10, k=math.pi / 8, driven_joints=2, **_COMMON),
    'small_radius_turn': Gait(M=5, B=6, R=10, k=math.pi / 8, driven_joints=2, **_COMMON),
    's_turn': Gait(M=3, B=3, R=0.5, k=math.pi, driven_joints=0, **_COMMON),
    'cruising_straight_stationary': Gait(M=3, B=0, R=1, k=math.pi, **_COMMON),
    'cruising_turn_stationary': Gait(M=3, B=1, R=1, k=math.pi, **_COMMON),
    'c_turn_stationary': Gait(M=3, B=3, R=3, k=math.pi / 8, **_COMMON),
    'small_radius_turn_stationary': Gait(M=3, B=6, R=3, k=math.pi / 8, **_COMMON),
    's_turn_stationary': Gait(M=3, B=3, R=0.5, k=math.pi, **_COMMON),
}

#: The gait a node starts with before any command.
DEFAULT_GAIT = PRESETS['cruising_straight']


def preset(name):
    """The preset ``name``, or a :class:`GaitCommandError` listing the valid ones."""
    if not isinstance(name, str) or name not in PRESETS:
        raise GaitCommandError(
            f'unknown motion preset {_short(name)}; valid presets: {", ".join(PRESETS)}', 'motion'
        )
    return PRESETS[name]


@dataclass(frozen=True)
class GaitCommand:
    """A parsed, validated gait command.

    Attributes:
        motion: the preset that fills the fields not given, or ``None`` to keep the running
            gait's values for them.
        fields: the fields given explicitly (validated, with their types).
    """

    motion: str | None = None
    fields: dict = dataclasses.field(default_factory=dict)

    @classmethod
    def parse(cls, text):
        """Parse a command from a bare preset name or YAML/JSON mapping text.

        Raises:
            GaitCommandError: whatever is wrong with the text, naming the field.
        """
        if not isinstance(text, str):
            raise GaitCommandError(f'a gait command is text, received {type(text).__name__}')
        if len(text) > MAX_COMMAND_LENGTH:
            raise GaitCommandError(
                f'gait command is {len(text)} characters long; the limit is '
                f'{MAX_COMMAND_LENGTH}. Send a preset name or a short YAML mapping such as '
                "'{motion: c_turn, frequency: 1.5}'"
            )
        if '\x00' in text:
            raise GaitCommandError('gait command contains a NUL character: it is not text')
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            where = getattr(exc, 'problem_mark', None)
            at = f' at line {where.line + 1}, column {where.column + 1}' if where else ''
            problem = getattr(exc, 'problem', None) or type(exc).__name__
            raise GaitCommandError(
                f'gait command is not valid YAML{at}: {problem}. Send a preset name '
                f'({", ".join(PRESETS)}) or a mapping such as '
                "'{B: 3, M: 3, R: 0.5, k: 3.14159, frequency: 1.0}'"
            ) from None
        except Exception as exc:  # PyYAML can also fail with RecursionError or ValueError
            raise GaitCommandError(
                f'gait command could not be read as YAML ({type(exc).__name__}): send a preset '
                'name or a flat mapping of gait fields'
            ) from None
        return cls.from_data(data)

    @classmethod
    def from_data(cls, data):
        """A command from already-loaded data: a preset name or a mapping of keys."""
        if isinstance(data, str):
            name = data.strip()
            preset(name)
            return cls(motion=name)
        if data is None:
            raise GaitCommandError(
                f'gait command is empty; send a preset name ({", ".join(PRESETS)}) or a '
                'mapping of gait fields'
            )
        if not isinstance(data, dict):
            raise GaitCommandError(
                f'a gait command is a preset name or a mapping of gait fields, received '
                f'{type(data).__name__} {_short(data)}'
            )
        unknown = [key for key in data if key not in COMMAND_KEYS]
        if unknown:
            key = unknown[0]
            raise GaitCommandError(
                f'unknown key {_short(key)} in gait command; valid keys: '
                f'{", ".join(COMMAND_KEYS)}',
                str(key),
            )
        motion = data.get('motion')
        if 'motion' in data:
            preset(motion)
        fields = {
            name: FIELDS[name].check(value) for name, value in data.items() if name != 'motion'
        }
        if motion is None and not fields:
            raise GaitCommandError('gait command names no field and no motion preset')
        return cls(motion=motion, fields=fields)

    def resolve(self, current=DEFAULT_GAIT):
        """The gait this command asks for, given the running gait ``current``."""
        base = preset(self.motion) if self.motion is not None else current
        return base.replace(**self.fields)

    def to_yaml(self):
        """YAML text that parses back to an equal command."""
        data = {'motion': self.motion} if self.motion is not None else {}
        data.update(self.fields)
        return dump_yaml(data)


def parse_gait_command(text):
    """Shorthand for :meth:`GaitCommand.parse`."""
    return GaitCommand.parse(text)


def read_gait_text(text):
    """The gait command text of ``text``: itself, or, when it names a YAML file, the file's
    gait: a mapping of gait keys, or a ROS parameter file (``/**: ros__parameters: {...}``,
    as `fish optimize` writes best_gait.yaml and the cpg's --params-file takes), whose
    non-gait parameters (``control_rate`` ...) are left out."""
    import os

    if not (isinstance(text, str) and text.endswith(('.yaml', '.yml')) and os.path.isfile(text)):
        return text
    try:
        data = read_yaml_file(text)
    except ParameterFileError as exc:
        raise GaitCommandError(f'gait file {exc}') from None
    if is_parameter_file(data) and len(data) == 1:
        (params,) = parameter_sections(data, text).values()
        data = {k: v for k, v in params.items() if k in COMMAND_KEYS}
    if not isinstance(data, dict) or not data:
        raise GaitCommandError(
            f'gait file {text}: a mapping of gait keys '
            f'({", ".join(COMMAND_KEYS)}) or a ROS parameter file of the cpg'
        )
    return yaml.safe_dump(data, default_flow_style=True, sort_keys=False)


def dump_yaml(mapping):
    """Block-style YAML of a flat mapping, keys in the given order, floats round-tripping."""
    return yaml.safe_dump(dict(mapping), sort_keys=False, default_flow_style=False)


def _short(value, limit=40):
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + '...'
