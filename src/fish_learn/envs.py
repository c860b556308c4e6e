"""Gymnasium environments of the learned pilot: FishGoto, FishHeading, FishPath.

Each environment is the pilot's own loop (:mod:`fish_pilot.offline`) with the policy in the
place of the hand-built heading controller: the simulated fish (walls on) swims on the cpg's
joint targets; every camera frame (30 Hz) its head pose, with the camera's noise and delay
(:data:`BUSY_CAMERA`), goes to a :class:`~fish_pilot.pilot.Pilot` with ``controller:
learned``, which keeps its safety (the fence, a lost pose, arrival, the goal's timeout) and
builds the observation (:data:`fish_pilot.learned.OBSERVATION`). One environment step is one
decision of the policy: its action (:data:`fish_pilot.learned.ACTION_LIMITS`) becomes the
gait command, then :data:`FRAMES_PER_ACTION` frames are simulated (0.264 s, the pilot's 4 Hz
``command_rate`` on a 30 Hz camera). While the fence steers, the action is not applied.

:class:`FishVectorEnv` steps N fish in one call of the batched numba kernel per frame, their
cpgs in one :class:`~fish_cpg.generator.GaitBatch` (one numpy call per frame); it gives the
same observations as N single environments seeded alike (the serial kernel
integrates each fish on its own, bit for bit as a batch of one).

Rewards and terminations are on the docs' learned-pilot page (and in :data:`TASKS`).
"""

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from fish_cpg.generator import GaitBatch
from fish_dynamics_sim.model import build_model
from fish_dynamics_sim.simulator import DEFAULT_DT, Simulator, initial_state
from fish_msgs_py.robot import PROTOTYPE
from fish_pilot.config import PilotConfig
from fish_pilot.errors import PilotError
from fish_pilot.learned import ACTION_SIZE, OBSERVATION_SIZE
from fish_pilot.offline import TARGET_RATE_HZ, Camera
from fish_pilot.pilot import AT_REST, Pilot, Status

#: The camera of a busy machine: 30 Hz, 2 mm and 0.05 rad of noise, 0.1 s from a frame to the
#: pilot (twice bench_pilot.py's 50 ms).
BUSY_CAMERA = Camera(rate=30.0, noise_m=0.002, noise_rad=0.05, delay_s=0.1)
#: Camera frames per decision of the policy.
FRAMES_PER_ACTION = 8
#: Rewards (see the docs): per metre towards the target, per step, at success, at a wall
#: contact, per step under the fence.
PROGRESS_REWARD = 10.0
STEP_PENALTY = 0.05
SUCCESS_REWARD = 10.0
WALL_PENALTY = 10.0
FENCE_PENALTY = 0.1
#: Start poses keep this much more than the margin from the walls, m.
START_CLEARANCE_M = 0.05
#: Shortest distance from the start to a goal or between waypoints, m.
MIN_LEG_M = 0.5


@dataclass(frozen=True)
class Task:
    """A task: its pilot request, how long an episode may last, and its success."""

    name: str
    env_id: str
    episode_s: float
    description: str


TASKS = {
    'goto': Task(
        'goto',
        'FishGoto-v0',
        60.0,
        'reach a random goal inside the margin from a random start pose; success: the pilot '
        'reached it (within goal_tolerance)',
    ),
    'heading': Task(
        'heading',
        'FishHeading-v0',
        15.0,
        'swim at a random heading from near the tank centre; reward cos(error) x forward '
        'speed / 0.15 m/s; success: the error under 15 deg at the end',
    ),
    'path': Task(
        'path',
        'FishPath-v0',
        120.0,
        'follow a random path of 3 waypoints (LOS guidance gives the desired heading); '
        'progress along it, minus 0.5 per m of cross-track error; success: its end reached',
    ),
}
ENV_IDS = {t.env_id: t.name for t in TASKS.values()}


def check_task(name):
    """``name`` if it is a task, else :class:`PilotError` listing them."""
    if name not in TASKS:
        raise PilotError(f'unknown task {name!r}; known: {", ".join(TASKS)}')
    return name


def sample_episode(task, rng, tank):
    """(start pose (x, y, yaw), pilot request text) of a new episode, from ``rng``."""
    lo = tank.margin + START_CLEARANCE_M

    def point():
        return (
            float(rng.uniform(lo, tank.length - lo)),
            float(rng.uniform(lo, tank.width - lo)),
        )

    if task == 'heading':
        cx, cy = tank.centre
        start = (cx + float(rng.uniform(-0.2, 0.2)), cy + float(rng.uniform(-0.2, 0.2)))
        yaw = float(rng.uniform(-math.pi, math.pi))
        return (*start, yaw), f'heading {math.degrees(float(rng.uniform(-math.pi, math.pi))):.3f}'
    start = point()
    yaw = float(rng.uniform(-math.pi, math.pi))
    m = tank.margin
    legs = 1 if task == 'goto' else 3
    points, last = [], start
    while len(points) < legs:
        p = (
            float(rng.uniform(m, tank.length - m)),
            float(rng.uniform(m, tank.width - m)),
        )
        if math.dist(p, last) >= MIN_LEG_M:
            points.append(p)
            last = p
    if task == 'goto':
        return (*start, yaw), f'goto {points[0][0]:.4f} {points[0][1]:.4f}'
    return (*start, yaw), 'path ' + ' '.join(f'{x:.4f} {y:.4f}' for x, y in points)


class _Fish:
    """One fish's pilot, cpg generator, camera and episode bookkeeping."""

    def __init__(self, rng):
        self.rng = rng
        self.camera_rng = None
        self.pilot = None
        self.noise = None  # this step's camera noise, (frames, 3): x, y, yaw
        self.queue = []
        self.steps = 0
        self.frame = 0  # camera frames since the episode's start: its clock is frame * dt
        self.start_time = 0.0
        self.contacts = 0
        self.ret = 0.0
        self.request = ''


class Fleet:
    """N fish of one task in one batched simulator (the core of both environments).

    Args:
        task: a name of :data:`TASKS`.
        n: number of fish.
        robot: the :class:`~fish_msgs_py.robot.Robot` (default: the prototype).
        camera: the :class:`~fish_pilot.offline.Camera` (its seed is not used: each fish's
            noise comes from its episode's seed).
        kernel: the numba loop (``'serial'``: one fish after another, the same numbers as N
            single fish; ``'parallel'`` spreads them over the cores).
        episode_s: longest episode, s (default: the task's).
        settings: pilot settings changed from their defaults.
    """

    def __init__(
        self,
        task,
        n,
        robot=None,
        camera=BUSY_CAMERA,
        kernel='serial',
        dt=DEFAULT_DT,
        episode_s=None,
        **settings,
    ):
        self.task = TASKS[check_task(task)]
        self.robot = robot or PROTOTYPE
        self.camera = camera
        self.model = build_model({}, self.robot)
        self.config = PilotConfig().replace(controller='learned', **settings)
        self.sim = Simulator([self.model] * n, dt=dt, kernel=kernel, parallel=kernel != 'serial')
        self.n = n
        self.steps_per_frame = max(1, int(round(1.0 / camera.rate / self.sim.dt)))
        self.frame_dt = self.steps_per_frame * self.sim.dt
        self.n_samples = max(2, int(math.ceil(self.frame_dt * TARGET_RATE_HZ)) + 1)
        self.episode_s = float(episode_s or self.task.episode_s)
        self.max_steps = int(math.ceil(self.episode_s / (self.frame_dt * FRAMES_PER_ACTION)))
        self.fish = [_Fish(np.random.default_rng()) for _ in range(n)]
        self.lengths = self.model.body.lengths_m
        # the cpg of every fish: one call of numpy per frame, one chain fit per shape
        self.cpg = GaitBatch(n, AT_REST, self.lengths[1:], head_length=self.lengths[0])
        self.since = np.linspace(0.0, self.frame_dt, self.n_samples)
        # the camera's noise of a frame, drawn for a whole step at once: the sigmas of the
        # entries drawn (x, y with noise_m, yaw with noise_rad, each only when not 0)
        sigmas = [camera.noise_m] * 2 * bool(camera.noise_m)
        sigmas += [camera.noise_rad] * bool(camera.noise_rad)
        self._sigmas = np.tile(sigmas, (FRAMES_PER_ACTION, 1))

    def seed(self, f, seed):
        self.fish[f].rng = np.random.default_rng(seed)

    def _pilot(self):
        return Pilot(
            self.config,
            tank=self.robot.tank.size,
            body_length=sum(self.robot.lengths_m),
            robot_name=self.robot.name,
            external_policy=True,
            text_commands=False,
        )

    def reset(self, f):
        """A new episode for fish ``f``; returns its first observation."""
        fish = self.fish[f]
        fish.pilot = pilot = self._pilot()
        pose, fish.request = sample_episode(self.task.name, fish.rng, pilot.tank)
        fish.camera_rng = np.random.default_rng(fish.rng.integers(2**63))
        self.cpg.reset(f, AT_REST)
        sim = self.sim
        sim.y[f] = initial_state(self.model, pose)
        n = self.model.n
        sim.servo_reference[f] = sim.y[f, : n - 1] - sim.y[f, 1:n]
        sim.touching[f] = 0
        fish.contacts = int(sim.wall_contacts[f])
        fish.queue = []
        fish.steps = 0
        fish.ret = 0.0
        # at rest the fish does not move: its camera frames before now are of this pose, so
        # the pilot acquires it (two periods of poses and the delay) without integrating
        # (each fish's clock starts with its episode, so an episode's numbers do not depend
        # on when in the batch's run it began)
        cfg = self.config
        back = int(math.ceil((2.0 / cfg.cruise_frequency + self.camera.delay_s) / self.frame_dt))
        back += 2
        fish.frame = 0
        start = -back * self.frame_dt
        pilot.request(fish.request, start)
        for k in range(back - 1, -1, -1):
            self._see(f, -k * self.frame_dt, pose)
        fish.start_time = start
        if not pilot.policy_ready:
            raise PilotError(
                f'the pilot did not acquire the fish at rest ({pilot.status}: {pilot.reason})'
            )
        return pilot.observation.copy()

    def _see(self, f, now, pose, noise=None):
        """A camera frame of fish ``f`` at ``now`` showing ``pose``; the pilot steps.

        ``noise``: the frame's camera noise drawn beforehand (the entries of
        ``self._sigmas``' row, from the fish's camera generator in the same order as
        drawn here one by one), or None to draw it now.
        """
        fish, cam = self.fish[f], self.camera
        x, y, yaw = pose
        if noise is None and self._sigmas.size:
            noise = fish.camera_rng.normal(0.0, self._sigmas[0])
        if cam.noise_m:
            x, y = x + noise[0], y + noise[1]
        if cam.noise_rad:
            yaw = yaw + noise[-1]
        queue = fish.queue
        queue.append((now + cam.delay_s, now, x, y, yaw))
        pilot = fish.pilot
        while queue and queue[0][0] <= now + 1e-12:
            _, stamp, px, py, pyaw = queue.pop(0)
            pilot.add_pose(stamp, px, py, pyaw)
        if pilot.step(now) is not None:  # the gait the cpg resolves the command to
            self.cpg.set_gait(f, pilot.gait)

    def step(self, actions):
        """One decision of every fish: (observations (N, obs), rewards (N,), terminated (N,),
        truncated (N,), infos [dict]); the finished fish are not reset here."""
        sim, n, cpg = self.sim, self.n, self.cpg
        before = []
        for f, fish in enumerate(self.fish):
            if fish.pilot.apply_action(actions[f], fish.frame * self.frame_dt) is not None:
                cpg.set_gait(f, fish.pilot.gait)
            before.append(self._to_go(f))
            # the step's camera noise, as its frames would draw it one by one
            if self._sigmas.size:
                fish.noise = fish.camera_rng.normal(0.0, self._sigmas)
        fenced = np.zeros(n, dtype=int)
        since = self.since
        for frame in range(FRAMES_PER_ACTION):
            tables = cpg.joint_targets(since)
            sim.time = 0.0  # every frame from 0: the fish's own clocks are in their pilots
            part = sim.run(since, tables, self.frame_dt, record_dt=self.frame_dt)
            head = part.head_pose()[:, -1].tolist()
            cpg.advance(self.frame_dt)
            for f, fish in enumerate(self.fish):
                fish.frame += 1
                noise = None if fish.noise is None else fish.noise[frame]
                self._see(f, fish.frame * self.frame_dt, head[f], noise)
                fenced[f] += fish.pilot.fenced
        obs = np.empty((n, OBSERVATION_SIZE), dtype=np.float32)
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        infos = []
        for f, fish in enumerate(self.fish):
            pilot = fish.pilot
            fish.steps += 1
            obs[f] = pilot.observation
            contact = int(sim.wall_contacts[f]) > fish.contacts
            success = self._success(f)
            r = -STEP_PENALTY - FENCE_PENALTY * fenced[f] / FRAMES_PER_ACTION
            if self.task.name == 'heading':
                v = pilot.observation
                r += float(v[0]) * float(v[5]) * 0.2 / 0.15 * 0.5
            else:
                r += PROGRESS_REWARD * (before[f] - self._to_go(f))
                if self.task.name == 'path' and pilot.cross_track is not None:
                    r -= 0.5 * abs(pilot.cross_track)
            if contact:
                r -= WALL_PENALTY
                terminated[f] = True
            elif success and self.task.name != 'heading':
                r += SUCCESS_REWARD
                terminated[f] = True
            elif pilot.status == Status.FAILED:
                terminated[f] = True
            if not terminated[f] and fish.steps >= self.max_steps:
                truncated[f] = True
                if self.task.name == 'heading' and success:
                    r += SUCCESS_REWARD
            fish.ret += r
            rewards[f] = r
            infos.append(
                {
                    'is_success': bool(success and not contact),
                    'wall_contact': contact,
                    'time_s': fish.frame * self.frame_dt,
                    'fenced_frames': int(fenced[f]),
                    'request': fish.request,
                }
            )
        return obs, rewards, terminated, truncated, infos

    def _to_go(self, f):
        """Distance to go, m (the pilot's on its estimate; 0 for a heading)."""
        pilot = self.fish[f].pilot
        if self.task.name == 'heading':
            return 0.0
        _, to_go = pilot.progress()
        return 0.0 if to_go is None else float(to_go)

    def _success(self, f):
        pilot = self.fish[f].pilot
        if self.task.name == 'heading':
            return bool(pilot.observation[0] > math.cos(math.radians(15.0)))
        return pilot.status in (Status.REACHED, Status.HOLDING)


def _spaces():
    obs = spaces.Box(-np.inf, np.inf, shape=(OBSERVATION_SIZE,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(ACTION_SIZE,), dtype=np.float32)
    return obs, act


class FishEnv(gym.Env):
    """One fish (see the module doc); ``task`` one of :data:`TASKS`."""

    metadata = {'render_modes': []}

    def __init__(self, task='goto', robot=None, camera=BUSY_CAMERA, **settings):
        self.fleet = Fleet(task, 1, robot=robot, camera=camera, **settings)
        self.observation_space, self.action_space = _spaces()
        self._seeded = False

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None or not self._seeded:
            self.fleet.seed(0, seed)
            self._seeded = True
        obs = self.fleet.reset(0)
        return obs, {'request': self.fleet.fish[0].request}

    def step(self, action):
        obs, r, term, trunc, infos = self.fleet.step(np.asarray(action, dtype=float)[None])
        return obs[0], float(r[0]), bool(term[0]), bool(trunc[0]), infos[0]


class FishGoto(FishEnv):
    """Reach a goal (see :data:`TASKS`)."""

    def __init__(self, **kwargs):
        super().__init__('goto', **kwargs)


class FishHeading(FishEnv):
    """Swim at a heading (see :data:`TASKS`)."""

    def __init__(self, **kwargs):
        super().__init__('heading', **kwargs)


class FishPath(FishEnv):
    """Follow a path (see :data:`TASKS`)."""

    def __init__(self, **kwargs):
        super().__init__('path', **kwargs)


class FishVectorEnv(VectorEnv):
    """N fish of a task stepped together: one batched kernel call per camera frame.

    Autoreset in the same step (``final_obs`` and ``final_info`` in the infos, gymnasium's
    SAME_STEP mode). ``reset(seed=s)`` seeds fish i with s + i, as N single environments
    reset with those seeds.
    """

    metadata = {'autoreset_mode': AutoresetMode.SAME_STEP}

    def __init__(self, task='goto', num_envs=8, robot=None, camera=BUSY_CAMERA, **kwargs):
        self.fleet = Fleet(task, num_envs, robot=robot, camera=camera, **kwargs)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces()
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._seeded = False

    def reset(self, *, seed=None, options=None):
        if seed is not None or not self._seeded:
            seeds = (
                [None] * self.num_envs
                if seed is None
                else [seed + i for i in range(self.num_envs)]
            )
            for f, s in enumerate(seeds):
                self.fleet.seed(f, s)
            self._seeded = True
        obs = np.stack([self.fleet.reset(f) for f in range(self.num_envs)])
        return obs, {}

    def step(self, actions):
        obs, rewards, term, trunc, infos = self.fleet.step(np.asarray(actions, dtype=float))
        out = {}
        for f in range(self.num_envs):
            info = infos[f]
            if term[f] or trunc[f]:
                info = {'final_obs': obs[f].copy(), 'final_info': info}
                obs[f] = self.fleet.reset(f)
            out = self._add_info(out, info, f)
        return obs, rewards, term, trunc, out


def goto_vector(num_envs=8, **kwargs):
    """FishGoto-v0's vector entry point: a :class:`FishVectorEnv` of ``num_envs`` fish."""
    return FishVectorEnv('goto', num_envs, **kwargs)


def heading_vector(num_envs=8, **kwargs):
    """FishHeading-v0's vector entry point."""
    return FishVectorEnv('heading', num_envs, **kwargs)


def path_vector(num_envs=8, **kwargs):
    """FishPath-v0's vector entry point."""
    return FishVectorEnv('path', num_envs, **kwargs)
