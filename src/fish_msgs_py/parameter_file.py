"""The one reader and the one writer of ROS parameter files (pure: no rclpy).

A ROS parameter file maps a node name (or ``/**``, every node) to its ``ros__parameters``::

    /**:
      ros__parameters:
        C_D: 0.31

as ``--ros-args --params-file`` takes it. `fish fit` writes the fitted model as one,
`fish optimize` the best gait, and `fish simulate --model`, `--gait FILE` and `fish up` read
them. (rclpy's ``parameter_dict_from_yaml_file`` needs rclpy, which the pure cores never
import.)
"""

from pathlib import Path

import yaml

from fish_msgs_py.errors import ParameterFileError
from fish_msgs_py.yaml_file import read_yaml

#: Every node: the section name `fish fit` and `fish optimize` write.
ALL_NODES = '/**'
_SHAPE = 'NODE: {ros__parameters: {NAME: VALUE, ...}} with NODE a node name or /**'


def read_yaml_file(path):
    """The YAML document of the file ``path`` (None for an empty file).

    Raises:
        ParameterFileError: the file cannot be read or is not YAML (naming it and why).
    """
    return read_yaml(path, ParameterFileError)


def is_parameter_file(data):
    """Whether a YAML document has the shape of a ROS parameter file (every top-level value a
    mapping holding a ``ros__parameters`` mapping)."""
    return (
        isinstance(data, dict)
        and bool(data)
        and all(
            isinstance(body, dict) and isinstance(body.get('ros__parameters'), dict)
            for body in data.values()
        )
    )


def parameter_sections(data, path):
    """{node: {name: value}} of a YAML document read from ``path`` (named in the errors).

    Raises:
        ParameterFileError: ``data`` is not a ROS parameter file: what is wrong and where.
    """
    if not isinstance(data, dict) or not data:
        held = 'nothing' if data is None else f'a {type(data).__name__}'
        raise ParameterFileError(
            f'{path}: a ROS parameter file maps a node name to '
            f'ros__parameters ({_SHAPE}); this one holds {held}'
        )
    out = {}
    for node, body in data.items():
        params = body.get('ros__parameters') if isinstance(body, dict) else None
        if not isinstance(params, dict):
            raise ParameterFileError(
                f'{path}: {node!r} has no ros__parameters mapping (expected {_SHAPE})'
            )
        out[str(node)] = dict(params)
    return out


def read_parameter_file(path):
    """{node: {name: value}} of the ROS parameter file ``path``, sections in file order.

    Raises:
        ParameterFileError: the file cannot be read, is not YAML or not a parameter file.
    """
    return parameter_sections(read_yaml_file(path), path)


def parameter_file_text(parameters, node=ALL_NODES, comment=''):
    """The text of a ROS parameter file of one section: ``parameters`` (in their order) for
    ``node``, after ``comment``'s lines as ``#`` comments."""
    header = ''.join(f'# {line}\n' for line in comment.splitlines())
    return header + yaml.safe_dump({node: {'ros__parameters': dict(parameters)}}, sort_keys=False)


def write_parameter_file(path, parameters, node=ALL_NODES, comment=''):
    """Write :func:`parameter_file_text` into ``path``; return the path."""
    path = Path(path)
    path.write_text(parameter_file_text(parameters, node, comment), encoding='utf-8')
    return path
