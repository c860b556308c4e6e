"""The one description of the robot and its tank, read from a YAML file.

Every node and offline tool of the suite takes its body, joints, head markers and tank from a
:class:`Robot`: the cpg (link lengths for the chain fit), the sim (lengths, masses, the
ellipse semi-axes; the tank for its camera and start pose), the servo driver (the joints it
drives), the tracker (the marker layout, the tank for its default calibration). The
prototype of the paper (section IV-D) is ``fish_msgs_py/data/robots/prototype.yaml`` and
the default; ``--robot FILE`` (offline tools, ``fish up``) or the ``robot`` parameter
(nodes) chooses another. The file::

    name: prototype
    links:            # head first: the rigid head, then one link behind each joint
      - {name: head, length_m: 0.115, mass_kg: 0.2, height_m: 0.045, width_m: 0.04}
      - {name: link_1, length_m: 0.08, mass_kg: 0.16, height_m: 0.045, width_m: 0.04}
      ...
    joints: [joint_1, joint_2, ...]   # optional: one fewer than links, head to tail
    markers: {distance_m: 0.08, radius_m: 0.012}  # on the head's axis, centred on it
    body_markers:     # optional (none without it): markers of a third colour on the body
      radius_m: 0.005
      points: [joint_1, joint_2, joint_3, joint_4, joint_5, tail_tip]
    tank: {length_m: 3.0, width_m: 2.0}

``length_m`` is a link's full length, ``height_m`` the ellipse semi-axis normal to the
swimming plane (the paper's a), ``width_m`` the in-plane semi-axis (b). The body markers
sit on the midline at chain points: ``joint_1`` .. ``joint_n`` (the joints, head to tail)
and ``tail_tip`` (the end of the last link); ``points`` is a run of consecutive chain points
from ``joint_1`` (the tracker chains them from the head, one link length apart). Nothing here
imports rclpy.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from fish_msgs_py.errors import FishMsgsError
from fish_msgs_py.resources import data_dir

ROBOTS_DIR = data_dir('fish_msgs_py', __file__, 'data', 'robots')  # see fish_msgs_py.resources
PROTOTYPE_FILE = ROBOTS_DIR / 'prototype.yaml'
LINK_FIELDS = ('length_m', 'mass_kg', 'height_m', 'width_m')


class RobotError(FishMsgsError):
    """A robot file that cannot describe a fish, or parameters that contradict it."""


@dataclass(frozen=True)
class Link:
    """One rigid link: full length, mass, ellipse semi-axes a (height) and b (width)."""

    name: str
    length_m: float
    mass_kg: float
    height_m: float
    width_m: float


@dataclass(frozen=True)
class Markers:
    """The two head markers on the head's axis, ``distance_m`` apart, centred on the head."""

    distance_m: float = 0.08
    radius_m: float = 0.012


#: The name of the end of the last link among the chain points (after the joints).
TAIL_TIP = 'tail_tip'


@dataclass(frozen=True)
class BodyMarkers:
    """Markers of a third colour on the body's midline, at chain points (names), head first.

    ``points`` holds joint names and :data:`TAIL_TIP`; empty: no body markers.
    """

    radius_m: float = 0.005
    points: tuple = ()

    @property
    def count(self):
        return len(self.points)


@dataclass(frozen=True)
class Tank:
    """The tank's inside extent along x (length) and y (width) of the ``tank`` frame."""

    length_m: float = 3.0
    width_m: float = 2.0

    @property
    def size(self):
        return (self.length_m, self.width_m)

    @property
    def centre(self):
        return (0.5 * self.length_m, 0.5 * self.width_m)


def _per_link(field, doc):
    """A read-only property of :class:`Robot`: the ``field`` of each of its links, head
    first."""
    return property(lambda robot: tuple(getattr(link, field) for link in robot.links), doc=doc)


@dataclass(frozen=True)
class Robot:
    """A fish: links head first, joints head to tail, head markers, and its tank.

    Attributes:
        source: where it was read (a path), for messages.
    """

    name: str
    links: tuple
    joints: tuple
    markers: Markers
    tank: Tank
    source: str = ''
    body_markers: BodyMarkers = BodyMarkers()

    @property
    def n_links(self):
        return len(self.links)

    @property
    def n_joints(self):
        return len(self.joints)

    lengths_m = _per_link(
        'length_m', "Full link lengths, m, head first (the sim's ``lengths_m``)."
    )
    masses_kg = _per_link('mass_kg', 'Link masses, kg, head first.')
    height_m = _per_link('height_m', 'Link height semi-axes, m, head first.')
    width_m = _per_link('width_m', 'Link width semi-axes, m, head first.')

    @property
    def head_length_m(self):
        """The rigid head's full length (the cpg's ``head_length``)."""
        return self.links[0].length_m

    @property
    def driven_link_lengths_m(self):
        """Full lengths of the links behind the head, one per joint (``link_lengths``)."""
        return self.lengths_m[1:]

    @property
    def body_length_m(self):
        return sum(self.lengths_m)

    @property
    def chain_point_names(self):
        """The points of the chain behind the head: every joint, then :data:`TAIL_TIP`."""
        return tuple(self.joints) + (TAIL_TIP,)

    def chain_points(self, x, y, yaw, joint_angles):
        """Tank positions (n_joints + 1, 2) of the joints and the tail tip, head to tail.

        Args:
            x: the head's x in ``tank`` (the origin of ``fish_head``: the centre of the head
                link), m.
            y: the head's y in ``tank``, m.
            yaw: the head's heading in ``tank``, rad.
            joint_angles: n_joints angles, head to tail, rad (the contract's sign: a positive
                angle turns the link behind counter-clockwise, the tail to the fish's right).
        """
        angles = [float(a) for a in joint_angles]
        if len(angles) != self.n_joints:
            raise RobotError(
                f'{self.name} has {self.n_joints} joints, received {len(angles)} joint angles'
            )
        theta = yaw + math.pi  # the head link, pointing backwards
        px = x + 0.5 * self.head_length_m * math.cos(theta)
        py = y + 0.5 * self.head_length_m * math.sin(theta)
        out = [(px, py)]
        for length, alpha in zip(self.driven_link_lengths_m, angles, strict=True):
            theta += alpha
            px, py = px + length * math.cos(theta), py + length * math.sin(theta)
            out.append((px, py))
        return out

    def describe(self):
        return (
            f'{self.name} ({self.n_links} links, {self.n_joints} joints, '
            f'{self.body_length_m:.3f} m; tank {self.tank.length_m:g} x '
            f'{self.tank.width_m:g} m; from {self.source})'
        )

    def check_agrees(self, name, value, expected):
        """Refuse a parameter ``name`` = ``value`` that differs from the file's ``expected``."""
        if _same(value, expected):
            return
        raise RobotError(
            f'{name} = {_show(value)} contradicts the robot file {self.source} '
            f'({name} = {_show(expected)}): remove the parameter, or describe that robot in '
            'a robot file of its own and give it as robot:=FILE (--robot FILE)'
        )


def _same(a, b):
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        a, b = list(a), list(b)
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)


def _show(value):
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(f'{v:g}' if isinstance(v, float) else str(v) for v in value) + ']'
    return f'{value:g}' if isinstance(value, float) else str(value)


def default_joint_names(n):
    """``joint_1`` .. ``joint_n``, head to tail (the contract's names)."""
    return tuple(f'joint_{i}' for i in range(1, n + 1))


def _number(value, where, positive=True):
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or (positive and value <= 0)
    ):
        raise RobotError(
            f'{where} must be a finite number{" > 0" if positive else ""}, received {value!r}'
        )
    return float(value)


def _mapping(value, where, allowed):
    if not isinstance(value, dict):
        raise RobotError(f'{where} must be a mapping, received {type(value).__name__}')
    check_keys(value, allowed, where, RobotError)
    return value


def check_keys(mapping, allowed, where, error, what='key'):
    """Raise ``error`` when ``mapping`` has keys outside ``allowed``, naming ``where``, the
    unknown keys and the known ones (``what``: the word for a key, e.g. ``field``)."""
    unknown = set(mapping) - set(allowed)
    if unknown:
        raise error(
            f'{where} has unknown {what}(s) {sorted(unknown)}; known: {", ".join(allowed)}'
        )


def robot_from_mapping(data, source='robot description'):
    """A :class:`Robot` from a robot file's content; every fault names the key and value."""
    data = _mapping(data, source, ('name', 'links', 'joints', 'markers', 'body_markers', 'tank'))
    links_data = data.get('links')
    if not isinstance(links_data, list) or len(links_data) < 2:
        raise RobotError(
            f'{source}: links must be a list of at least 2 links (the head and '
            f'one behind it), head first; received {links_data!r}'
        )
    links = []
    for i, item in enumerate(links_data):
        where = f'{source}: links[{i}]'
        item = _mapping(item, where, ('name',) + LINK_FIELDS)
        missing = [f for f in LINK_FIELDS if f not in item]
        if missing:
            raise RobotError(f'{where} lacks {", ".join(missing)}')
        name = str(item.get('name', 'head' if i == 0 else f'link_{i}'))
        links.append(Link(name, *(_number(item[f], f'{where}.{f}') for f in LINK_FIELDS)))
    n_joints = len(links) - 1
    joints = data.get('joints')
    if joints is None:
        joints = default_joint_names(n_joints)
    if (
        not isinstance(joints, list | tuple)
        or len(joints) != n_joints
        or not all(isinstance(j, str) and j for j in joints)
    ):
        raise RobotError(
            f'{source}: joints must list {n_joints} names (one per link behind '
            f'the head, head to tail), received {joints!r}'
        )
    if len(set(joints)) != len(joints):
        raise RobotError(f'{source}: joint names must differ, received {list(joints)}')
    names = [link.name for link in links]
    if len(set(names)) != len(names):
        raise RobotError(f'{source}: link names must differ, received {names}')
    m = _mapping(data.get('markers', {}), f'{source}: markers', ('distance_m', 'radius_m'))
    markers = Markers(**{k: _number(v, f'{source}: markers.{k}') for k, v in m.items()})
    if markers.distance_m / 2 + markers.radius_m > links[0].length_m / 2 + 1e-12:
        raise RobotError(
            f'{source}: the markers ({markers.distance_m:g} m apart, radius '
            f'{markers.radius_m:g} m) do not fit on the head ({links[0].length_m:g} m long)'
        )
    t = _mapping(data.get('tank', {}), f'{source}: tank', ('length_m', 'width_m'))
    tank = Tank(**{k: _number(v, f'{source}: tank.{k}') for k, v in t.items()})
    body = _body_markers(data.get('body_markers'), source, links, tuple(joints), markers)
    return Robot(
        str(data.get('name', Path(str(source)).stem)),
        tuple(links),
        tuple(joints),
        markers,
        tank,
        str(source),
        body,
    )


def _body_markers(data, source, links, joints, markers):
    where = f'{source}: body_markers'
    if data is None:
        return BodyMarkers()
    data = _mapping(data, where, ('radius_m', 'points'))
    radius = _number(data.get('radius_m', BodyMarkers.radius_m), f'{where}.radius_m')
    points = data.get('points', [])
    chain = list(joints) + [TAIL_TIP]
    if not isinstance(points, list) or not all(isinstance(p, str) for p in points):
        raise RobotError(
            f'{where}.points must be a list of chain point names ({chain[0]} .. '
            f'{TAIL_TIP}), received {points!r}'
        )
    if points and (len(points) < 2 or points != chain[: len(points)]):
        raise RobotError(
            f'{where}.points must be a run of at least 2 consecutive chain points from '
            f'{chain[0]}, head to tail ({", ".join(chain)}), received {points}: the tracker '
            'chains them from the head one link length apart'
        )
    if points:
        gap = links[0].length_m / 2 - markers.distance_m / 2 - markers.radius_m
        if radius > gap + 1e-12:
            raise RobotError(
                f'{where}.radius_m = {radius:g} m: the marker at {chain[0]} would touch the '
                f'rear head marker ({gap:g} m of the head are free behind it)'
            )
        shortest = min(link.length_m for link in links[1 : len(points)])
        if 2 * radius >= shortest:
            raise RobotError(
                f'{where}.radius_m = {radius:g} m: neighbouring body markers '
                f'would touch (the shortest link is {shortest:g} m)'
            )
    return BodyMarkers(radius, tuple(points))


def shipped_robots():
    """Names of the robot files that come with the suite (``--robot NAME`` takes them)."""
    return sorted(p.stem for p in ROBOTS_DIR.glob('*.yaml'))


def load_robot(path=None):
    """The robot of ``path`` (a YAML file, or the name of a shipped one such as ``eel``),
    or the prototype when ``path`` is None or ''."""
    if path and not Path(path).exists() and (ROBOTS_DIR / f'{path}.yaml').exists():
        path = ROBOTS_DIR / f'{path}.yaml'
    path = Path(path) if path else PROTOTYPE_FILE
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise RobotError(f'robot file {path}: {exc.strerror or exc}') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RobotError(f'robot file {path} is not valid YAML: {exc}') from None
    return robot_from_mapping(data, str(path.resolve()))


#: The prototype of the paper, read from its file once (the one source of its numbers).
PROTOTYPE = load_robot()
