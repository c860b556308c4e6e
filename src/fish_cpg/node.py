"""The cpg node: gait commands in; body curve and joint targets out.

Every gait field is a ROS parameter (descriptor with range and description from
:data:`fish_msgs_py.gait.FIELDS`); a gait is applied by setting its parameters atomically,
whether it arrives on ``gait_command``, from ``fish gait`` (``SetParametersAtomically``),
from ``ros2 param set`` or from a parameter file. All paths go through the same validation.
"""

import math
import sys

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.parameter import Parameter

from fish_cpg.errors import CpgError
from fish_cpg.generator import DEFAULT_SHAPE_TRANSITION_S, GaitGenerator
from fish_msgs_py import contract, convert, qos
from fish_msgs_py.diagnostics import OK, REFUSAL_WARN_S, WARN, Refusals
from fish_msgs_py.errors import GaitCommandError
from fish_msgs_py.gait import DEFAULT_GAIT, FIELDS, PRESETS, Gait, GaitCommand
from fish_msgs_py.params import (
    FishNode,
    declare_read_only,
    declare_robot,
    float_range,
    int_range,
    robot_help_lines,
)
from fish_msgs_py.runner import run_node

#: Parameters that mirror the robot description: name -> (robot -> value, text, extras).
ROBOT_PARAMETERS = {
    'link_lengths': (
        lambda r: r.driven_link_lengths_m,
        'full lengths of the links behind the head, head to tail [m]; one joint '
        "per link; x of the curve is normalised by the driven links' total length",
        None,
    ),
    'head_length': (
        lambda r: r.head_length_m,
        'full length of the rigid head [m]; places the curve in fish_head',
        None,
    ),
}

NODE_NAME = 'cpg'

#: The start-up preset, declared first: its values are the gait parameters' defaults.
MOTION_PARAMETER = {
    'motion': (
        'cruising_straight',
        'start-up preset whose values are the defaults of the gait '
        'parameters: ' + ', '.join(PRESETS) + '; switch at run time with gait commands',
        None,
    ),
}

#: The node's other parameters, declared after the gait fields: name -> (default, text,
#: descriptor extras); read-only but those in :data:`WRITABLE`.
PARAMETERS = {
    'control_rate': (
        50.0,
        'rate of joint_targets, cpg_state and body_curve [Hz]; the '
        'oscillator is integrated exactly, so this sets only the output rate',
        float_range(1.0, 1000.0),
    ),
    'curve_samples': (41, 'points of body_curve along the driven part', int_range(2, 1000)),
    'shape_transition_s': (
        DEFAULT_SHAPE_TRANSITION_S,
        'seconds over which a change of k, c0-c2 or driven_joints is blended '
        '(those enter the curve directly and would step the joint targets); '
        '0: at once, as the bare equations',
        float_range(0.0, 10.0),
    ),
    'diagnostics_period': (1.0, 'period of /diagnostics [s]', float_range(0.1, 60.0)),
}
WRITABLE = ('curve_samples',)


def gait_parameter_descriptor(spec, robot=None):
    """The ROS ParameterDescriptor of a gait field: its real limits (an open end, which a
    range cannot say, in the constraints; ``driven_joints`` up to the robot's joints)."""
    unit = '' if spec.unit == '1' else f' [{spec.unit}]'
    limits = spec.limits_text()
    maximum = spec.maximum
    if spec.name == 'driven_joints' and robot is not None:
        maximum = robot.n_joints
        limits = f'>= 0 and <= {maximum} (the joints of the robot)'
    desc = ParameterDescriptor(
        description=f'{spec.description}{unit}', additional_constraints=f'must be {limits}'
    )
    if spec.kind is int:
        desc.integer_range = [
            IntegerRange(from_value=int(spec.minimum), to_value=int(maximum), step=1)
        ]
    else:
        # an open end as the smallest value accepted: `ros2 param describe` shows it, and
        # rclpy refuses the open end itself (0 for frequency) as out of range
        low = float(spec.minimum)
        if spec.minimum_exclusive:
            low = math.nextafter(low, math.inf)
        desc.floating_point_range = [
            FloatingPointRange(from_value=low, to_value=float(spec.maximum), step=0.0)
        ]
    return desc


class CpgNode(FishNode):
    """ROS wrapper of :class:`~fish_cpg.generator.GaitGenerator`."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, namespace=contract.NAMESPACE, **kwargs)
        # the preset named by `motion` gives the defaults; gait parameters given explicitly
        # (a parameter file, -p) still win over it
        declare_read_only(self, MOTION_PARAMETER)
        motion = self.get_parameter('motion').value
        if motion not in PRESETS:
            raise GaitCommandError(
                f"parameter 'motion' must be a preset ({', '.join(PRESETS)}), received {motion!r}",
                'motion',
            )
        self.robot, _ = declare_robot(self, ROBOT_PARAMETERS)
        for name, spec in FIELDS.items():
            self.declare_parameter(
                name, getattr(PRESETS[motion], name), gait_parameter_descriptor(spec, self.robot)
            )
        declare_read_only(self, PARAMETERS, writable=WRITABLE)

        gait = self._gait_from({})
        self.generator = GaitGenerator(
            gait,
            self.get_parameter('link_lengths').value,
            self.get_parameter('head_length').value,
            shape_transition_s=self.get_parameter('shape_transition_s').value,
            joint_names=self.robot.joints,
        )
        self.generator.outputs(2)  # compile the chain fit now, not in the first tick
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.refusals = Refusals()
        self._commands_applied = 0

        self.pub_gait = qos.publisher(self, contract.TOPIC_GAIT)
        self.pub_state = qos.publisher(self, contract.TOPIC_CPG_STATE)
        self.pub_curve = qos.publisher(self, contract.TOPIC_BODY_CURVE)
        self.pub_marker = qos.publisher(self, contract.TOPIC_BODY_CURVE_MARKER)
        self.pub_targets = qos.publisher(self, contract.TOPIC_JOINT_TARGETS)
        self.pub_diag = qos.publisher(self, contract.TOPIC_DIAGNOSTICS)
        qos.subscription(self, contract.TOPIC_GAIT_COMMAND, self._on_gait_command)
        self._last_tick = None
        self.create_timer(1.0 / self.get_parameter('control_rate').value, self._tick)
        self.create_timer(
            self.get_parameter('diagnostics_period').value, self._publish_diagnostics
        )
        self._publish_gait()
        self.get_logger().info(
            f'cpg up: {self.generator.motion_class} gait, {self.generator.n_joints} joints, '
            f'{self.get_parameter("control_rate").value:g} Hz'
        )

    # --- parameters -----------------------------------------------------------------------

    def _gait_from(self, changes):
        values = {name: self.get_parameter(name).value for name in FIELDS}
        values.update(changes)
        return Gait.from_dict(values)

    def _validate_parameters(self, params):
        changes = {p.name: p.value for p in params if p.name in FIELDS}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            gait = self._gait_from(changes)
            self.generator.check_gait(gait)
        except GaitCommandError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params):
        if any(p.name in FIELDS for p in params):
            old = self.generator.gait.as_dict()
            self.generator.set_gait(self._gait_from({}))
            self._commands_applied += 1
            self._publish_gait()
            changed = [
                f'{k}={v:g}' for k, v in self.generator.gait.as_dict().items() if v != old[k]
            ]
            self.get_logger().info(
                f'gait applied: {self.generator.motion_class} '
                f'({", ".join(changed) or "no change"})'
            )

    # --- gait commands --------------------------------------------------------------------

    def _on_gait_command(self, msg):
        """Parse, resolve and apply a gait command; refuse it whole with a reason."""
        try:
            command = GaitCommand.parse(msg.data)
            gait = command.resolve(self.generator.gait)
        except GaitCommandError as exc:
            self._refuse(str(exc))
            return
        params = [Parameter(name, value=value) for name, value in gait.as_dict().items()]
        result = self.set_parameters_atomically(params, note_refusal=False)  # refused below
        if not result.successful:
            self._refuse(result.reason)

    def _refuse(self, reason):
        self.refusals.note(reason)
        self.get_logger().error(f'gait command refused, running gait unchanged: {reason}')
        self._publish_diagnostics()

    # --- outputs --------------------------------------------------------------------------

    def _publish_gait(self):
        self.pub_gait.publish(
            convert.gait_to_string(self.generator.gait, self.generator.motion_class)
        )

    def _tick(self):
        now = self.get_clock().now()
        if self._last_tick is not None:
            dt = (now - self._last_tick).nanoseconds * 1e-9
            if dt > 0:
                self.generator.advance(dt)
            elif dt < 0:
                self.get_logger().warn(f'time jumped back {-dt:.3f} s; holding the phase')
        self._last_tick = now
        stamp = now.to_msg()
        gen = self.generator
        s = gen.state
        targets, points = gen.outputs(self.get_parameter('curve_samples').value)
        self.pub_targets.publish(convert.joint_state(targets, gen.joint_names, stamp=stamp))
        self.pub_state.publish(
            convert.labelled_array(
                (s.b, s.m, s.phi, gen.tail_displacement_m()), convert.CPG_STATE_LABELS
            )
        )
        self.pub_curve.publish(convert.polygon_stamped(points, stamp=stamp))
        self.pub_marker.publish(convert.line_strip_marker(points, stamp=stamp))

    def _publish_diagnostics(self):
        gen = self.generator
        refusal = self.refusals.recent()  # WARN for REFUSAL_WARN_S after a refusal
        values = {
            **gen.gait.as_dict(),
            'motion_class': gen.motion_class,
            'commands_applied': self._commands_applied,
            'commands_refused': self.refusals.count,
            'last_refusal': self.refusals.last,
        }
        self.publish_status(
            'gait',
            'cpg',
            WARN if refusal else OK,
            (
                f'gait command refused (shown for {REFUSAL_WARN_S:g} s): {refusal}'
                if refusal
                else f'running {gen.motion_class}'
            ),
            {k: _text(v) for k, v in values.items()},
        )


def _text(value):
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value)


def main(args=None):
    """Entry point of ``fish-cpg`` (takes ``--ros-args`` like any ROS node)."""
    return run_node(CpgNode, 'fish-cpg', _help(), (GaitCommandError, CpgError), args)


def _help():
    lines = [
        'usage: fish-cpg [--ros-args -p NAME:=VALUE ... --params-file FILE -r __ns:=/NS]',
        '',
        'The CPG node of the robotic fish: gait commands in (/fish/gait_command), the body',
        'curve and joint targets out (/fish/joint_targets at control_rate).',
        '',
        'motion: the start-up preset whose values the gait parameters default to',
        '(default cruising_straight): ' + ', '.join(PRESETS) + '.',
        '',
        'gait parameters (apply several at once with `fish gait`):',
    ]
    for name, spec in FIELDS.items():
        unit = '' if spec.unit == '1' else f' [{spec.unit}]'
        lines.append(
            f'  {name:<14} default {getattr(DEFAULT_GAIT, name)!s:<10} {spec.limits_text()}{unit}'
        )
        lines.append(f'  {"":<14} {spec.description}')
    lines += ['', 'the robot (read-only; the cpg sends one target per joint of it):']
    lines += robot_help_lines(ROBOT_PARAMETERS, width=14)
    lines += [
        '',
        'other parameters: control_rate (Hz), curve_samples, shape_transition_s (s: the',
        'blend of k, c and driven_joints changes), diagnostics_period (s).',
    ]
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())
