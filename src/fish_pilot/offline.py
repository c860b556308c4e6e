"""The pilot in the loop of the offline simulator: no ROS graph, faster than real time.

Each camera frame (``camera_rate``) the simulated head pose, with optional camera-like noise
and delay, goes to the pilot core; the gait command it returns, if any, is applied to the
cpg's generator as the cpg node applies a ``gait_command``; the generator's joint targets,
sampled at ``target_rate``, drive the simulator to the next frame. The same core runs in the
node, so gains tuned here carry over (the live loop adds the DDS delays, a few ms).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from fish_cpg.generator import GaitGenerator
from fish_dynamics_sim.model import FishModel
from fish_dynamics_sim.simulator import Simulator, drop_first, join
from fish_msgs_py.figures import save_figure
from fish_msgs_py.gait import DEFAULT_GAIT, GaitCommand
from fish_pilot.pilot import Pilot

#: Camera frames per simulated second (the paper's overhead camera).
CAMERA_RATE_HZ = 30.0
#: Joint-target samples per simulated second.
TARGET_RATE_HZ = 100.0


@dataclass
class Camera:
    """What the pilot sees: the head pose every frame, with noise, delay and dropouts.

    Attributes:
        rate: frames per second.
        noise_m: sigma of the position noise per axis, m.
        noise_rad: sigma of the yaw noise, rad.
        delay_s: time from a frame's stamp to its pose reaching the pilot, s.
        occlusions: [(start, end)] s during which no pose is seen.
        seed: seed of the noise.
    """

    rate: float = CAMERA_RATE_HZ
    noise_m: float = 0.0
    noise_rad: float = 0.0
    delay_s: float = 0.0
    occlusions: list = field(default_factory=list)
    seed: int = 0


@dataclass
class FlightResult:
    """A closed-loop run.

    Attributes:
        trajectory: the simulator's :class:`~fish_dynamics_sim.simulator.Trajectory`.
        t: (F,) frame times, s.
        seen: (F, 3) the poses the pilot was given (NaN when none), x, y, yaw.
        commands: [(t, text)] gait commands sent.
        states: [(t, state dict)] the pilot's state at every frame.
        pilot: the :class:`Pilot` at the end.
    """

    trajectory: object
    t: np.ndarray
    seen: np.ndarray
    commands: list
    states: list
    pilot: Pilot
    start_time: float = 0.0

    def status_times(self, status):
        """Times at which the pilot's status became ``status``."""
        out, last = [], None
        for t, s in self.states:
            if s['status'] == status and last != status:
                out.append(t)
            last = s['status']
        return out


def fly(
    pilot,
    requests,
    duration,
    model=None,
    pose=None,
    dt=0.001,
    camera=None,
    gait=DEFAULT_GAIT,
    record_dt=0.01,
    backend='auto',
    progress=None,
    sim=None,
):
    """Run the pilot in the loop for ``duration`` s.

    Args:
        pilot: a :class:`Pilot` (its tank and settings).
        requests: [(time s, text)] pilot commands (``goto 2 1``, ``path ...``, ...) or
            (time, callable(pilot, now)) for anything else (a path from a file).
        pose: initial (x, y, yaw) of ``fish_head`` (default: the tank centre, heading +x).
        camera: a :class:`Camera` (default: perfect, 30 Hz, no delay).
        gait: the gait the cpg runs before the pilot's first command.
        progress: callable(done_s) called every simulated second.
        sim: a :class:`Simulator` to continue (default: a new one at ``pose``).
    """
    model = model or FishModel()
    camera = camera or Camera()
    if pose is None:
        pose = (*pilot.tank.centre, 0.0)
    if sim is None:
        sim = Simulator(model, dt=dt, backend=backend, poses=pose)
    gen = GaitGenerator(gait, model.body.lengths_m[1:], head_length=model.body.lengths_m[0])
    rng = np.random.default_rng(camera.seed)
    # a frame every whole number of steps (33 ms at 30 Hz and a 1 ms step)
    steps_per_frame = max(1, int(round(1.0 / camera.rate / sim.dt)))
    frame_dt = steps_per_frame * sim.dt
    n_frames = int(math.floor(duration / frame_dt + 1e-9))
    n_samples = max(2, int(math.ceil(frame_dt * TARGET_RATE_HZ)) + 1)
    pending = sorted(requests, key=lambda r: r[0])
    queue = []  # (delivery time, stamp, x, y, yaw)
    parts, ts, seen, commands, states = [], [], [], [], []
    t0 = sim.time
    last_second = 0
    for _ in range(n_frames):
        now = sim.time
        while pending and pending[0][0] <= now - t0 + 1e-12:
            _, req = pending.pop(0)
            try:
                req(pilot, now) if callable(req) else pilot.request(req, now)
            except ValueError:
                pass  # refused: the pilot's state says why, the run goes on
        since = np.linspace(0.0, frame_dt, n_samples)
        b, m, phi = gen.oscillator.sample(since)
        table = gen.joint_targets(b, m, phi, elapsed=gen.transition_elapsed + since)
        part = sim.run(now + since, table, frame_dt, record_dt=record_dt)
        gen.advance(frame_dt)
        parts.append(part if not parts else drop_first(part))
        now = sim.time
        x, y, yaw = part.head_pose()[0, -1]
        if not any(a <= now - t0 < b_ for a, b_ in camera.occlusions):
            noisy = (
                x + rng.normal(0, camera.noise_m) if camera.noise_m else x,
                y + rng.normal(0, camera.noise_m) if camera.noise_m else y,
                yaw + rng.normal(0, camera.noise_rad) if camera.noise_rad else yaw,
            )
            queue.append((now + camera.delay_s, now, *noisy))
        got = (math.nan,) * 3
        while queue and queue[0][0] <= now + 1e-12:
            _, stamp, px, py, pyaw = queue.pop(0)
            pilot.add_pose(stamp, px, py, pyaw)
            got = (px, py, pyaw)
        text = pilot.step(now)
        if text is not None:
            gen.set_gait(GaitCommand.parse(text).resolve(gen.gait))
            commands.append((now - t0, text))
        ts.append(now - t0)
        seen.append(got)
        states.append((now - t0, pilot.state(now)))
        if progress and int(now - t0) > last_second:
            last_second = int(now - t0)
            progress(now - t0)
    traj = join(parts)
    traj.t = traj.t - t0
    return FlightResult(traj, np.array(ts), np.array(seen), commands, states, pilot, t0)


def cmd_vel_requests(steps, duration, rate=10.0):
    """Requests for :func:`fly` that send velocity commands as a teleop does: ``rate`` a
    second, the (speed m/s, yaw rate rad/s) of the last of ``steps`` [(time s, (v, w))]
    begun, until ``duration``; a step of None sends nothing from then on (a released key).
    """
    steps = sorted(steps, key=lambda s: s[0])
    out = []
    n = int(math.floor(duration * rate + 1e-9))
    for i in range(n + 1):
        t = i / rate
        current = [v for start, v in steps if start <= t + 1e-12]
        if not current or current[-1] is None:
            continue
        v, w = current[-1]
        out.append((t, lambda pilot, now, v=v, w=w: pilot.command_velocity(v, w, now)))
    return out


def per_cycle(t, values, period):
    """The centred moving average of ``values`` (T, ...) over one ``period`` at times ``t``
    (any spacing; what the swimming direction and position are measured on). Near the ends,
    where a whole period is not there, the average is over what is."""
    t = np.asarray(t, float)
    values = np.asarray(values, float)
    flat = values.reshape(len(t), -1)
    # the running integral (trapezoids), read at t -/+ period / 2
    steps = 0.5 * (flat[1:] + flat[:-1]) * np.diff(t)[:, None]
    integral = np.vstack([np.zeros((1, flat.shape[1])), np.cumsum(steps, axis=0)])
    lo = np.clip(t - period / 2, t[0], t[-1])
    hi = np.clip(t + period / 2, t[0], t[-1])
    span = np.maximum(hi - lo, 1e-12)
    out = np.stack(
        [
            (np.interp(hi, t, integral[:, j]) - np.interp(lo, t, integral[:, j])) / span
            for j in range(flat.shape[1])
        ],
        axis=1,
    )
    return out.reshape(values.shape)


def default_pilot(robot=None, **settings):
    """A :class:`Pilot` for ``robot`` (default the prototype) with ``settings`` changed."""
    from fish_msgs_py.robot import PROTOTYPE
    from fish_pilot.config import PilotConfig

    robot = robot or PROTOTYPE
    return Pilot(
        PilotConfig().replace(**settings),
        tank=robot.tank.size,
        body_length=sum(robot.lengths_m),
        robot_name=robot.name,
    )


def flight_metrics(result, wall_time_s=None):
    """Figures of a :class:`FlightResult` (a JSON-able dict)."""
    pilot, states = result.pilot, result.states
    traj = result.trajectory
    X, Y = traj.link_positions()
    tank = pilot.tank
    clearance = float(
        np.min(np.minimum.reduce([X[0], tank.length - X[0], Y[0], tank.width - Y[0]]))
    )
    cross = np.array([s['cross_track_m'] for _, s in states if s['cross_track_m'] is not None])
    reached = [t for t, s in states if s['status'] in ('reached', 'holding')]
    final = states[-1][1] if states else {}
    out = {
        'duration_s': float(result.t[-1]) if result.t.size else 0.0,
        'mode': final.get('mode'),
        'status': final.get('status'),
        'reason': final.get('reason'),
        'reached_at_s': round(reached[0], 3) if reached else None,
        'waypoints_passed_at_s': [round(t, 3) for t in _relative(pilot.passed, result)],
        'laps': final.get('laps'),
        'distance_to_go_m': final.get('distance_to_go_m'),
        'cross_track_rms_m': float(np.sqrt(np.mean(cross**2))) if cross.size else None,
        'cross_track_max_m': float(np.max(np.abs(cross))) if cross.size else None,
        'min_link_clearance_m': clearance,
        'wall_contacts': int(traj.wall_contacts[0]),
        'fence_events': len(result.status_times('fence')),
        'lost_pose_events': len(result.status_times('lost_pose')),
        'commands_sent': len(result.commands),
        'poses_dropped': pilot.filter.dropped,
    }
    if wall_time_s is not None:
        out['wall_time_s'] = round(wall_time_s, 3)
    return out


def _relative(times, result):
    start = result.start_time
    return [t - start for t in times]


def plot_flight(result, output, title=''):
    """The run in the tank (path, goal, head and body), the cross-track error and the
    commands over time; returns the path written (needs matplotlib)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    pilot, traj = result.pilot, result.trajectory
    tank = pilot.tank
    head = traj.head_pose()[0]
    t = traj.t
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8), gridspec_kw={'width_ratios': [1.45, 1, 1]})
    ax = axes[0]
    ax.add_patch(plt.Rectangle((0, 0), tank.length, tank.width, fill=False, color='0.3', lw=1.2))
    ax.add_patch(
        plt.Rectangle(
            (tank.margin, tank.margin),
            tank.length - 2 * tank.margin,
            tank.width - 2 * tank.margin,
            fill=False,
            color='0.6',
            lw=0.8,
            ls='--',
            label=f'margin {tank.margin:g} m',
        )
    )
    points = pilot.waypoints or ([pilot.goal] if pilot.goal else [])
    if points:
        px = [p[0] for p in points] + ([points[0][0]] if pilot.loop else [])
        py = [p[1] for p in points] + ([points[0][1]] if pilot.loop else [])
        ax.plot(px, py, 'o-', color='tab:green', lw=1.2, ms=5, label='path / goal')
        for cx, cy in points:
            ax.add_patch(
                plt.Circle(
                    (cx, cy),
                    pilot.config.goal_tolerance,
                    fill=False,
                    color='tab:green',
                    lw=0.6,
                    alpha=0.6,
                )
            )
    ax.plot(head[:, 0], head[:, 1], color='tab:orange', lw=0.7, label='head')
    X, Y = traj.link_positions()
    every = max(1, int(round(4.0 / (t[1] - t[0])))) if t.size > 1 else 1
    for i in range(0, t.size, every):
        ax.plot(X[0, i], Y[0, i], color='0.25', lw=1.0, alpha=0.25 + 0.75 * i / max(t.size, 1))
    ax.set_aspect('equal')
    ax.set_xlim(-0.1, tank.length + 0.1)
    ax.set_ylim(-0.1, tank.width + 0.1)
    ax.set_xlabel('tank x (m)')
    ax.set_ylabel('tank y (m)')
    ax.set_title(title or 'closed loop: path and head track (body every 4 s)', fontsize=9)
    ax.legend(fontsize=7, loc='upper right')

    ts = np.array([tt for tt, _ in result.states])
    cross = np.array(
        [np.nan if s['cross_track_m'] is None else s['cross_track_m'] for _, s in result.states]
    )
    ax = axes[1]
    ax.plot(ts, cross * 100, color='tab:blue', lw=0.8)
    ax.axhline(0, color='0.6', lw=0.6)
    for tp in _relative(pilot.passed, result):
        ax.axvline(tp, color='tab:green', lw=0.6, ls=':')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('cross-track error (cm, + left of the path)')
    ax.set_title('cross-track error (dotted: waypoint passed)', fontsize=9)

    ax = axes[2]
    cmd_t = [0.0] + [tt for tt, _ in result.commands] + [ts[-1] if ts.size else 0.0]
    import yaml

    bs, fs = [0.0], [0.0]
    for _, text in result.commands:
        c = yaml.safe_load(text)
        bs.append(float(c.get('B', 0.0)))
        fs.append(float(c.get('frequency', fs[-1])) if c.get('M', 1.0) else 0.0)
    bs.append(bs[-1])
    fs.append(fs[-1])
    ax.step(cmd_t, bs, where='post', color='tab:red', lw=0.9, label='B (> 0 turns clockwise)')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('B', color='tab:red')
    ax2 = ax.twinx()
    ax2.step(cmd_t, fs, where='post', color='tab:purple', lw=0.8)
    ax2.set_ylabel('frequency (Hz; 0: stopped)', color='tab:purple')
    ax.set_title('gait commands of the pilot', fontsize=9)
    return save_figure(fig, output)
