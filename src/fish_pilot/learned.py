"""The learned controller: what the policy sees, what it commands, and its forward pass.

A policy trained by ``fish learn`` (stable-baselines3, see :mod:`fish_learn`) is flown here
with numpy alone: ``policy.npz`` holds the MLP's weights and the observation normalisation
as plain arrays, and :class:`MlpPolicy` runs its forward pass. No torch at run time.

**Observation** (:data:`OBSERVATION`, 16 numbers, built by :func:`observation` from the
pilot's filtered estimate of the camera's head poses, so with the camera's delay, rate and
noise): the heading error to the pilot's desired heading (the goal's bearing, the LOS heading
of the path or the heading asked for) as cos and sin; the target (the goal, or the end of
the path's segment) in the fish's frame; the cross-track error; the per-cycle velocity in
the fish's frame and the yaw rate; the position in the tank (-1..1 between the walls) and
the heading; and the gait in force (B, M, frequency, R).

**Action** (:data:`ACTION_LIMITS`): four numbers in -1..1 mapped onto B, M, frequency and
R of a ``cruising_straight`` gait command (R on a log scale), inside the contract's limits
(:data:`fish_msgs_py.gait.FIELDS`).
"""

import math
from pathlib import Path

import numpy as np

from fish_msgs_py.gait import FIELDS
from fish_pilot.errors import PilotError
from fish_pilot.geometry import wrap

#: The observation's entries, in order.
OBSERVATION = (
    'cos_heading_error',
    'sin_heading_error',
    'target_forward_m',
    'target_left_m',
    'cross_track_m',
    'forward_speed_0.2m_s',
    'lateral_speed_0.2m_s',
    'yaw_rate_rad_s',
    'tank_x',
    'tank_y',
    'cos_heading',
    'sin_heading',
    'gait_B_5',
    'gait_M_5',
    'gait_frequency_2Hz',
    'gait_log_R',
)
OBSERVATION_SIZE = len(OBSERVATION)
#: Largest distance the target is given at, m (further is clipped to this along its bearing).
TARGET_CLIP_M = 3.0
#: The action's entries and the gait command range each maps -1..1 onto (R: log scale).
ACTION_LIMITS = {'B': (-5.0, 5.0), 'M': (1.0, 5.0), 'frequency': (0.4, 2.0), 'R': (1 / 3, 3.0)}
ACTION_SIZE = len(ACTION_LIMITS)
#: The tasks a policy is trained for (``fish learn TASK``) and the pilot modes each flies.
TASKS = {'goto': 'goto', 'heading': 'heading', 'path': 'path'}
#: Version of the policy file's layout.
POLICY_FORMAT = 1
#: Digits of the commands sent.
DIGITS = 3

for _name, (_lo, _hi) in ACTION_LIMITS.items():  # the limits sit inside the contract's
    FIELDS[_name].check(_lo)
    FIELDS[_name].check(_hi)


def observation(est, desired, target, cross, gait, tank):
    """The policy's input (:data:`OBSERVATION`) as a float32 array.

    Args:
        est: the pilot's :class:`~fish_pilot.estimator.Estimate`.
        desired: the desired heading, rad (tank frame).
        target: (x, y) the pilot steers to, m, or None (heading mode).
        cross: cross-track error, m (> 0 left of the path), or None.
        gait: the gait in force: a mapping with B, M, frequency, R.
        tank: the pilot's :class:`~fish_pilot.geometry.Tank`.
    """
    error = wrap(desired - est.heading)
    c, s = math.cos(est.heading), math.sin(est.heading)
    if target is None:
        fx = fy = 0.0
    else:
        dx, dy = target[0] - est.x, target[1] - est.y
        fx, fy = c * dx + s * dy, -s * dx + c * dy
        d = math.hypot(fx, fy)
        if d > TARGET_CLIP_M:
            fx, fy = fx * TARGET_CLIP_M / d, fy * TARGET_CLIP_M / d
    vf = c * est.vx + s * est.vy
    vl = -s * est.vx + c * est.vy
    R = float(gait['R'])
    return np.array(
        [
            math.cos(error),
            math.sin(error),
            fx,
            fy,
            0.0 if cross is None else float(np.clip(cross, -TARGET_CLIP_M, TARGET_CLIP_M)),
            vf / 0.2,
            vl / 0.2,
            est.yaw_rate,
            2.0 * est.x / tank.length - 1.0,
            2.0 * est.y / tank.width - 1.0,
            c,
            s,
            float(gait['B']) / 5.0,
            float(gait['M']) / 5.0,
            float(gait['frequency']) / 2.0,
            math.log(max(R, 1e-3)),
        ],
        dtype=np.float32,
    )


def action_to_command(action):
    """A gait command mapping from an action in -1..1 (clipped), or None if not finite."""
    a = np.asarray(action, dtype=float).ravel()
    if a.size != ACTION_SIZE or not np.all(np.isfinite(a)):
        return None
    a = np.clip(a, -1.0, 1.0)
    out = {'motion': 'cruising_straight'}
    for value, (name, (lo, hi)) in zip(a, ACTION_LIMITS.items(), strict=True):
        u = 0.5 * (value + 1.0)
        if name == 'R':
            v = math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
        else:
            v = lo + u * (hi - lo)
        out[name] = round(float(v), DIGITS)
    return out


def command_to_action(command):
    """The inverse of :func:`action_to_command` (for tests and the tables)."""
    out = []
    for name, (lo, hi) in ACTION_LIMITS.items():
        v = float(command[name])
        if name == 'R':
            u = (math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo))
        else:
            u = (v - lo) / (hi - lo)
        out.append(2.0 * u - 1.0)
    return np.array(out)


class MlpPolicy:
    """An MLP's deterministic forward pass in numpy: tanh hidden layers, a linear output.

    Args:
        weights: [(W (out, in), b (out,))] per layer, input first (torch's layout).
        obs_mean, obs_var: the observation normalisation (stable-baselines3's VecNormalize):
            ``clip((obs - mean) / sqrt(var + epsilon), -obs_clip, obs_clip)``.
        meta: the card's facts (task, robot, ...), as stored in the file.
    """

    def __init__(self, weights, obs_mean, obs_var, obs_clip=10.0, epsilon=1e-8, meta=None):
        self.weights = [(np.asarray(W, float), np.asarray(b, float)) for W, b in weights]
        self.obs_mean = np.asarray(obs_mean, float)
        self.obs_var = np.asarray(obs_var, float)
        self.obs_clip = float(obs_clip)
        self.epsilon = float(epsilon)
        self.meta = dict(meta or {})

    @property
    def observation_size(self):
        return self.weights[0][0].shape[1]

    @property
    def action_size(self):
        return self.weights[-1][0].shape[0]

    def normalise(self, obs):
        z = (np.asarray(obs, float) - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(z, -self.obs_clip, self.obs_clip)

    def act(self, obs):
        """The action (the mean of the policy's distribution) for ``obs`` (unclipped)."""
        h = self.normalise(obs)
        for i, (W, b) in enumerate(self.weights):
            h = W @ h + b
            if i < len(self.weights) - 1:
                h = np.tanh(h)
        return h

    def save(self, path):
        """Write the policy as plain arrays (``np.load`` reads it, no pickle)."""
        arrays = {
            'format': np.array(POLICY_FORMAT),
            'layers': np.array(len(self.weights)),
            'obs_mean': self.obs_mean,
            'obs_var': self.obs_var,
            'obs_clip': np.array(self.obs_clip),
            'epsilon': np.array(self.epsilon),
            'observation': np.array(OBSERVATION),
            'action': np.array(list(ACTION_LIMITS)),
        }
        for i, (W, b) in enumerate(self.weights):
            arrays[f'W{i}'] = W
            arrays[f'b{i}'] = b
        for key, value in self.meta.items():
            arrays[f'meta_{key}'] = np.array(value)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, 'wb') as fh:
            np.savez(fh, **arrays)
        return path


def load_policy(path, robot_name=None, body_length=None):
    """The :class:`MlpPolicy` in ``path``, checked against what this pilot feeds it.

    Raises :class:`PilotError` (one line) when the file cannot be read, holds another
    observation or action size, was trained for another robot (``robot_name`` or a body
    length more than 1 mm off ``body_length``), for an unknown task, or holds non-finite
    numbers.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise PilotError(
            f'policy_file {path}: cannot read it as a policy.npz ({exc}); train one with '
            'fish learn TASK -o DIR, or leave policy_file empty for the shipped one'
        ) from None
    try:
        n = int(arrays['layers'])
        weights = [(arrays[f'W{i}'], arrays[f'b{i}']) for i in range(n)]
        meta = {k[5:]: arrays[k].item() for k in arrays if k.startswith('meta_')}
        policy = MlpPolicy(
            weights,
            arrays['obs_mean'],
            arrays['obs_var'],
            float(arrays['obs_clip']),
            float(arrays['epsilon']),
            meta,
        )
    except (KeyError, ValueError, TypeError) as exc:
        raise PilotError(
            f'policy_file {path}: not a policy.npz of fish learn (missing {exc})'
        ) from None
    shape = (policy.observation_size, policy.action_size)
    if shape != (OBSERVATION_SIZE, ACTION_SIZE) or policy.obs_mean.shape != (OBSERVATION_SIZE,):
        raise PilotError(
            f'policy_file {path} maps {shape[0]} observations to {shape[1]} actions; this '
            f'pilot gives {OBSERVATION_SIZE} observations and takes {ACTION_SIZE} actions: '
            'train it again with this version (fish learn)'
        )
    task = meta.get('task')
    if task not in TASKS:
        raise PilotError(
            f'policy_file {path}: unknown task {task!r}; known: {", ".join(TASKS)} '
            '(fish learn TASK)'
        )
    trained = meta.get('robot')
    length = meta.get('body_length_m')
    if (robot_name is not None and trained is not None and trained != robot_name) or (
        body_length is not None and length is not None and abs(length - body_length) > 1e-3
    ):
        raise PilotError(
            f'policy_file {path} was trained for robot {trained!r} ({length:.3f} m long); this '
            f'pilot flies {robot_name!r} ({body_length:.3f} m): train it for this robot '
            '(fish learn TASK --robot FILE)'
        )
    numbers = [policy.obs_mean, policy.obs_var, *(a for wb in policy.weights for a in wb)]
    if not all(np.all(np.isfinite(a)) for a in numbers) or np.any(policy.obs_var < 0):
        raise PilotError(f'policy_file {path} holds non-finite weights: train it again')
    return policy


def shipped_policy_path(task='goto'):
    """The policy shipped with the package for ``task`` (it may not exist)."""
    return Path(__file__).parent / 'data' / 'policies' / f'{task}.npz'
