"""ROS parameter values <-> the plain values of Foxglove's Parameters (no ROS import).

The type codes are rcl_interfaces/msg/ParameterType's; a ROS ParameterValue is handled as
(type code, value), where value is the field of that type.
"""

from fish_bringup.errors import BridgeError

NOT_SET, BOOL, INTEGER, DOUBLE, STRING, BYTE_ARRAY = 0, 1, 2, 3, 4, 5
BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY = 6, 7, 8, 9
#: type code -> the field of rcl_interfaces/msg/ParameterValue holding it.
FIELDS = {
    BOOL: 'bool_value',
    INTEGER: 'integer_value',
    DOUBLE: 'double_value',
    STRING: 'string_value',
    BYTE_ARRAY: 'byte_array_value',
    BOOL_ARRAY: 'bool_array_value',
    INTEGER_ARRAY: 'integer_array_value',
    DOUBLE_ARRAY: 'double_array_value',
    STRING_ARRAY: 'string_array_value',
}


class ParameterValueError(BridgeError, ValueError):
    """A value from a client that no ROS parameter type can hold."""


def split_name(full):
    """``(node, parameter)`` of a Foxglove parameter name ``/ns/node.param`` (the
    foxglove_bridge convention; node names hold no dot, parameter names may)."""
    node, dot, param = full.partition('.')
    if not dot or not node.startswith('/') or not param:
        raise ParameterValueError(f'parameter {full!r} is not named /namespace/node.parameter')
    return node, param


def to_plain(type_code, value):
    """``(plain value or None, hint)`` of a ROS value; hint is 'float64', 'float64_array',
    'byte_array' or None (Foxglove's ParameterType hints)."""
    if type_code == NOT_SET:
        return None, None
    if type_code == DOUBLE:
        return float(value), 'float64'
    if type_code == DOUBLE_ARRAY:
        return [float(v) for v in value], 'float64_array'
    if type_code == BYTE_ARRAY:
        return bytes(b[0] if isinstance(b, bytes) else b for b in value), 'byte_array'
    if type_code in (BOOL_ARRAY, INTEGER_ARRAY, STRING_ARRAY):
        return list(value), None
    return value, None


def from_plain(value, hint=None, name='parameter'):
    """``(type code, value)`` of a client's value; a whole number hinted 'float64' is a
    double. Raises :class:`ParameterValueError` naming the parameter."""
    if hint == 'float64' and isinstance(value, (int, float)) and not isinstance(value, bool):
        return DOUBLE, float(value)
    if hint == 'float64_array' and isinstance(value, list):
        return DOUBLE_ARRAY, [float(v) for v in value]
    if isinstance(value, bool):
        return BOOL, value
    if isinstance(value, int):
        return INTEGER, value
    if isinstance(value, float):
        return DOUBLE, value
    if isinstance(value, str):
        return STRING, value
    if isinstance(value, (bytes, bytearray)):
        return BYTE_ARRAY, bytes(value)
    if isinstance(value, list):
        if all(isinstance(v, bool) for v in value):
            return BOOL_ARRAY, list(value)
        if all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            return INTEGER_ARRAY, list(value)
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return DOUBLE_ARRAY, [float(v) for v in value]
        if all(isinstance(v, str) for v in value):
            return STRING_ARRAY, list(value)
    raise ParameterValueError(
        f'{name}: a ROS parameter is a bool, integer, double, string, bytes or a list of one '
        f'of these; received {value!r}'
    )
