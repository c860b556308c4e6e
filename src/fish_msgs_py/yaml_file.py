"""Reading a YAML file with one clear error (pure: no rclpy).

Every YAML file the suite reads by path (a system description, a markers file, a tank or
camera calibration, a ROS parameter file) goes through :func:`read_yaml` or
:func:`read_yaml_mapping`, which raise the caller's own exception type, so that a missing,
unreadable or malformed file is refused the same way everywhere: with its path and why.
"""

from pathlib import Path

import yaml

from fish_msgs_py.errors import FishMsgsError


def _name(path, what):
    return f'{what} {path}' if what else str(path)


def read_yaml(path, error=FishMsgsError, what=''):
    """The YAML document of the file ``path`` (None for an empty file).

    Args:
        path: the file.
        error: the exception type to raise (the caller's package's).
        what: what the file is, put before its path in the errors (``'markers file'``).

    Raises:
        error: the file cannot be read (``... cannot read it (No such file or directory)``)
            or is not valid YAML (in one line: where, and YAML's own reason).
    """
    try:
        text = Path(path).read_text(encoding='utf-8')
    except OSError as exc:
        raise error(f'{_name(path, what)}: cannot read it ({exc.strerror or exc})') from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:  # one line: where, and YAML's reason
        mark = getattr(exc, 'problem_mark', None)
        where = '' if mark is None else f' at line {mark.line + 1}, column {mark.column + 1}'
        reason = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise error(f'{_name(path, what)} is not valid YAML{where}: {reason}') from None


def read_yaml_mapping(path, error=FishMsgsError, what='', expected='a mapping'):
    """The YAML mapping of the file ``path``: :func:`read_yaml`, and refused when the
    document is not a mapping.

    Args:
        path, error, what: as :func:`read_yaml`.
        expected: what the mapping holds, for the error (``'a mapping with markers'``).

    Raises:
        error: as :func:`read_yaml`, or the document is not a mapping (saying what it holds
            and what was expected).
    """
    data = read_yaml(path, error, what)
    if not isinstance(data, dict):
        held = 'nothing' if data is None else f'a {type(data).__name__}'
        raise error(f'{_name(path, what)}: expected {expected}; the file holds {held}')
    return data
