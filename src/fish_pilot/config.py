"""The pilot's settings: one table of names, defaults, units, limits and meanings.

The node declares every entry as a ROS parameter (descriptor and range from here), the
offline simulator and ``fish sweep`` take them as ``name=value`` settings, and the docs'
pilot reference page generates its table from it. The defaults are tuned on the simulator of
the prototype (``benchmarks/bench_pilot.py`` prints the figures they give).
"""

import dataclasses
import math
from dataclasses import dataclass, field, fields, make_dataclass

from fish_pilot.errors import PilotError

#: Turn-in-place gaits: their free-swimming presets, turned to the left by B -> -B, R -> 1/R.
TURN_MOTIONS = ('c_turn', 'small_radius_turn')
LOST_ACTIONS = ('stop', 'hold')
ARRIVAL_ACTIONS = ('stop', 'hold')
FENCE_ACTIONS = ('turn', 'stop')
#: Who sets the gait while no safety rule does: the hand-built integral LOS pilot or a
#: policy trained by ``fish learn``.
CONTROLLERS = ('los', 'learned')


@dataclass(frozen=True)
class Setting:
    name: str
    default: object
    unit: str
    low: float
    high: float
    description: str
    choices: tuple = ()

    def check(self, value):
        if isinstance(self.default, str) and not self.choices:  # free text: a file path
            if not isinstance(value, str):
                raise PilotError(f'{self.name} must be text, received {value!r}')
            return value
        if self.choices:
            if value not in self.choices:
                raise PilotError(
                    f'{self.name} must be one of {", ".join(self.choices)}, received {value!r}'
                )
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PilotError(f'{self.name} must be a number, received {value!r}')
        value = float(value)
        if not (math.isfinite(value) and self.low <= value <= self.high):
            raise PilotError(
                f'{self.name} must be in {self.low:g}..{self.high:g} {self.unit}, '
                f'received {value!r}'
            )
        return value


_S = Setting
#: name -> Setting, in the order of the docs' table.
SETTINGS = {
    s.name: s
    for s in (
        _S(
            'command_rate',
            4.0,
            'Hz',
            0.1,
            20.0,
            'most gait commands per second (the cpg blends B with k_b = 10 1/s: 92 % of a step '
            'in 0.25 s)',
        ),
        _S(
            'pose_timeout',
            0.5,
            's',
            0.05,
            10.0,
            'a pose older than this means the tracker lost the fish',
        ),
        _S(
            'lost_action',
            'stop',
            '',
            0,
            0,
            'when the pose is lost: stop (the stationary gait) or hold (keep the last command)',
            LOST_ACTIONS,
        ),
        _S('kp', 12.0, '1/rad', 0.0, 100.0, 'heading controller: B per rad of heading error'),
        _S(
            'ki',
            0.4,
            '1/(rad s)',
            0.0,
            100.0,
            'heading controller: B per rad s of integrated error (0: none)',
        ),
        _S(
            'kd', 0.0, 's/rad', 0.0, 100.0, 'heading controller: B per rad/s of yaw rate (damping)'
        ),
        _S('b_max', 3.0, '1', 0.0, 100.0, 'largest |B| the controller commands while cruising'),
        _S('cruise_frequency', 1.0, 'Hz', 0.05, 10.0, 'tail-beat frequency while swimming'),
        _S('cruise_amplitude', 3.0, '1', 0.0, 100.0, 'amplitude command M while swimming'),
        _S('slow_frequency', 0.6, 'Hz', 0.05, 10.0, 'frequency on the last slow_radius to a goal'),
        _S('slow_radius', 0.3, 'm', 0.0, 100.0, 'distance to a goal within which the fish slows'),
        _S(
            'turn_enter',
            60.0,
            'deg',
            0.0,
            180.0,
            'heading error above which the fish turns in place (180: never)',
        ),
        _S('turn_exit', 20.0, 'deg', 0.0, 180.0, 'heading error below which it swims on again'),
        _S('turn_motion', 'c_turn', '', 0, 0, 'the turn-in-place gait', TURN_MOTIONS),
        _S('turn_frequency', 2.0, 'Hz', 0.05, 10.0, 'frequency of the turn-in-place gait'),
        _S(
            'lookahead',
            3.0,
            'body lengths',
            0.05,
            100.0,
            'line-of-sight look-ahead distance Delta',
        ),
        _S('los_sigma', 8.0, '1', 0.0, 100.0, 'integral LOS gain sigma (0: proportional LOS)'),
        _S(
            'los_integral_limit',
            0.5,
            'm',
            0.0,
            100.0,
            'bound of sigma y_int (the crab angle stays under atan(limit / Delta))',
        ),
        _S('goal_tolerance', 0.1, 'm', 0.01, 10.0, 'a goal is reached within this distance'),
        _S(
            'arrival',
            'stop',
            '',
            0,
            0,
            'at a goal (or a path end): stop, or hold (come back '
            'when it drifts past twice the tolerance)',
            ARRIVAL_ACTIONS,
        ),
        _S(
            'switch_distance',
            0.05,
            'm',
            0.0,
            10.0,
            'a path waypoint counts as passed this far before it along the segment (if within '
            'goal_tolerance of its line; else the fish swims to it first)',
        ),
        _S(
            'goal_timeout', 0.0, 's', 0.0, 1e6, 'give a goal or path up after this long (0: never)'
        ),
        _S(
            'margin',
            0.5,
            'm',
            0.0,
            100.0,
            'distance from the walls that goals and the fish (its head) keep; at least the body '
            'behind the head (0.49 m on the prototype), so that it can turn in place',
        ),
        _S(
            'fence_horizon',
            1.5,
            's',
            0.0,
            60.0,
            'how far ahead the position is predicted for keep-in-tank',
        ),
        _S(
            'fence_action',
            'turn',
            '',
            0,
            0,
            'when the predicted position enters the margin: turn towards the tank centre, or stop',
            FENCE_ACTIONS,
        ),
        _S(
            'cmd_vel_timeout',
            0.5,
            's',
            0.05,
            60.0,
            'velocity mode: with no cmd_vel for this long (by the node clock) the fish is '
            'sent to rest',
        ),
        _S(
            'speed_kp',
            0.0,
            '1',
            0.0,
            10.0,
            'velocity mode: forward speed reference per m/s of speed error (PI, proportional)',
        ),
        _S(
            'speed_ki',
            0.3,
            '1/s',
            0.0,
            10.0,
            'velocity mode: forward speed reference per m of integrated speed error (0: none)',
        ),
        _S(
            'yaw_kp',
            0.0,
            '1',
            0.0,
            10.0,
            'velocity mode: yaw rate reference per rad/s of yaw rate error (PI, proportional)',
        ),
        _S(
            'yaw_ki',
            0.3,
            '1/s',
            0.0,
            10.0,
            'velocity mode: yaw rate reference per rad of integrated yaw rate error (0: none)',
        ),
        _S(
            'controller',
            'los',
            '',
            0,
            0,
            'who steers while no safety rule does: los (the heading controller on integral '
            'LOS guidance) or learned (the policy of policy_file; the fence, a lost pose, '
            'arrival and goal_timeout still rule it)',
            CONTROLLERS,
        ),
        _S(
            'policy_file',
            '',
            '',
            0,
            0,
            'the policy.npz that controller learned flies (written by fish learn); empty: '
            'the goto policy shipped with the package',
        ),
        _S(
            'max_speed',
            0.6,
            'm/s',
            0.01,
            100.0,
            'fastest the fish can swim; a pose jumping further is dropped',
        ),
    )
}


class _Checked:
    """What every :class:`PilotConfig` does beyond its fields."""

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, SETTINGS[f.name].check(getattr(self, f.name)))
        if self.turn_exit > self.turn_enter:
            raise PilotError(
                f'turn_exit ({self.turn_exit:g} deg) must not exceed turn_enter '
                f'({self.turn_enter:g} deg)'
            )

    def replace(self, **changes):
        unknown = sorted(set(changes) - set(SETTINGS))
        if unknown:
            raise PilotError(
                f'unknown pilot setting(s) {", ".join(unknown)}; known: {", ".join(SETTINGS)}'
            )
        return dataclasses.replace(self, **changes)

    def as_dict(self):
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: The pilot's settings as one frozen, validated value: a field per entry of
#: :data:`SETTINGS`, its default from there.
PilotConfig = make_dataclass(
    'PilotConfig',
    [(name, type(s.default), field(default=s.default)) for name, s in SETTINGS.items()],
    bases=(_Checked,),
    frozen=True,
)
PilotConfig.__module__ = __name__
