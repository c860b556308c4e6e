"""The sim node: joint targets in; joint states, odometry and the clock out.

It stands in for the water and the robot: the N-link hydrodynamic fish with PD joints,
integrated by :class:`~fish_dynamics_sim.simulator.Simulator`, in a tank whose walls stop it
(``walls``, ``tank_length``, ``tank_width``; the wall contacts are counted on
/diagnostics), its joints driven by servos that may have a speed limit, a torque limit and a
deadband (``servo_*``, off by default). It ramps each joint target in over one sender
interval after its stamp (``target_interpolation: linear``, the default) or holds the last
(``hold``, as a bare servo board would); zero before the first. The timing rules (catching up
late ticks and stalls up to a second, dropping longer ones, never integrating past the newest
target, ramping targets that cannot be on their stamps without a step, stamps) are
:mod:`fish_dynamics_sim.realtime`'s.
"""

import math
import signal
import subprocess
import sys
import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from fish_dynamics_sim import dynamics_numba
from fish_dynamics_sim.camera_node import PARAMETERS as CAMERA_PARAMETERS
from fish_dynamics_sim.camera_node import camera_from_parameters
from fish_dynamics_sim.model import (
    Body,
    FishModel,
    Fluid,
    JointControl,
    ModelError,
    Servos,
    Walls,
)
from fish_dynamics_sim.realtime import Pacer, TargetRamp, chunks
from fish_dynamics_sim.simulator import DEFAULT_DT, DEFAULT_POSE, SimulationError, Simulator
from fish_msgs_py import contract, convert, qos
from fish_msgs_py.diagnostics import ERROR, OK, REFUSAL_WARN_S, WARN, Refusals
from fish_msgs_py.errors import FishMsgsError
from fish_msgs_py.params import FishNode, declare_read_only, declare_robot, help_text
from fish_msgs_py.params import float_range as _range
from fish_msgs_py.robot import PROTOTYPE
from fish_msgs_py.runner import run_node

NODE_NAME = 'sim'
#: Joint targets older than this (wall s) are reported as stale on /diagnostics.
STALE_TARGETS_S = 1.0
#: Restarts of a camera process that died, before the sim reports it lost for good.
CAMERA_RESTARTS = 5


#: Parameters that mirror the robot description: name -> (robot -> value, text, extras).
ROBOT_PARAMETERS = {
    'lengths_m': (lambda r: r.lengths_m, 'full link lengths, head first [m]', None),
    'masses_kg': (lambda r: r.masses_kg, 'link masses, head first [kg]', None),
    'height_m': (
        lambda r: r.height_m,
        'ellipse semi-axis a normal to the swimming plane, per link [m]',
        None,
    ),
    'width_m': (
        lambda r: r.width_m,
        'ellipse semi-axis b in the swimming plane, per link [m]',
        None,
    ),
}

#: name -> (default, description, range or None); all read-only: set them at start-up.
PARAMETERS = {
    'C_f': (0.03, 'tangential drag coefficient (eqs. 35, 41)', _range(0, 100)),
    'C_D': (0.2, 'normal drag coefficient (eq. 41)', _range(0, 100)),
    'C_M': (1.0, 'added inertia coefficient of the fluid torque (eq. 35)', _range(0, 100)),
    'C_A': (0.0, 'normal added-mass coefficient (eq. 40)', _range(0, 100)),
    'rho': (1000.0, 'water density [kg/m^3]', _range(0, 1e5)),
    'current_x': (
        0.0,
        'constant current along tank x [m/s] (settable at run time)',
        _range(-10, 10),
    ),
    'current_y': (
        0.0,
        'constant current along tank y [m/s] (settable at run time)',
        _range(-10, 10),
    ),
    'K_p': (100.0, 'PD stiffness of every joint (eq. 47) [N m/rad]', _range(0, 1e6)),
    'K_d': (0.1, 'PD damping of every joint (eq. 47) [N m s/rad]', _range(0, 1e4)),
    'dt': (DEFAULT_DT, 'integration step [s]', _range(1e-5, 0.01)),
    'real_time_factor': (
        1.0,
        'simulated seconds per wall second; /clock is published when it is not 1',
        _range(0.01, 1000),
    ),
    'publish_clock': (False, 'publish /clock even at real time', None),
    'publish_rate': (
        50.0,
        'rate of joint_states and odom in simulated time [Hz]',
        _range(1, 1000),
    ),
    'initial_x': (
        DEFAULT_POSE[0],
        "initial x of fish_head in tank [m] (default: the robot's tank centre)",
        _range(-100, 100),
    ),
    'initial_y': (
        DEFAULT_POSE[1],
        "initial y of fish_head in tank [m] (default: the robot's tank centre)",
        _range(-100, 100),
    ),
    'initial_yaw': (
        DEFAULT_POSE[2],
        'initial heading of fish_head in tank [rad] (+x)',
        _range(-10, 10),
    ),
    'walls': (
        True,
        "the tank's walls stop every link (a contact force with friction along "
        'the wall, see the docs); false: open water, the model without walls',
        None,
    ),
    'tank_length': (
        PROTOTYPE.tank.length_m,
        "the walls' extent along tank x, from the origin [m] (default: the robot's tank)",
        _range(0.1, 100),
    ),
    'tank_width': (
        PROTOTYPE.tank.width_m,
        "the walls' extent along tank y, from the origin [m] (default: the robot's tank)",
        _range(0.1, 100),
    ),
    'servo_max_speed_rad_s': (
        0.0,
        "every joint servo's speed limit: its commanded position follows the target at "
        'most this fast, so a fast beat loses amplitude [rad/s] (0: off; a hobby servo '
        'at 0.1 s per 60 degrees: 10.5)',
        _range(0, 1e4),
    ),
    'servo_max_torque_N_m': (
        0.0,
        "every joint servo's torque limit: the PD torque is clipped to it [N m] (0: off)",
        _range(0, 1e4),
    ),
    'servo_deadband_rad': (
        0.0,
        "every joint servo's deadband: a position error inside it gives no torque [rad] (0: off)",
        _range(0, 0.5),
    ),
    'backend': ('auto', 'integrator backend: auto, numba or numpy', None),
    'target_interpolation': (
        'linear',
        'how targets move between messages: linear (ramp from the last target to '
        'the new one over one message interval: the continuous model, one '
        'interval late) or hold (steps, as a bare servo board; at 50 Hz the '
        'jerky tail adds about 30 % to the cruising speed)',
        None,
    ),
    'camera_rate': (
        0.0,
        'virtual overhead camera frames per simulated second on '
        '/camera/image_raw; 0: no camera [Hz]',
        _range(0, 240),
    ),
    # the rest of the camera: the camera process's own parameters, passed on to it
    **{name: spec for name, spec in CAMERA_PARAMETERS.items() if name != 'camera_rate'},
}


#: The parameters of the current, settable at run time.
CURRENT = ('current_x', 'current_y')


class SimNode(FishNode):
    """ROS wrapper of the simulator: each joint target ramps in over one sender interval
    after its stamp (``target_interpolation: linear``, the default), or the last one is held
    (``hold``); see the module doc."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, namespace=contract.NAMESPACE, **kwargs)
        self.robot, _ = declare_robot(self, ROBOT_PARAMETERS)
        tank = self.robot.tank
        defaults = {
            'initial_x': tank.centre[0],
            'initial_y': tank.centre[1],
            'tank_length': tank.length_m,
            'tank_width': tank.width_m,
        }
        p = declare_read_only(
            self,
            {
                name: (defaults.get(name, default), text, extras)
                for name, (default, text, extras) in PARAMETERS.items()
            },
            writable=CURRENT,
        )
        model = FishModel(
            Body.from_robot(self.robot),
            Fluid(
                p['C_f'], p['C_D'], p['C_M'], p['C_A'], p['rho'], (p['current_x'], p['current_y'])
            ),
            JointControl(p['K_p'], p['K_d']),
            Walls(p['walls'], p['tank_length'], p['tank_width']),
            servos_from_parameters(p),
        )
        self.walls = model.walls
        self.servos = model.servos
        self.pose = (p['initial_x'], p['initial_y'], p['initial_yaw'])
        self.sim = Simulator(model, dt=p['dt'], backend=p['backend'], poses=self.pose)
        self._warm_up()
        self.add_post_set_parameters_callback(self._on_current)
        self.camera_process = None
        if p['camera_rate'] > 0:
            camera_from_parameters(p, self.robot, build=False)  # a bad one stops us here
            self._camera_args = _camera_arguments(
                p, self.get_namespace(), self.get_parameter('robot').value
            )
        self.joint_names = list(self.robot.joints)
        self.targets = np.zeros(model.n_joints)
        if p['target_interpolation'] not in ('linear', 'hold'):
            raise SimulationError(
                f"target_interpolation must be 'linear' or 'hold', received "
                f'{p["target_interpolation"]!r}'
            )
        self.interpolate = p['target_interpolation'] == 'linear'
        self.ramp = TargetRamp(model.n_joints)
        self.rtf = p['real_time_factor']
        self.use_clock = p['publish_clock'] or self.rtf != 1.0
        self.sim_period = 1.0 / p['publish_rate']
        wall_period = max(self.sim_period / self.rtf, 0.001)
        self.sim_per_tick = wall_period * self.rtf
        self.sim_time = 0.0
        self._targets_received = 0
        self.refusals = Refusals()
        self._last_target_wall = None
        self._wall_start = time.monotonic()
        self.pacer = Pacer(
            self._wall_start,
            self.get_clock().now().nanoseconds,
            self.sim.time,
            self.rtf,
            self.sim_per_tick,
            sim_clock=self.use_clock,
        )
        self._error = ''
        self.estop = False
        self._ignored_in_estop = 0
        self._wall_contacts = 0
        self._speed_limited_steps = 0

        self.pub_states = qos.publisher(self, contract.TOPIC_JOINT_STATES)
        self.pub_odom = qos.publisher(self, contract.TOPIC_ODOM)
        self.pub_diag = qos.publisher(self, contract.TOPIC_DIAGNOSTICS)
        self.pub_clock = qos.publisher(self, contract.TOPIC_CLOCK) if self.use_clock else None
        self.create_subscription(
            JointState,
            contract.TOPIC_JOINT_TARGETS,
            self._on_targets,
            qos.for_topic(contract.TOPIC_JOINT_TARGETS),
        )
        self.create_subscription(
            Bool, contract.TOPIC_ESTOP, self._on_estop, qos.for_topic(contract.TOPIC_ESTOP)
        )
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_timer(wall_period, self._tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self._publish_state()
        if p['camera_rate'] > 0:
            self.camera_process = _start_camera(self._camera_args)
        self.get_logger().info(
            f'sim up: {model.n} links, dt {self.sim.dt * 1e3:g} ms ({self.sim.backend}), '
            f'real_time_factor {self.rtf:g}, fish_head at {self.pose}, '
            + (
                f'walls of a {self.walls.tank_length_m:g} x {self.walls.tank_width_m:g} m tank'
                if self.walls.walls
                else 'no walls'
            )
            + f'; servos: {self.servos.describe()}'
            + (
                f'; virtual camera at {p["camera_rate"]:g} Hz in process {self.camera_process.pid}'
                if self.camera_process
                else ''
            )
        )

    def destroy_node(self):
        proc, self.camera_process = self.camera_process, None
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
        return super().destroy_node()

    def _on_estop(self, msg):
        if msg.data and not self.estop:
            # as the servo driver does: every joint to neutral at once, targets ignored
            self.targets = np.zeros_like(self.targets)
            self.ramp.reset(self.sim.time, self.targets)
            self.get_logger().warn('e-stop engaged: joints held at 0; targets ignored')
        elif not msg.data and self.estop:
            self.get_logger().info('e-stop released: waiting for new joint targets')
        self.estop = bool(msg.data)

    def _on_targets(self, msg):
        if self.estop:
            self._ignored_in_estop += 1
            return
        try:
            positions, _, _ = convert.joint_state_arrays(msg, self.joint_names)
        except FishMsgsError as exc:
            self.refusals.note(exc)
            self.get_logger().warn(
                f'joint targets refused, holding the last: {exc}', throttle_duration_sec=2.0
            )
            return
        sent = self.pacer.sent_time(
            convert.time_seconds(msg.header.stamp), self.sim.time, time.monotonic()
        )
        self.ramp.add(self.sim.time if sent is None else sent, positions, now=self.sim.time)
        self.targets = positions
        self._targets_received += 1
        self._last_target_wall = time.monotonic()

    def _target_table(self):
        """(times, table) for the simulator: the polyline of the latest targets (held at
        its end), or the last target (hold)."""
        if not self.interpolate:
            return np.array([self.sim.time]), self.targets[None, :]
        return self.ramp.series()

    def _warm_up(self):
        """Compile (a first start) or load the simulator's numba kernel before any topic is
        offered, saying so when it compiles (fish up waits for it while it sees that)."""
        if not self.sim.needs_compile():
            self.sim.warm_up()
            return
        kernel = self.sim.kernel_to_run
        self.get_logger().info(dynamics_numba.compiling_notice(kernel))
        start = time.monotonic()
        self.sim.warm_up()
        self.get_logger().info(
            f'{dynamics_numba.COMPILED_NOTICE} ({kernel} loop) in '
            f'{time.monotonic() - start:.0f} s, into the cache'
        )

    def _on_current(self, params):
        """A new current (``ros2 param set /fish/sim current_y 0.02``) acts from the next
        step on; the descriptor's range has checked it."""
        for param in params:
            if param.name in CURRENT:
                self.sim.P['current'][:, CURRENT.index(param.name)] = float(param.value)
                self.get_logger().info(f'{param.name} now {param.value:g} m/s')

    def _on_reset(self, request, response):
        t = self.sim.time
        self.sim.reset(self.pose)
        self.sim.time = t
        self.targets = np.zeros_like(self.targets)
        self.ramp.reset(t, self.targets)
        self._error = ''
        response.success = True
        response.message = f'fish reset to {self.pose} at sim time {self.sim_time:.3f} s'
        self.get_logger().info(response.message)
        return response

    def _tick(self):
        if self._error:
            return
        # follow the clock, not the timer's count: a late tick catches up, publishing every
        # period it caught up on
        now = time.monotonic()
        due = self.pacer.due(
            now,
            self.sim.time,
            ramp=self.ramp if self.interpolate else None,
            arrived=self._last_target_wall,
        )
        steps = int((due - self.sim.time) / self.sim.dt + 1e-9)
        if steps < 1:
            return
        times, table = self._target_table()
        for n in chunks(steps, round(self.sim_per_tick / self.sim.dt)):
            duration = n * self.sim.dt
            try:
                self.traj = self.sim.run(times, table, duration, record_dt=duration)
            except SimulationError as exc:
                self._error = str(exc)
                self.get_logger().error(f'simulation stopped: {exc} Call ~/reset to go on.')
                self._publish_diagnostics()
                return
            self.sim_time = self.sim.time
            self._wall_contacts += int(self.traj.wall_contacts[0])
            self._speed_limited_steps += int(self.traj.speed_limited_steps[0].sum())
            self._publish_state()

    def _stamp(self):
        """The time of the state published now: sim time on /clock, else the ROS time the
        state belongs to (the epoch plus its sim time: behind now by any lag)."""
        return Time(nanoseconds=self.pacer.stamp_ns(self.sim.time)).to_msg()

    def _publish_state(self):
        traj = getattr(self, 'traj', None)
        if traj is None:
            traj = self.sim.run(np.array([self.sim.time]), self.targets[None, :], 0.0)
            self.traj = traj
        stamp = self._stamp()
        if self.pub_clock is not None:
            self.pub_clock.publish(Clock(clock=stamp))
        i = -1
        msg = convert.joint_state(
            traj.joint_angles()[0, i],
            self.joint_names,
            velocities=traj.joint_rates()[0, i],
            efforts=traj.joint_torques()[0, i],
            stamp=stamp,
        )
        self.pub_states.publish(msg)
        x, y, yaw = traj.head_pose()[0, i]
        vx, vy = traj.head_velocity()[0, i]
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = contract.FRAME_TANK
        odom.child_frame_id = contract.FRAME_FISH_HEAD
        odom.pose.pose.position.x, odom.pose.pose.position.y = float(x), float(y)
        odom.pose.pose.orientation = convert.quaternion(float(yaw))
        # twist in the child frame (REP 105): forward and leftward speed of the head
        odom.twist.twist.linear.x = float(vx * math.cos(yaw) + vy * math.sin(yaw))
        odom.twist.twist.linear.y = float(-vx * math.sin(yaw) + vy * math.cos(yaw))
        odom.twist.twist.angular.z = float(traj.yaw_rate()[0, i])
        self.pub_odom.publish(odom)  # the camera process draws its frames from it

    def _watch_camera(self):
        """Restart a camera process that died (at most CAMERA_RESTARTS times); returns an
        error text once it is given up."""
        proc = self.camera_process
        if proc is None or proc.poll() is None:
            return getattr(self, '_camera_error', '')
        restarts = getattr(self, '_camera_restarts', 0)
        if restarts >= CAMERA_RESTARTS:
            self._camera_error = (
                f'the virtual camera process exited with {proc.returncode} '
                f'and was restarted {restarts} times: no camera frames'
            )
            return self._camera_error
        self._camera_restarts = restarts + 1
        self.get_logger().error(
            f'the virtual camera process exited with {proc.returncode}: '
            f'restarting it ({self._camera_restarts} of {CAMERA_RESTARTS})'
        )
        self.camera_process = _start_camera(self._camera_args)
        return ''

    def _publish_diagnostics(self):
        wall = time.monotonic() - self._wall_start
        age = (time.monotonic() - self._last_target_wall) if self._last_target_wall else None
        stale = age is not None and age > STALE_TARGETS_S
        camera_error = self._watch_camera()
        refusal = self.refusals.recent()
        level = (
            ERROR
            if (self._error or camera_error)
            else (WARN if (refusal or stale or self.estop) else OK)
        )
        if self._error or camera_error:
            message = self._error or camera_error
        elif self.estop:
            message = 'e-stop engaged: joints held at 0'
        elif stale or refusal:  # both, when both: the refused targets are not targets
            message = '; '.join(
                (
                    [
                        f'no joint targets for {age:.1f} s: holding the last (is the cpg or your '
                        'controller running?)'
                    ]
                    if stale
                    else []
                )
                + (
                    [f'joint targets refused (shown for {REFUSAL_WARN_S:g} s): {refusal}']
                    if refusal
                    else []
                )
            )
        else:
            message = 'simulating'
        values = {
            'sim_time_s': f'{self.sim_time:.3f}',
            'real_time_factor_achieved': f'{self.sim_time / wall:.3f}' if wall > 0 else '0',
            'sim_time_dropped_s': f'{self.pacer.dropped:.3f}',
            'worst_lag_s': f'{self.pacer.worst_lag:.3f}',
            'targets_received': self._targets_received,
            'targets_refused': self.refusals.count,
            'last_refusal': self.refusals.last,
            'last_target_age_s': 'never' if age is None else f'{age:.3f}',
            'backend': self.sim.backend,
            'estop': self.estop,
            'camera': (
                'off'
                if self.camera_process is None
                else f'process {self.camera_process.pid}, '
                + (
                    'running'
                    if self.camera_process.poll() is None
                    else f'exited with {self.camera_process.returncode}'
                )
            ),
            'targets_ignored_in_estop': self._ignored_in_estop,
            'walls': (
                f'{self.walls.tank_length_m:g} x {self.walls.tank_width_m:g} m'
                if self.walls.walls
                else 'off'
            ),
            'wall_contacts': self._wall_contacts,
            'links_touching_wall': int(self.sim.links_touching[0]),
            'wall_clearance_m': (
                f'{float(self.traj.wall_clearance()[0, -1].min()):.4f}'
                if self.walls.walls
                else 'no walls'
            ),
            'servos': self.servos.describe(),
            'servo_speed_limited_steps': self._speed_limited_steps,
        }
        self.pub_diag.publish(
            self.diagnostic_array(
                f'{self.get_fully_qualified_name()}: dynamics',
                'sim',
                level,
                message,
                values,
                self._stamp(),
            )
        )


def servos_from_parameters(p):
    """The :class:`Servos` of the node's ``servo_*`` parameters (the same for every joint)."""
    return Servos(p['servo_max_speed_rad_s'], p['servo_max_torque_N_m'], p['servo_deadband_rad'])


def _camera_arguments(p, namespace, robot):
    """The camera process's command line: the sim's camera parameters and robot."""
    args = ['--ros-args', '-r', f'__ns:={namespace}']
    for name in CAMERA_PARAMETERS:
        value = p[name]
        if isinstance(value, (list, tuple)):
            value = '[' + ', '.join(repr(float(v)) for v in value) + ']'
        elif isinstance(value, str):
            value = repr(value) if value == '' else value
        args += ['-p', f'{name}:={value}']
    if robot:
        args += ['-p', f'robot:={robot}']
    return args


def _start_camera(args):
    """Start the camera process; it ends with the sim, even a killed one (PDEATHSIG)."""
    import ctypes
    import os

    prctl = ctypes.CDLL('libc.so.6', use_errno=True).prctl  # loaded here, not after fork
    parent = os.getpid()

    def die_with_parent():  # runs in the child between fork and exec: no imports, no dlopen
        prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # the sim died before the line above
            os._exit(1)

    env = dict(os.environ, FISH_DDS_LARGE_DATA='1')
    return subprocess.Popen(
        [sys.executable, '-m', 'fish_dynamics_sim.camera_node', *args],
        env=env,
        preexec_fn=die_with_parent,
    )


def _help():
    return help_text(
        [
            'usage: fish-sim [--ros-args -p NAME:=VALUE ... --params-file FILE]',
            '',
            'The dynamics-sim node: subscribes /fish/joint_targets; publishes',
            '/fish/joint_states, /fish/odom (tank -> fish_head), /clock when',
            'real_time_factor != 1, /diagnostics, and with camera_rate > 0 the virtual',
            'overhead camera on /camera/image_raw; obeys /fish/estop (the joints held at 0,',
            "targets ignored); service /fish/sim/reset. The tank's walls stop the fish",
            '(walls:=false for open water); /diagnostics counts its wall contacts. The',
            "joints' servos may have a speed limit, a torque limit and a deadband (servo_*,",
            'off by default).',
        ],
        PARAMETERS,
        derived=ROBOT_PARAMETERS,
    )


def main(args=None):
    """Entry point of ``fish-sim`` (takes ``--ros-args`` like any ROS node)."""
    return run_node(SimNode, 'fish-sim', _help(), (ModelError, SimulationError), args)


if __name__ == '__main__':
    sys.exit(main())
