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
from fish_dynamics_sim.simulator import Simulator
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

    def status_times(self, status):
        """Times at which the pilot's status became ``status``."""
        out, last = [], None
        for t, s in self.states:
            if s['status'] == status and last != status:
                out.append(t)
            last = s['status']
        return out


def fly(pilot, requests, duration, model=None, pose=None, dt=0.001, camera=None,
        gait=DEFAULT_GAIT, record_dt=0.01, backend='auto', progress=None, sim=None):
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
    frame_dt = 1.0 / camera.rate
    n_frames = int(math.floor(duration / frame_dt + 1e-9))
    steps_per_frame = max(1, int(round(frame_dt / sim.dt)))
    frame_dt = steps_per_frame * sim.dt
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
        parts.append(part if not parts else _drop_first(part))
        now = sim.time
        x, y, yaw = part.head_pose()[0, -1]
        if not any(a <= now - t0 < b_ for a, b_ in camera.occlusions):
            noisy = (x + rng.normal(0, camera.noise_m) if camera.noise_m else x,
                     y + rng.normal(0, camera.noise_m) if camera.noise_m else y,
                     yaw + rng.normal(0, camera.noise_rad) if camera.noise_rad else yaw)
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
    traj = _join(parts)
    traj.t = traj.t - t0
    return FlightResult(traj, np.array(ts), np.array(seen), commands, states, pilot)


def _drop_first(part):
    part.t, part.y, part.u = part.t[1:], part.y[:, 1:], part.u[:, 1:]
    return part


def _join(parts):
    first = parts[0]
    first.t = np.concatenate([p.t for p in parts])
    first.y = np.concatenate([p.y for p in parts], axis=1)
    first.u = np.concatenate([p.u for p in parts], axis=1)
    return first


def per_cycle(t, values, period):
    """The moving average of ``values`` (T, ...) over one ``period`` at times ``t``,
    centred (what the swimming direction and position are measured on)."""
    t = np.asarray(t, float)
    values = np.asarray(values, float)
    dt = float(np.median(np.diff(t)))
    w = max(1, int(round(period / dt)))
    kernel = np.ones(w) / w
    if values.ndim == 1:
        return np.convolve(values, kernel, mode='same')
    return np.stack([np.convolve(values[:, j], kernel, mode='same')
                     for j in range(values.shape[1])], axis=1)


def default_pilot(robot=None, **settings):
    """A :class:`Pilot` for ``robot`` (default the prototype) with ``settings`` changed."""
    from fish_msgs_py.robot import PROTOTYPE
    from fish_pilot.config import PilotConfig

    robot = robot or PROTOTYPE
    return Pilot(PilotConfig().replace(**settings), tank=robot.tank.size,
                 body_length=sum(robot.lengths_m))
