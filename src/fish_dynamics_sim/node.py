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

import sys
import time

from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from fish_dynamics_sim.errors import OfflineError
from fish_dynamics_sim.model import MODEL_PARAMETERS, ModelError, build_model
from fish_dynamics_sim.realtime import JointTargets, Pacer, chunks
from fish_dynamics_sim.sim_parameters import CURRENT, PARAMETERS, ROBOT_PARAMETERS, table_for
from fish_dynamics_sim.simulator import SimulationError, Simulator
from fish_msgs_py import contract, convert, qos
from fish_msgs_py.diagnostics import ERROR, OK, REFUSAL_WARN_S, WARN, Refusals
from fish_msgs_py.errors import FishMsgsError
from fish_msgs_py.params import FishNode, declare_read_only, declare_robot, help_text
from fish_msgs_py.runner import run_node

NODE_NAME = 'sim'
#: Joint targets older than this (wall s) are reported as stale on /diagnostics.
STALE_TARGETS_S = 1.0
__all__ = ['PARAMETERS', 'ROBOT_PARAMETERS', 'SimNode', 'main']


class SimNode(FishNode):
    """ROS wrapper of the simulator: each joint target ramps in over one sender interval
    after its stamp (``target_interpolation: linear``, the default), or the last one is held
    (``hold``); see the module doc."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, namespace=contract.NAMESPACE, **kwargs)
        self.robot, _ = declare_robot(self, ROBOT_PARAMETERS)
        p = declare_read_only(self, table_for(self.robot), writable=CURRENT)
        model = build_model({k: p[k] for k in MODEL_PARAMETERS}, self.robot)
        self.walls = model.walls
        self.servos = model.servos
        self.pose = (p['initial_x'], p['initial_y'], p['initial_yaw'])
        self.sim = Simulator(model, dt=p['dt'], backend=p['backend'], poses=self.pose)
        # compiled (a first start) or loaded before any topic is offered; fish up waits
        self.sim.warm_up(say=self.get_logger().info)
        self.add_post_set_parameters_callback(self._on_current)
        self.joint_names = list(self.robot.joints)
        self.input = JointTargets(model.n_joints, p['target_interpolation'], STALE_TARGETS_S)
        self.rtf = p['real_time_factor']
        self.use_clock = p['publish_clock'] or self.rtf != 1.0
        self.sim_period = 1.0 / p['publish_rate']
        wall_period = max(self.sim_period / self.rtf, 0.001)
        self.sim_per_tick = wall_period * self.rtf
        self.sim_time = 0.0
        self.refusals = Refusals()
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
        self._wall_contacts = 0
        self._speed_limited_steps = 0

        self.pub_states = qos.publisher(self, contract.TOPIC_JOINT_STATES)
        self.pub_odom = qos.publisher(self, contract.TOPIC_ODOM)
        self.pub_diag = qos.publisher(self, contract.TOPIC_DIAGNOSTICS)
        self.pub_clock = qos.publisher(self, contract.TOPIC_CLOCK) if self.use_clock else None
        qos.subscription(self, contract.TOPIC_JOINT_TARGETS, self._on_targets)
        qos.subscription(self, contract.TOPIC_ESTOP, self._on_estop)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_timer(wall_period, self._tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self.traj = self.sim.run(*self.input.table(self.sim.time), 0.0)
        self._publish_state()
        self.get_logger().info(
            f'sim up: {model.n} links, dt {self.sim.dt * 1e3:g} ms ({self.sim.backend}), '
            f'real_time_factor {self.rtf:g}, fish_head at {self.pose}, '
            + f'walls {self.walls.describe()}; servos: {self.servos.describe()}'
        )

    def _on_estop(self, msg):
        said = self.input.set_estop(msg.data, self.sim.time)
        if said and msg.data:
            self.get_logger().warn(said)
        elif said:  # one severity per call site: rclpy's logger refuses a change
            self.get_logger().info(said)

    def _on_targets(self, msg):
        if not self.input.taking():
            return
        try:
            positions, _, _ = convert.joint_state_arrays(msg, self.joint_names)
        except FishMsgsError as exc:
            self.refusals.note(exc)
            self.get_logger().warn(
                f'joint targets refused, holding the last: {exc}', throttle_duration_sec=2.0
            )
            return
        now = time.monotonic()
        sent = self.pacer.sent_time(convert.time_seconds(msg.header.stamp), self.sim.time, now)
        self.input.add(positions, sent, self.sim.time, now)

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
        self.input.reset(t)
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
        targets = self.input
        ramp = targets.ramp if targets.interpolate else None
        due = self.pacer.due(now, self.sim.time, ramp=ramp, arrived=targets.last_wall)
        steps = int((due - self.sim.time) / self.sim.dt + 1e-9)
        if steps < 1:
            return
        times, table = targets.table(self.sim.time)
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
        traj, stamp = self.traj, self._stamp()
        if self.pub_clock is not None:
            self.pub_clock.publish(Clock(clock=stamp))
        msg = convert.joint_state(
            traj.joint_angles()[0, -1],
            self.joint_names,
            velocities=traj.joint_rates()[0, -1],
            efforts=traj.joint_torques()[0, -1],
            stamp=stamp,
        )
        self.pub_states.publish(msg)
        odom = convert.odometry(
            traj.head_pose()[0, -1], traj.head_velocity()[0, -1], traj.yaw_rate()[0, -1], stamp
        )
        self.pub_odom.publish(odom)  # the virtual camera draws its frames from it

    def _publish_diagnostics(self):
        now = time.monotonic()
        wall, age, walls = now - self._wall_start, self.input.age(now), self.walls.walls
        values = {
            'sim_time_s': f'{self.sim_time:.3f}',
            'real_time_factor_achieved': f'{self.sim_time / wall:.3f}' if wall > 0 else '0',
            'sim_time_dropped_s': f'{self.pacer.dropped:.3f}',
            'worst_lag_s': f'{self.pacer.worst_lag:.3f}',
            'targets_received': self.input.received,
            'targets_refused': self.refusals.count,
            'last_refusal': self.refusals.last,
            'last_target_age_s': 'never' if age is None else f'{age:.3f}',
            'backend': self.sim.backend,
            'estop': self.input.estop,
            'targets_ignored_in_estop': self.input.ignored_in_estop,
            'walls': self.walls.describe(),
            'wall_contacts': self._wall_contacts,
            'links_touching_wall': int(self.sim.links_touching[0]),
            'wall_clearance_m': (
                f'{float(self.traj.wall_clearance()[0, -1].min()):.4f}' if walls else 'no walls'
            ),
            'servos': self.servos.describe(),
            'servo_speed_limited_steps': self._speed_limited_steps,
        }
        refusal = self.refusals.recent()
        said = self.input.problems(
            now, refusal and f'joint targets refused (shown for {REFUSAL_WARN_S:g} s): {refusal}'
        )
        level, message = (
            (ERROR, self._error)
            if self._error
            else (WARN, '; '.join(said))
            if said
            else (OK, 'simulating')
        )
        self.publish_status('dynamics', 'sim', level, message, values, stamp=self._stamp())


def _help():
    return help_text(
        [
            'usage: fish-sim [--ros-args -p NAME:=VALUE ... --params-file FILE]',
            '',
            'The dynamics-sim node: subscribes /fish/joint_targets; publishes',
            '/fish/joint_states, /fish/odom (tank -> fish_head), /clock when',
            'real_time_factor != 1 and /diagnostics; obeys /fish/estop (the joints held',
            "at 0, targets ignored); service /fish/sim/reset. The tank's walls stop the fish",
            '(walls:=false for open water); /diagnostics counts its wall contacts. The',
            "joints' servos may have a speed limit, a torque limit and a deadband (servo_*,",
            'off by default). The virtual overhead camera is a node of its own:',
            'fish-sim-camera (fish up starts both).',
        ],
        PARAMETERS,
        derived=ROBOT_PARAMETERS,
    )


def main(args=None):
    """Entry point of ``fish-sim`` (takes ``--ros-args`` like any ROS node)."""
    return run_node(
        SimNode, 'fish-sim', _help(), (ModelError, OfflineError, SimulationError), args
    )


if __name__ == '__main__':
    sys.exit(main())
