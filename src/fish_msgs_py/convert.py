"""Converters between the suite's domain objects and common_interfaces messages.

Messages can be built and read without ``rclpy.init()``; this module imports only message
packages. Every function takes an optional ``stamp`` (seconds as float, or a
``builtin_interfaces/Time``) so tests can feed it without a clock.
"""

import math

import numpy as np
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Point32, PolygonStamped, Quaternion
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64MultiArray, MultiArrayDimension, String
from visualization_msgs.msg import Marker

from fish_msgs_py import contract
from fish_msgs_py.errors import FishMsgsError
from fish_msgs_py.gait import Gait, GaitCommand
from fish_msgs_py.units import header_seconds, time_seconds, yaw_of, yaw_quaternion  # noqa: F401

#: The layout labels of ``cpg_state`` (b, m, phi, tail displacement).
CPG_STATE_LABELS = ('b', 'm', 'phi', 'h_tail')


def time_msg(stamp=None):
    """A ``builtin_interfaces/Time`` from seconds (float), a Time, or ``None`` (zero)."""
    if stamp is None:
        return Time()
    if isinstance(stamp, Time):
        return stamp
    if hasattr(stamp, 'to_msg'):  # rclpy.time.Time
        return stamp.to_msg()
    seconds = float(stamp)
    if not math.isfinite(seconds) or seconds < 0:
        raise FishMsgsError(f'a stamp must be finite seconds >= 0, received {stamp!r}')
    sec = int(seconds)
    nanosec = int(round((seconds - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=sec, nanosec=nanosec)


def quaternion(yaw):
    """A ``geometry_msgs/Quaternion`` of a rotation by ``yaw`` rad about z."""
    x, y, z, w = yaw_quaternion(yaw)
    return Quaternion(x=x, y=y, z=z, w=w)


def odometry(pose, velocity, yaw_rate, stamp=None):
    """A ``nav_msgs/Odometry`` of the head in the tank (frame ``tank``, child ``fish_head``).

    Args:
        pose: (x, y, yaw) of fish_head in the tank [m, m, rad].
        velocity: (vx, vy) of fish_head in the tank frame [m/s].
        yaw_rate: [rad/s], CCW positive.

    The twist is in the child frame (REP 105): the head's forward and leftward speed.
    """
    x, y, yaw = (float(v) for v in pose)
    vx, vy = (float(v) for v in velocity)
    msg = Odometry()
    msg.header.stamp = time_msg(stamp)
    msg.header.frame_id = contract.FRAME_TANK
    msg.child_frame_id = contract.FRAME_FISH_HEAD
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation = quaternion(yaw)
    msg.twist.twist.linear.x = vx * math.cos(yaw) + vy * math.sin(yaw)
    msg.twist.twist.linear.y = -vx * math.sin(yaw) + vy * math.cos(yaw)
    msg.twist.twist.angular.z = float(yaw_rate)
    return msg


# --- gait ---------------------------------------------------------------------------------


def gait_to_string(gait, motion_class=None):
    """``std_msgs/String`` holding the resolved gait as YAML (plus its motion class)."""
    extra = {'motion_class': motion_class} if motion_class is not None else {}
    return String(data=gait.to_yaml(**extra))


def string_to_gait(msg):
    """The :class:`Gait` of a ``gait`` message (its ``motion_class`` key is ignored)."""
    data = yaml.safe_load(msg.data)
    if not isinstance(data, dict):
        raise FishMsgsError(f'a gait message holds a YAML mapping, received {msg.data[:40]!r}')
    data.pop('motion_class', None)
    return Gait.from_dict(data)


def gait_command_to_string(command):
    """``std_msgs/String`` for ``gait_command`` from a :class:`GaitCommand` or text."""
    if isinstance(command, GaitCommand):
        return String(data=command.to_yaml())
    return String(data=str(command))


def string_to_gait_command(msg):
    """Parse a ``gait_command`` message (raises ``GaitCommandError``)."""
    return GaitCommand.parse(msg.data)


# --- joints -------------------------------------------------------------------------------


def joint_state(positions, names=None, velocities=None, efforts=None, stamp=None, frame_id=''):
    """``sensor_msgs/JointState``; ``names`` default to ``joint_1`` .. ``joint_n``."""
    positions = [float(p) for p in positions]
    names = list(names) if names is not None else contract.joint_names(len(positions))
    if len(names) != len(positions):
        raise FishMsgsError(f'{len(names)} joint names for {len(positions)} positions')
    msg = JointState(name=names, position=positions)
    msg.header.stamp = time_msg(stamp)
    msg.header.frame_id = frame_id
    for attr, values in (('velocity', velocities), ('effort', efforts)):
        if values is not None:
            values = [float(v) for v in values]
            if len(values) != len(names):
                raise FishMsgsError(f'{len(values)} joint {attr} values for {len(names)} names')
            setattr(msg, attr, values)
    return msg


def joint_state_arrays(msg, names=None):
    """Positions, velocities and efforts of a JointState as arrays in the order ``names``.

    Missing velocity or effort fields come back as ``None``. Raises :class:`FishMsgsError`
    when a requested joint is absent, names repeat, or a field has the wrong length, or a
    value is not finite.
    """
    got = list(msg.name)
    if len(set(got)) != len(got):
        raise FishMsgsError(f'JointState names repeat: {got}')
    names = list(names) if names is not None else got
    missing = [n for n in names if n not in got]
    if missing:
        raise FishMsgsError(f'JointState lacks joint(s) {missing}; it has {got}')
    index = [got.index(n) for n in names]
    out = []
    for attr in ('position', 'velocity', 'effort'):
        values = np.asarray(getattr(msg, attr), dtype=float)
        if values.size == 0 and attr != 'position':
            out.append(None)
            continue
        if values.size != len(got):
            raise FishMsgsError(f'JointState has {values.size} {attr} values for {len(got)} names')
        values = values[index]
        if not np.all(np.isfinite(values)):
            raise FishMsgsError(f'JointState {attr} holds a non-finite value: {values}')
        out.append(values)
    return tuple(out)


# --- body curve ---------------------------------------------------------------------------


def polygon_stamped(points, frame_id=contract.FRAME_FISH_HEAD, stamp=None):
    """``geometry_msgs/PolygonStamped`` from an (N, 2) array of x, y in metres."""
    points = _as_xy(points)
    msg = PolygonStamped()
    msg.header.stamp = time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in points]
    return msg


def polygon_points(msg):
    """(N, 2) array of a PolygonStamped's x, y (float32 precision on the wire)."""
    return np.array([[p.x, p.y] for p in msg.polygon.points], dtype=float).reshape(-1, 2)


def line_strip_marker(
    points,
    frame_id=contract.FRAME_FISH_HEAD,
    stamp=None,
    ns='body_curve',
    marker_id=0,
    width_m=0.005,
    rgba=(0.1, 0.5, 0.9, 1.0),
):
    """``visualization_msgs/Marker`` LINE_STRIP through an (N, 2) array of points, m."""
    points = _as_xy(points)
    msg = Marker()
    msg.header.stamp = time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.ns = ns
    msg.id = int(marker_id)
    msg.type = Marker.LINE_STRIP
    msg.action = Marker.ADD
    msg.pose.orientation.w = 1.0
    msg.scale.x = float(width_m)
    msg.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    msg.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in points]
    return msg


def marker_points(msg):
    """(N, 2) array of a Marker's points' x, y."""
    return np.array([[p.x, p.y] for p in msg.points], dtype=float).reshape(-1, 2)


def _as_xy(points):
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2:
        raise FishMsgsError(f'points must be an (N, 2) array of x, y; got shape {points.shape}')
    if not np.all(np.isfinite(points)):
        raise FishMsgsError('points hold a non-finite coordinate')
    return points


# --- labelled arrays ----------------------------------------------------------------------


def labelled_array(values, labels):
    """``std_msgs/Float64MultiArray`` whose one dimension's label lists the value names.

    The label is the names joined by commas (``'b,m,phi,h_tail'``), so ``ros2 topic echo``
    and PlotJuggler show what each value is.
    """
    values = [float(v) for v in values]
    labels = [str(label) for label in labels]
    if len(values) != len(labels):
        raise FishMsgsError(f'{len(labels)} labels for {len(values)} values')
    if any(',' in label for label in labels):
        raise FishMsgsError(f'labels must not contain commas: {labels}')
    msg = Float64MultiArray(data=values)
    msg.layout.dim = [
        MultiArrayDimension(label=','.join(labels), size=len(values), stride=len(values))
    ]
    return msg


def labelled_array_dict(msg):
    """Dict label -> value of a labelled ``Float64MultiArray``."""
    if len(msg.layout.dim) != 1:
        raise FishMsgsError(
            f'a labelled array has one layout dimension, this one has {len(msg.layout.dim)}'
        )
    labels = msg.layout.dim[0].label.split(',')
    if len(labels) != len(msg.data) or msg.layout.dim[0].size != len(msg.data):
        raise FishMsgsError(
            f'labelled array has {len(labels)} labels, size {msg.layout.dim[0].size} and '
            f'{len(msg.data)} values'
        )
    return dict(zip(labels, (float(v) for v in msg.data), strict=True))
