"""The pilot node: head poses and goals in; gait commands, the pilot's state and path out.

A thin wrapper of :class:`fish_pilot.pilot.Pilot`. The pilot commands the cpg only through
``gait_command``, like any user, at most ``command_rate`` times a second; in ``idle`` it
publishes nothing there. Every setting of :data:`fish_pilot.config.SETTINGS` is a ROS
parameter with its descriptor and range, settable at run time (``ros2 param set``) through
the same validation as at start-up.
"""

import math
import sys

import yaml
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from std_msgs.msg import String

from fish_msgs_py import contract, convert, qos
from fish_msgs_py.diagnostics import OK, REFUSAL_WARN_S, WARN
from fish_msgs_py.params import (
    FishNode,
    declare_read_only,
    declare_robot,
    help_text,
    parameter_lines,
)
from fish_msgs_py.params import float_range as _f
from fish_msgs_py.runner import run_node
from fish_pilot.config import SETTINGS, PilotConfig
from fish_pilot.errors import PilotError
from fish_pilot.pilot import COMMAND_HELP, Mode, Pilot, Status
from fish_pilot.velocity import VelocityMap, check_twist

NODE_NAME = 'pilot'
POSE_SOURCES = ('head_pose', 'odom')

#: Parameters that mirror the robot description: name -> (robot -> value, text, extras).
ROBOT_PARAMETERS = {
    'tank_length_m': (lambda r: r.tank.length_m, 'tank x extent [m]', _f(0.01, 1000)),
    'tank_width_m': (lambda r: r.tank.width_m, 'tank y extent [m]', _f(0.01, 1000)),
}

#: Read-only parameters: name -> (default, description, descriptor extras).
PARAMETERS = {
    'pose_source': (
        'head_pose',
        "where poses come from: 'head_pose' (the tracker, as on the "
        "real fish) or 'odom' (the sim's ground truth)",
        None,
    ),
    'control_rate': (
        10.0,
        'rate of the control step when no pose arrives (timeouts) [Hz]; '
        'a pose is acted on as it arrives',
        _f(1, 200),
    ),
    'state_rate': (
        2.0,
        'rate of pilot/state while nothing changes [Hz]; a change of mode, '
        'status or request is published at once',
        _f(0.1, 50),
    ),
    'diagnostics_period': (1.0, 'period of /diagnostics [s]', _f(0.1, 60)),
    'velocity_map': (
        '',
        'the velocity map of cmd_vel (a file of fish velocity-map); empty: the map shipped '
        "for the prototype's default model",
        None,
    ),
}


def _descriptor(setting):
    unit = f' [{setting.unit}]' if setting.unit and setting.unit != '1' else ''
    if isinstance(setting.default, str) and not setting.choices:
        return ParameterDescriptor(description=setting.description)
    if setting.choices:
        return ParameterDescriptor(
            description=f'{setting.description}',
            additional_constraints='one of ' + ', '.join(setting.choices),
        )
    return ParameterDescriptor(
        description=f'{setting.description}{unit}',
        floating_point_range=_f(setting.low, setting.high)['floating_point_range'],
    )


class PilotNode(FishNode):
    """ROS wrapper of :class:`~fish_pilot.pilot.Pilot`."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, namespace=contract.NAMESPACE, **kwargs)
        self.robot, tank = declare_robot(self, ROBOT_PARAMETERS)
        p = declare_read_only(self, PARAMETERS)
        if p['pose_source'] not in POSE_SOURCES:
            raise PilotError(
                f"pose_source must be 'head_pose' or 'odom', received {p['pose_source']!r}"
            )
        for name, setting in SETTINGS.items():
            self.declare_parameter(name, setting.default, _descriptor(setting))
        config = PilotConfig(**{n: self.get_parameter(n).value for n in SETTINGS})
        self.velocity_map = VelocityMap.load(p['velocity_map'] or None)
        self.pilot = Pilot(
            config,
            tank=(tank['tank_length_m'], tank['tank_width_m']),
            body_length=sum(self.robot.lengths_m),
            velocity_map=self.velocity_map,
            robot_name=self.robot.name,
        )
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.pub_gait = qos.publisher(self, contract.TOPIC_GAIT_COMMAND)
        self.pub_state = qos.publisher(self, contract.TOPIC_PILOT_STATE)
        self.pub_path = qos.publisher(self, contract.TOPIC_PILOT_PATH)
        self.pub_diag = qos.publisher(self, contract.TOPIC_DIAGNOSTICS)
        if p['pose_source'] == 'odom':
            qos.subscription(self, contract.TOPIC_ODOM, self._on_odom)
        else:
            qos.subscription(self, contract.TOPIC_HEAD_POSE, self._on_pose)
            qos.subscription(self, contract.TOPIC_HEAD_TWIST, self._on_head_twist)
        # depth 1: in a storm only the newest command waits; each is taken in microseconds
        qos.subscription(self, contract.TOPIC_CMD_VEL, self._on_cmd_vel)
        qos.subscription(self, contract.TOPIC_CMD_VEL_STAMPED, self._on_cmd_vel_stamped)
        qos.subscription(self, contract.TOPIC_GAIT, self._on_gait)
        qos.subscription(self, contract.TOPIC_PILOT_GOAL, self._on_goal)
        qos.subscription(self, contract.TOPIC_PILOT_WAYPOINTS, self._on_waypoints)
        qos.subscription(self, contract.TOPIC_PILOT_COMMAND, self._on_command)
        self.poses = 0
        self.cmd_vel_received = 0
        self.last_yaw = None
        self.poses_refused = 0
        self.last_refused_pose = ''
        self.last_published = None
        self.last_state_time = -math.inf
        self.state_period = 1.0 / p['state_rate']
        self.create_timer(1.0 / p['control_rate'], self._step)
        self.create_timer(p['diagnostics_period'], self._publish_diagnostics)
        self._step()
        self.get_logger().info(
            f'pilot up: {p["pose_source"]} -> {self.get_namespace()}/'
            f'{contract.TOPIC_GAIT_COMMAND}, tank {self.pilot.tank.length:g} x '
            f'{self.pilot.tank.width:g} m, margin {self.pilot.tank.margin:g} m, idle'
        )

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    # --- parameters -----------------------------------------------------------------------
    def _validate_parameters(self, params):
        changes = {q.name: q.value for q in params if q.name in SETTINGS}
        if changes:
            try:
                self._config_with(changes)
            except (PilotError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _config_with(self, changes):
        config = self.pilot.config.replace(**changes)
        Pilot(
            config,
            tank=self.pilot.tank_size,
            body_length=self.pilot.body_length,
            robot_name=self.pilot.robot_name,
        )  # the margin must fit the tank
        return config

    def _apply_parameters(self, params):
        changes = {q.name: q.value for q in params if q.name in SETTINGS}
        if changes:
            self.pilot.configure(self._config_with(changes))
            self.get_logger().info(
                'pilot settings changed: ' + ', '.join(f'{k}={v}' for k, v in changes.items())
            )

    # --- inputs ---------------------------------------------------------------------------
    def _on_pose(self, msg):
        self._pose(msg.header, msg.pose)

    def _on_odom(self, msg):
        self._pose(msg.header, msg.pose.pose)
        if self.last_yaw is not None:  # the twist is in fish_head (REP 105): into tank
            c, s = math.cos(self.last_yaw), math.sin(self.last_yaw)
            lin = msg.twist.twist.linear
            self.pilot.add_twist(
                convert.time_seconds(msg.header.stamp),
                c * lin.x - s * lin.y,
                s * lin.x + c * lin.y,
                msg.twist.twist.angular.z,
            )

    def _on_head_twist(self, msg):
        if msg.header.frame_id in ('', contract.FRAME_TANK):
            lin = msg.twist.linear
            self.pilot.add_twist(
                convert.time_seconds(msg.header.stamp), lin.x, lin.y, msg.twist.angular.z
            )

    def _on_cmd_vel(self, msg):
        self._cmd_vel(msg, contract.TOPIC_CMD_VEL)

    def _on_cmd_vel_stamped(self, msg):
        if msg.header.frame_id not in ('', contract.FRAME_FISH_HEAD):
            exc = self.pilot.refuse_velocity(
                f'{contract.TOPIC_CMD_VEL_STAMPED} refused: frame {msg.header.frame_id!r}; '
                f"send it in '{contract.FRAME_FISH_HEAD}' (x forward, z up)",
                self._now(),
            )
            self.get_logger().warn(str(exc), throttle_duration_sec=2.0)
            return
        self._cmd_vel(msg.twist, contract.TOPIC_CMD_VEL_STAMPED)

    def _cmd_vel(self, twist, source):
        """A velocity command: taken at once (no step: a storm costs microseconds each),
        acted on by the next step; a refused one leaves the last good one in force."""
        now = self._now()
        self.cmd_vel_received += 1
        lin, ang = twist.linear, twist.angular
        before = self.pilot.mode
        try:
            speed, yaw_rate, ignored = check_twist((lin.x, lin.y, lin.z), (ang.x, ang.y, ang.z))
        except PilotError as exc:
            self.pilot.refuse_velocity(str(exc), now)
            self.get_logger().warn(f'{exc}; the last good one goes on', throttle_duration_sec=2.0)
            return
        new = self.pilot.command_velocity(speed, yaw_rate, now, ignored, source)
        if new:
            self.get_logger().warn(self.pilot.velocity_note)
        if before != Mode.VELOCITY:
            self.get_logger().info(f'pilot: {self.pilot.switch}')
            self._step(force_state=True)

    def _pose(self, header, pose):
        if header.frame_id not in ('', contract.FRAME_TANK):
            self.poses_refused += 1
            self.last_refused_pose = (
                f"pose in frame {header.frame_id!r}, not '{contract.FRAME_TANK}'"
            )
            return
        self.poses += 1
        self.last_yaw = convert.yaw_of(pose.orientation)
        self.pilot.add_pose(
            convert.time_seconds(header.stamp),
            pose.position.x,
            pose.position.y,
            convert.yaw_of(pose.orientation),
        )
        self._step()

    def _on_gait(self, msg):
        try:
            gait = yaml.safe_load(msg.data)
            self.pilot.set_gait_frequency(float(gait['frequency']))
        except (yaml.YAMLError, TypeError, KeyError, ValueError):
            pass  # not the cpg's gait: the filter keeps the frequency it has

    def _on_command(self, msg):
        self._request(lambda now: self.pilot.request(msg.data, now), msg.data)

    def _on_goal(self, msg):
        p = msg.pose.position
        text = f'goto {p.x:g} {p.y:g}'
        if msg.header.frame_id not in ('', contract.FRAME_TANK):
            self._refused(
                text,
                PilotError(
                    f'the goal is in frame {msg.header.frame_id!r}; send it in '
                    f"'{contract.FRAME_TANK}'"
                ),
            )
            return
        self._request(lambda now: self.pilot.goto((p.x, p.y), now, text=text), text)

    def _on_waypoints(self, msg):
        frames = {ps.header.frame_id for ps in msg.poses} | {msg.header.frame_id}
        text = f'path of {len(msg.poses)} point(s)'
        if frames - {'', contract.FRAME_TANK}:
            self._refused(
                text,
                PilotError(
                    f'the path is in frame(s) {sorted(frames - {""})}; send it in '
                    f"'{contract.FRAME_TANK}'"
                ),
            )
            return
        points = [(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses]
        self._request(lambda now: self.pilot.follow(points, now, loop=False, text=text), text)

    def _request(self, call, text):
        try:
            call(self._now())
        except PilotError as exc:
            self.get_logger().error(f'pilot request {text!r} refused, mode unchanged: {exc}')
            self._publish_diagnostics()
        else:
            self.get_logger().info(f'pilot: {text} accepted')
        self._step(force_state=True)

    def _refused(self, text, exc):
        self.pilot._refuse(text, self._now(), exc)
        self.get_logger().error(f'pilot request {text!r} refused, mode unchanged: {exc}')
        self._publish_diagnostics()
        self._step(force_state=True)

    # --- the step and the outputs ---------------------------------------------------------
    def _step(self, force_state=False):
        now = self._now()
        text = self.pilot.step(now)
        if text is not None:
            self.pub_gait.publish(String(data=text))
        state = self.pilot.state(now)
        key = (
            state['mode'],
            state['status'],
            state['request']['count'],
            state['fence'],
            state['turning'],
            state['waypoints_passed'],
            state['pose'],
            state['switch'],
            state['velocity']['clamped'],
            len(state['velocity']['ignored']),
        )
        if (
            force_state
            or key != self.last_published
            or (now - self.last_state_time >= self.state_period)
        ):
            self.pub_state.publish(String(data=yaml.safe_dump(state, sort_keys=False)))
            if key[:3] != (self.last_published or (None,) * 3)[:3] or force_state:
                self._publish_path()
            if self.last_published and key[1] != self.last_published[1]:
                self.get_logger().info(
                    f'pilot {state["mode"]}: {state["status"]}'
                    + (f' ({state["reason"]})' if state['reason'] else '')
                )
            self.last_published = key
            self.last_state_time = now

    def _publish_path(self):
        msg = Path()
        msg.header.frame_id = contract.FRAME_TANK
        msg.header.stamp = self.get_clock().now().to_msg()
        for x, y in self.pilot.path_points():
            ps = PoseStamped()
            ps.header = msg.header
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            ps.pose.orientation.w = 1.0
            msg.poses.append(ps)
        self.pub_path.publish(msg)

    def _publish_diagnostics(self):
        pilot = self.pilot
        state = pilot.state(self._now())
        request = state['request']
        if pilot.status in (Status.LOST_POSE, Status.FAILED):
            level, message = WARN, f'{pilot.status}: {pilot.reason}'
        elif request['result'] == 'refused' and (
            self._now() - pilot.request_info.stamp < REFUSAL_WARN_S
        ):
            level, message = WARN, (f'refused {request["text"]!r}: {request["reason"]}')
        elif self._now() - pilot.velocity_refusal_time < REFUSAL_WARN_S:
            level, message = WARN, pilot.velocity_refusal
        elif pilot.fenced:
            level, message = WARN, pilot.reason
        else:
            level, message = OK, f'{pilot.mode}: {pilot.status}'
        values = {k: v for k, v in state.items() if k not in ('request', 'command', 'velocity')}
        values.update(
            {f'velocity_{k}': v for k, v in state['velocity'].items()},
            cmd_vel_received=self.cmd_vel_received,
            poses=self.poses,
            poses_refused=self.poses_refused,
            last_refused_pose=self.last_refused_pose,
            last_request=request['text'],
            last_request_result=request['result'],
            last_request_reason=request['reason'],
            last_command=pilot.last_command,
        )
        self.publish_status('pilot', 'pilot', level, message, values)


def main(args=None):
    """Entry point of ``fish-pilot`` (takes ``--ros-args`` like any ROS node)."""
    return run_node(PilotNode, 'fish-pilot', _help(), (PilotError,), args)


def _help():
    settings = {
        name: (
            s.default,
            f'{s.description}'
            + (f' [{s.unit}]' if s.unit and s.unit != '1' else '')
            + (f' ({s.low:g}..{s.high:g})' if not s.choices else f' ({" | ".join(s.choices)})'),
            None,
        )
        for name, s in SETTINGS.items()
    }
    intro = [
        'usage: fish-pilot [--ros-args -p NAME:=VALUE ... --params-file FILE -r __ns:=/NS]',
        '',
        "The pilot of the robotic fish: closes the loop on the head pose (the tracker's",
        "/fish/head_pose, or the sim's /fish/odom) and steers through /fish/gait_command.",
        'It starts idle (publishes nothing). Drive it with `fish pilot ...`, or:',
        '  /fish/pilot/goal       geometry_msgs/PoseStamped in tank: go there',
        '  /fish/pilot/waypoints  nav_msgs/Path in tank: follow it',
        f'  /fish/pilot/command    std_msgs/String: {COMMAND_HELP}',
        '  /fish/cmd_vel          geometry_msgs/Twist: swim linear.x m/s, turn angular.z rad/s',
        '  /fish/cmd_vel_stamped  geometry_msgs/TwistStamped in fish_head: the same',
        'It publishes /fish/pilot/state (latched YAML), /fish/pilot/path, /diagnostics.',
        '',
    ]
    lines = help_text(intro, PARAMETERS, width=20, derived=ROBOT_PARAMETERS).split('\n')
    lines += ['', 'control settings (read-write: ros2 param set /fish/pilot NAME VALUE):']
    lines += parameter_lines(settings, width=20)
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())
