"""Tables of read-only node parameters: declaration with descriptors, and --help text.

A table maps a parameter name to ``(default, description, extras)``, where ``extras`` holds
ParameterDescriptor fields such as a range (:func:`float_range`, :func:`int_range`).
Imports rclpy: nodes only.
"""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


def float_range(low, high):
    """Descriptor extras for a floating-point range [low, high]."""
    return {'floating_point_range': [FloatingPointRange(from_value=float(low),
                                                        to_value=float(high), step=0.0)]}


def int_range(low, high):
    """Descriptor extras for an integer range [low, high]."""
    return {'integer_range': [IntegerRange(from_value=int(low), to_value=int(high), step=1)]}


def declare_read_only(node, table, writable=()):
    """Declare every parameter of ``table`` read-only (but those named in ``writable``);
    return {name: value}."""
    for name, (default, text, extras) in table.items():
        node.declare_parameter(name, default, ParameterDescriptor(
            description=text, read_only=name not in writable, **(extras or {})))
    return {name: node.get_parameter(name).value for name in table}


ROBOT_HELP = ('robot description file (YAML: links, joints, markers, tank), or the name of '
              "a shipped one ('prototype', 'eel'); '': the prototype. The parameters marked "
              '"from the robot" default to it and must agree with it')


def declare_robot(node, derived=None):
    """Declare ``robot`` and the parameters ``derived`` from it; refuse contradictions.

    Args:
        derived: {name: (robot -> value, description, descriptor extras)}.

    Returns:
        (robot, {name: value}); raises :class:`~fish_msgs_py.robot.RobotError` naming the
        parameter, its value and the file's when a parameter contradicts the robot file.
    """
    from fish_msgs_py.robot import load_robot

    node.declare_parameter('robot', '', ParameterDescriptor(description=ROBOT_HELP,
                                                            read_only=True))
    robot = load_robot(node.get_parameter('robot').value)
    values = {}
    for name, (value_of, text, extras) in (derived or {}).items():
        expected = value_of(robot)
        default = list(expected) if isinstance(expected, tuple) else expected
        node.declare_parameter(name, default, ParameterDescriptor(
            description=f'{text} (from the robot)', read_only=True, **(extras or {})))
        value = node.get_parameter(name).value
        robot.check_agrees(name, value, expected)
        values[name] = value
    return robot, values


def robot_help_lines(derived, width=21):
    """``--help`` lines of ``robot`` and of the parameters derived from it (prototype values)."""
    from fish_msgs_py.robot import PROTOTYPE

    table = {'robot': ("''", ROBOT_HELP, None)}
    table.update({name: (value_of(PROTOTYPE), text + ' (from the robot)', None)
                  for name, (value_of, text, _) in derived.items()})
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
