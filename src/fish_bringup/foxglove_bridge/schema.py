"""The ``ros2msg`` schema text of a ROS 2 message type, as foxglove_bridge sends it.

The text is the type's own ``.msg`` file, then every type it depends on, each once (depth
first, in field order) after a line of 80 ``=`` and ``MSG: pkg/Type``. The dependency's name
is written without ``/msg/``: Foxglove's parser refuses ``MSG: pkg/msg/Type``.

The ``.msg`` files are read from ``share/PACKAGE/msg/`` of the ament prefixes (the ROS wheels
install them under the Python environment's prefix, which is used when
``AMENT_PREFIX_PATH`` is unset); a type whose file is not found falls back to the text the
rosbags type store generates for it (no comments, the same fields).
"""

import os
import re
import sys
from pathlib import Path

from fish_bringup.errors import BridgeError

SEPARATOR = '=' * 80

#: The primitive field types of ROS 2 interface definitions.
PRIMITIVES = frozenset(
    (
        'bool',
        'byte',
        'char',
        'float32',
        'float64',
        'int8',
        'uint8',
        'int16',
        'uint16',
        'int32',
        'uint32',
        'int64',
        'uint64',
        'string',
        'wstring',
        'time',
        'duration',
    )
)

_FIELD = re.compile(r'^\s*([A-Za-z][\w/]*)(?:<=\d+)?(?:\[[^\]]*\])?\s+([A-Za-z]\w*)(.*)$')


class SchemaError(BridgeError, LookupError):
    """A message type whose definition cannot be found (says where it looked)."""


def split_type(name):
    """``(package, kind, Type)`` of ``pkg/msg/Type``, ``pkg/Type`` (kind ``msg``) or
    ``pkg/srv/Type``; raises :class:`SchemaError` for anything else."""
    parts = name.strip().split('/')
    if len(parts) == 2 and all(parts):
        return parts[0], 'msg', parts[1]
    if len(parts) == 3 and all(parts) and parts[1] in ('msg', 'srv', 'action'):
        return parts[0], parts[1], parts[2]
    raise SchemaError(f'{name!r} is not a ROS type name (pkg/msg/Type)')


def dependencies(text, package):
    """Complex field types of a definition, in order, as ``pkg/msg/Type`` (a bare ``Type``
    is of ``package``, the package of the definition itself)."""
    out = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        match = _FIELD.match(line)
        if not match:
            continue
        kind, rest = match.group(1), match.group(3).strip()
        if rest.startswith('='):  # a constant: always a primitive
            continue
        if kind in PRIMITIVES:
            continue
        if kind == 'Header':  # the ROS 1 shorthand some definitions still use
            kind = 'std_msgs/Header'
        pkg, _, name = split_type(kind if '/' in kind else f'{package}/{kind}')
        full = f'{pkg}/msg/{name}'
        if full not in out:
            out.append(full)
    return out


def default_prefixes(environ=None):
    """The ament prefixes to read definitions from: ``AMENT_PREFIX_PATH``, then this Python
    environment's prefix (where the ROS wheels put ``share/``)."""
    environ = os.environ if environ is None else environ
    prefixes = [Path(p) for p in environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for extra in (sys.prefix, sys.base_prefix):
        if Path(extra) not in prefixes:
            prefixes.append(Path(extra))
    return prefixes


class DefinitionFiles:
    """Reads ``share/PACKAGE/KIND/Type.KIND`` from a list of prefixes (first found wins).

    Args:
        prefixes: directories (default: :func:`default_prefixes`).
        fallback: ``type name -> text or None`` for a type without a file (default: the
            rosbags type store of Jazzy); None for no fallback.
    """

    def __init__(self, prefixes=None, fallback='rosbags'):
        self.prefixes = list(default_prefixes() if prefixes is None else prefixes)
        self._fallback = _rosbags_definition if fallback == 'rosbags' else fallback
        self._cache = {}

    def __call__(self, name):
        """The definition text of ``pkg/msg/Type`` (or ``pkg/srv/Type``: the whole .srv)."""
        if name in self._cache:
            return self._cache[name]
        pkg, kind, base = split_type(name)
        for prefix in self.prefixes:
            path = Path(prefix) / 'share' / pkg / kind / f'{base}.{kind}'
            if path.is_file():
                text = path.read_text()
                break
        else:
            text = self._fallback(f'{pkg}/{kind}/{base}') if self._fallback else None
            if text is None:
                raise SchemaError(
                    f'no definition of {pkg}/{kind}/{base}: no share/{pkg}/{kind}/{base}.{kind} '
                    f'under {", ".join(map(str, self.prefixes)) or "no prefix"} '
                    '(set AMENT_PREFIX_PATH to the prefix of the ROS install that has it)'
                )
        self._cache[name] = text
        return text


def _rosbags_definition(name):
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - rosbags is a dependency of the suite
        return None
    store = _rosbags_definition.store = getattr(_rosbags_definition, 'store', None) or (
        get_typestore(Stores.ROS2_JAZZY)
    )
    if name not in store.fielddefs:
        return None
    text, _ = store.generate_msgdef(name, ros_version=2)
    return text.split('\n' + SEPARATOR + '\n', 1)[0]  # its own part: deps are added here


def message_definition(name, read=None):
    """The full ``ros2msg`` schema text of message type ``name`` (see the module doc).

    Args:
        name: ``pkg/msg/Type`` (or ``pkg/Type``).
        read: ``pkg/msg/Type -> definition text`` (default: a :class:`DefinitionFiles`).
    """
    read = read or _default_reader()
    pkg, kind, base = split_type(name)
    if kind != 'msg':
        raise SchemaError(f'{name!r} is not a message type')
    root = f'{pkg}/msg/{base}'
    parts = [read(root).rstrip('\n')]
    seen = {root}
    stack = list(reversed(dependencies(parts[0], pkg)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        dpkg, _, dbase = split_type(dep)
        text = read(dep).rstrip('\n')
        parts.append(f'{SEPARATOR}\nMSG: {dpkg}/{dbase}\n{text}')
        stack.extend(reversed([d for d in dependencies(text, dpkg) if d not in seen]))
    return '\n'.join(parts) + '\n'


def service_definitions(name, read=None):
    """``(request text, response text)`` of service type ``pkg/srv/Type``: the full schema
    text of each half (``pkg/srv/Type_Request``, ``_Response``), with their dependencies."""
    read = read or _default_reader()
    pkg, kind, base = split_type(name)
    if kind != 'srv':
        raise SchemaError(f'{name!r} is not a service type (pkg/srv/Type)')
    text = read(f'{pkg}/srv/{base}')
    halves = re.split(r'^---\s*$', text, maxsplit=1, flags=re.M)
    if len(halves) != 2:
        raise SchemaError(f'the definition of {name} has no --- between request and response')

    def half(part):
        stub = {f'{pkg}/msg/{base}__half': part}
        return message_definition(
            f'{pkg}/msg/{base}__half', lambda n: stub[n] if n in stub else read(n)
        )

    return half(halves[0].strip('\n')), half(halves[1].strip('\n'))


_READER = None


def _default_reader():
    global _READER
    if _READER is None:
        _READER = DefinitionFiles()
    return _READER
