"""Node parameters: the suite's node base, declaration with descriptors, and --help text.

A table maps a parameter name to ``(default, description, extras)``, where ``extras`` holds
ParameterDescriptor fields such as a range (:func:`float_range`, :func:`int_range`).
Imports rclpy: nodes only.
"""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from fish_msgs_py import diagnostics

#: A whole number given for a floating-point parameter (or a list of them for a list of
#: floats) is taken as that float: `ros2 param set /fish/cpg frequency 2`, `-p K_p:=5`.
_WHOLE_TO_FLOAT = {
    Parameter.Type.INTEGER: Parameter.Type.DOUBLE,
    Parameter.Type.INTEGER_ARRAY: Parameter.Type.DOUBLE_ARRAY,
}


def as_declared_type(param, declared):
    """``param`` as a floating-point one when it is a whole number (or list of them) given
    for a parameter of type ``declared`` (a :class:`Parameter.Type`); else unchanged."""
    if _WHOLE_TO_FLOAT.get(param.type_) == declared:
        value = param.value
        value = float(value) if declared == Parameter.Type.DOUBLE else [float(v) for v in value]
        return Parameter(param.name, declared, value)
    return param


#: The parameters rclpy's Node declares itself (and reads an override of).
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')


class FishNode(Node):
    """A node of the suite: rclpy's Node, taking whole numbers for floating-point
    parameters, at start-up (``-p frequency:=2``) and at run time (``ros2 param set``),
    before any check of the node's own (rclpy would refuse them as the wrong type).

    A parameter refused at run time, by its descriptor (range, read-only, type) in rclpy or
    by a check of the node's own, is counted in :attr:`parameter_refusals` and keeps the
    node's /diagnostics at WARN with the reason for
    :data:`~fish_msgs_py.diagnostics.REFUSAL_WARN_S` (through :meth:`diagnostic_array`),
    like a refused input. rclpy refuses a range before any callback of the node runs, so
    the refusal is seen where every path to a parameter meets: ``set_parameters`` and
    ``set_parameters_atomically`` (``ros2 param set`` and the parameter services call the
    latter). It is not a pre-set callback: rclpy concatenates what every pre-set callback
    returns, so a second one would give each parameter twice.
    """

    def __init__(self, *args, **kwargs):
        # every override (-p, --params-file) is declared as it was given, untyped, so that
        # declare_parameter reads it through rclpy's public API and declares it again
        # with its declared type (a whole 2 for a float: 2.0)
        kwargs.setdefault('automatically_declare_parameters_from_overrides', True)
        self._as_given = set()  # rclpy's own declarations (use_sim_time) come in __init__
        super().__init__(*args, **kwargs)
        #: overrides declared as given and not yet declared by the node itself
        self._as_given = set(self._declared_names()) - set(RCLPY_PARAMETERS)
        self.parameter_refusals = diagnostics.Refusals()
        self.add_pre_set_parameters_callback(self._whole_numbers_as_floats)

    def _declared_names(self):
        return self.list_parameters([], 0).names

    def unknown_parameters(self):
        """The overrides given (``-p``, a parameter file) that the node does not declare:
        a typo, or a parameter of another node."""
        return sorted(self._as_given)

    def forget_unknown_parameters(self):
        """Log and undeclare :meth:`unknown_parameters` (:func:`~fish_msgs_py.runner.run_node`
        calls it once the node is built)."""
        for name in self.unknown_parameters():
            self.get_logger().warn(
                f'unknown parameter {name!r} (given {self.get_parameter(name).value!r}) '
                'ignored: not a parameter of this node (see its --help)'
            )
            self.undeclare_parameter(name)
        self._as_given.clear()

    def set_parameters(self, parameter_list):
        results = super().set_parameters(parameter_list)
        for param, result in zip(parameter_list, results, strict=False):
            self._note_parameter_result([param], result)
        return results

    def set_parameters_atomically(self, parameter_list, *, note_refusal=True):
        """rclpy's, and a refusal counted for /diagnostics unless ``note_refusal`` is False
        (a node that reports the refusal of its own request in its own way)."""
        result = super().set_parameters_atomically(parameter_list)
        if note_refusal:
            self._note_parameter_result(parameter_list, result)
        return result

    def _note_parameter_result(self, parameter_list, result):
        if result.successful:
            return
        names = ', '.join(p.name for p in parameter_list)
        given = (
            ', '.join(f'{p.name} = {p.value!r}' for p in parameter_list)
            if len(parameter_list) <= 3
            else f'{len(parameter_list)} parameters at once ({names})'
        )
        reason = result.reason or 'refused'
        self.parameter_refusals.note(f'{given}: {reason}')
        self.get_logger().warn(f'parameter refused, value unchanged: {given}: {reason}')

    def diagnostic_array(self, name, hardware_id, level, message, values, stamp, more=()):
        """:func:`fish_msgs_py.diagnostics.diagnostic_array` of this node's status, raised to
        WARN with the reason while a parameter refusal is recent, and with the refusals'
        count and the last one among the values."""
        refusal = self.parameter_refusals.recent()
        if refusal:
            text = f'parameter refused (shown for {diagnostics.REFUSAL_WARN_S:g} s): {refusal}'
            message = text if level == diagnostics.OK else f'{message}; {text}'
            level = max(level, diagnostics.WARN)
        values = {
            **values,
            'parameters_refused': self.parameter_refusals.count,
            'last_parameter_refusal': self.parameter_refusals.last,
        }
        return diagnostics.diagnostic_array(name, hardware_id, level, message, values, stamp, more)

    def publish_status(self, label, hardware_id, level, message, values, more=(), stamp=None):
        """Publish this node's status on its ``pub_diag`` (the /diagnostics publisher every
        node makes): :meth:`diagnostic_array` named ``'<fully qualified name>: <label>'``,
        stamped ``stamp`` (default: the node's clock now)."""
        self.pub_diag.publish(
            self.diagnostic_array(
                f'{self.get_fully_qualified_name()}: {label}',
                hardware_id,
                level,
                message,
                values,
                self.get_clock().now().to_msg() if stamp is None else stamp,
                more,
            )
        )

    def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
        if name in self._as_given and not ignore_override:
            given = self.get_parameter(name)
            self.undeclare_parameter(name)
            self._as_given.discard(name)
            if value is not None:  # the declared type is the default's, as in rclpy
                declared = Parameter.Type.from_parameter_value(value)
                given = as_declared_type(given, declared)
                if given.type_ != declared:
                    raise InvalidParameterTypeException(given, declared.name)
            value, ignore_override = given.value, True
        try:
            return super().declare_parameter(name, value, descriptor, ignore_override)
        except InvalidParameterValueException as exc:
            # rclpy's range text shows an open end as its nearest float (Min: 5e-324): say
            # the rule as the descriptor states it, then rclpy's reason
            rule = descriptor.additional_constraints if descriptor is not None else ''
            if not rule:
                raise
            raise InvalidParameterValueException(
                name,
                value,
                f'{name} {rule} (rclpy: {str(exc.args[0]).split("Reason: ", 1)[-1]})',
            ) from None

    def _whole_numbers_as_floats(self, parameters):
        out = []
        for param in parameters:
            if self.has_parameter(param.name):
                param = as_declared_type(param, self.get_parameter(param.name).type_)
            out.append(param)
        return out


def float_range(low, high):
    """Descriptor extras for a floating-point range [low, high]."""
    return {
        'floating_point_range': [
            FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
        ]
    }


def int_range(low, high):
    """Descriptor extras for an integer range [low, high]."""
    return {'integer_range': [IntegerRange(from_value=int(low), to_value=int(high), step=1)]}


def declare_read_only(node, table, writable=()):
    """Declare every parameter of ``table`` read-only (but those named in ``writable``);
    return {name: value}."""
    for name, (default, text, extras) in table.items():
        node.declare_parameter(
            name,
            default,
            ParameterDescriptor(
                description=text, read_only=name not in writable, **(extras or {})
            ),
        )
    return {name: node.get_parameter(name).value for name in table}


ROBOT_HELP = (
    'robot description file (YAML: links, joints, markers, tank), or the name of '
    "a shipped one ('prototype', 'eel'); '': the prototype. The parameters marked "
    '"from the robot" default to it and must agree with it'
)


def declare_robot(node, derived=None):
    """Declare ``robot`` and the parameters ``derived`` from it; refuse contradictions.

    Args:
        derived: {name: (robot -> value, description, descriptor extras)}.

    Returns:
        (robot, {name: value}); raises :class:`~fish_msgs_py.robot.RobotError` naming the
        parameter, its value and the file's when a parameter contradicts the robot file.
    """
    from fish_msgs_py.robot import load_robot

    node.declare_parameter(
        'robot', '', ParameterDescriptor(description=ROBOT_HELP, read_only=True)
    )
    robot = load_robot(node.get_parameter('robot').value)
    values = {}
    for name, (value_of, text, extras) in (derived or {}).items():
        expected = value_of(robot)
        default = list(expected) if isinstance(expected, tuple) else expected
        node.declare_parameter(
            name,
            default,
            ParameterDescriptor(
                description=f'{text} (from the robot)', read_only=True, **(extras or {})
            ),
        )
        value = node.get_parameter(name).value
        robot.check_agrees(name, value, expected)
        values[name] = value
    return robot, values


def robot_help_lines(derived, width=21):
    """``--help`` lines of ``robot`` and of the parameters derived from it (prototype values)."""
    from fish_msgs_py.robot import PROTOTYPE

    table = {'robot': ("''", ROBOT_HELP, None)}
    table.update(
        {
            name: (value_of(PROTOTYPE), text + ' (from the robot)', None)
            for name, (value_of, text, _) in derived.items()
        }
    )
    return _lines(table, width)


def parameter_lines(table, width=21):
    """``--help`` lines of a parameter table: each name, default and description."""
    return _lines(table, width)


def _lines(table, width):
    lines = []
    for name, (default, text, _) in table.items():
        if isinstance(default, tuple):
            default = list(default)
        lines.append(f'  {name:<{width}} default {default!s:<40.40}')
        lines.append(f'  {"":<{width}} {text}')
    return lines


def help_text(intro_lines, table, width=21, derived=None):
    """``--help`` text: the intro, then each parameter's default and description."""
    lines = list(intro_lines) + ['', 'parameters (read-only):']
    if derived is not None:
        lines += robot_help_lines(derived, width)
    lines += _lines(table, width)
    return '\n'.join(lines)
