"""MkDocs hook: the nodes' parameter tables, generated from the code's own declarations.

A page asks for a node's table with a line ``<!-- parameters: NODE -->`` (NODE one of
:data:`NODES`), and for the contract's topics with ``<!-- topics -->``. A table is built by
calling the very functions and tables each node declares its parameters with
(``declare_robot``, ``declare_read_only``, the ``PARAMETERS`` tables, the gait fields' and
the pilot settings' descriptors) on a recorder that stands in for the node: no rclpy
context, no DDS. So the pages list what the nodes declare, with the declared defaults (the
prototype robot's where they come from the robot file), ranges, read-only flags and
descriptions, and cannot drift from them.

``make lint`` and ``make test`` lint it with the rest.
"""

import math
import re
from types import SimpleNamespace

MARKER = re.compile(r'^<!-- parameters: (\w+) -->$', re.MULTILINE)
TOPICS_MARKER = '<!-- topics -->'


class Recorder:
    """Stands in for a node: records each ``declare_parameter`` call, in order."""

    def __init__(self):
        self.declared = {}

    def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
        """Record a declaration (the arguments of rclpy's ``Node.declare_parameter``)."""
        self.declared[name] = (value, descriptor)

    def get_parameter(self, name):
        """The declared default, as rclpy's ``Node.get_parameter`` gives a value."""
        return SimpleNamespace(value=self.declared[name][0])


def _cpg(node):
    from fish_cpg import node as m
    from fish_msgs_py.gait import FIELDS, PRESETS
    from fish_msgs_py.params import declare_read_only, declare_robot

    declare_read_only(node, m.MOTION_PARAMETER)
    robot, _ = declare_robot(node, m.ROBOT_PARAMETERS)
    motion = m.MOTION_PARAMETER['motion'][0]
    for name, spec in FIELDS.items():
        node.declare_parameter(
            name, getattr(PRESETS[motion], name), m.gait_parameter_descriptor(spec, robot)
        )
    declare_read_only(node, m.PARAMETERS, writable=m.WRITABLE)


def _sim(node):
    from fish_dynamics_sim import sim_parameters as m
    from fish_msgs_py.params import declare_read_only, declare_robot

    robot, _ = declare_robot(node, m.ROBOT_PARAMETERS)
    declare_read_only(node, m.table_for(robot), writable=m.CURRENT)


def _camera(node):
    from fish_dynamics_sim import camera_node as m
    from fish_msgs_py.params import declare_read_only, declare_robot

    declare_robot(node)
    declare_read_only(node, m.PARAMETERS, writable=('camera_occlude',))


def _fish_camera(node):
    from fish_msgs_py.params import declare_read_only
    from fish_tracker import camera_node as m

    declare_read_only(node, m.PARAMETERS)


def _servo_driver(node):
    from fish_msgs_py.params import declare_read_only, declare_robot
    from fish_servo_driver import node as m

    robot, _ = declare_robot(node)
    declare_read_only(node, m.parameter_table(robot.n_joints))


def _tracker(node):
    from fish_msgs_py.params import declare_read_only, declare_robot
    from fish_tracker import node as m
    from fish_tracker.body import BODY_MARKERS_HELP

    declare_robot(node, m.ROBOT_PARAMETERS)
    declare_read_only(node, m.PARAMETERS)
    declare_read_only(node, {'body_markers': (0, BODY_MARKERS_HELP, None)})


def _pilot(node):
    from fish_msgs_py.params import declare_read_only, declare_robot
    from fish_pilot import node as m
    from fish_pilot.config import SETTINGS

    declare_robot(node, m.ROBOT_PARAMETERS)
    declare_read_only(node, m.PARAMETERS)
    for name, setting in SETTINGS.items():
        node.declare_parameter(name, setting.default, m._descriptor(setting))


def _foxglove(node):
    from fish_bringup.foxglove_bridge import node as m
    from fish_msgs_py.params import declare_read_only

    declare_read_only(node, m.PARAMETERS)


#: node -> the declarations it makes, in its order (see each node's ``__init__``).
NODES = {
    'cpg': _cpg,
    'sim': _sim,
    'sim_camera': _camera,
    'servo_driver': _servo_driver,
    'tracker': _tracker,
    'camera': _fish_camera,
    'pilot': _pilot,
    'foxglove': _foxglove,
}


def declarations(node_name):
    """{parameter: (default, ParameterDescriptor)} of a node, in its declaration order."""
    recorder = Recorder()
    NODES[node_name](recorder)
    return recorder.declared


def _number(value):
    if isinstance(value, float):
        if math.isinf(value):
            return 'inf' if value > 0 else '-inf'
        return f'{value:g}'
    return str(value)


def _default(value):
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_number(v) for v in value) + ']'
    if isinstance(value, str):
        return f"`'{value}'`" if value == '' else f'`{value}`'
    if isinstance(value, bool):
        return f'`{str(value).lower()}`'
    return _number(value)


def _limits(descriptor):
    if descriptor is None:
        return ''
    parts = []
    for r in list(descriptor.floating_point_range) + list(descriptor.integer_range):
        low = r.from_value
        near = round(low, 9)  # an open minimum is declared as the next float above it
        low = (
            f'> {_number(near)}'
            if near != low and math.nextafter(near, math.inf) == low
            else _number(low)
        )
        parts.append(f'{low} .. {_number(r.to_value)}')
    if descriptor.additional_constraints:
        parts.append(descriptor.additional_constraints)
    return '; '.join(parts)


def _cell(text):
    return text.replace('|', '\\|').replace('\n', ' ')


def table(node_name):
    """The Markdown table of a node's parameters."""
    rows = ['| parameter | default | limits | read-only | description |', '|---|---|---|---|---|']
    for name, (default, descriptor) in declarations(node_name).items():
        read_only = 'yes' if descriptor is not None and descriptor.read_only else 'no'
        text = descriptor.description if descriptor is not None else ''
        rows.append(
            f'| `{name}` | {_cell(_default(default))} | {_cell(_limits(descriptor))} '
            f'| {read_only} | {_cell(text)} |'
        )
    return '\n'.join(rows)


def qos_text(profile):
    """A QoS profile in words: reliability, durability, depth."""
    reliability = profile.reliability.name.lower().replace('_', ' ')
    durability = (
        'transient local (latched)'
        if profile.durability.name == 'TRANSIENT_LOCAL'
        else profile.durability.name.lower().replace('_', ' ')
    )
    return f'{reliability}, {durability}, depth {profile.depth}'


def topics_table():
    """The Markdown table of the contract's topics (``fish_msgs_py.contract.TOPICS``) with
    the QoS profile each is published and subscribed with (``fish_msgs_py.qos``)."""
    from fish_msgs_py import contract, qos

    rows = ['| topic | type | QoS kind | QoS profile |', '|---|---|---|---|']
    for topic, (type_name, kind) in contract.TOPICS.items():
        name = topic if topic.startswith('/') else f'{contract.NAMESPACE}/{topic}'
        rows.append(f'| `{name}` | `{type_name}` | `{kind}` | {qos_text(qos.for_topic(topic))} |')
    return '\n'.join(rows)


def render(markdown):
    """``markdown`` with every parameters marker replaced by its node's table (and the
    topics marker by the contract's topics)."""

    def replace(match):
        name = match.group(1)
        if name not in NODES:
            raise ValueError(
                f'parameters marker names the node {name!r}; the nodes are '
                f'{", ".join(NODES)}: fix the marker'
            )
        return table(name)

    if TOPICS_MARKER in markdown:
        markdown = markdown.replace(TOPICS_MARKER, topics_table())
    return MARKER.sub(replace, markdown)


def on_page_markdown(markdown, page, config, files):
    """MkDocs event: fill in the parameter tables of a page."""
    return render(markdown)
