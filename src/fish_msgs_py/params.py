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


def declare_read_only(node, table):
    """Declare every parameter of ``table`` read-only; return {name: value}."""
    for name, (default, text, extras) in table.items():
        node.declare_parameter(name, default, ParameterDescriptor(
            description=text, read_only=True, **(extras or {})))
    return {name: node.get_parameter(name).value for name in table}


def help_text(intro_lines, table, width=21):
    """``--help`` text: the intro, then each parameter's default and description."""
    lines = list(intro_lines) + ['', 'parameters (read-only):']
    for name, (default, text, _) in table.items():
        lines.append(f'  {name:<{width}} default {default!s:<40.40}')
        lines.append(f'  {"":<{width}} {text}')
    return '\n'.join(lines)
