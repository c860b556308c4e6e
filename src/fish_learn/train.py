"""``fish learn TASK --steps N -o DIR``: PPO (stable-baselines3, torch on the CPU) on the
vectorised environment, then the policy written as plain arrays.

Writes into DIR: ``policy.npz`` (the MLP's weights and the observation normalisation, read
by :func:`fish_pilot.learned.load_policy`), ``card.json`` (task, seed, steps, wall time,
the final success rate on seeded episodes flown with the numpy policy), ``curve.csv`` and
``learning_curve.png`` (mean return and success rate of the episodes of each rollout).

Needs the ``learn`` extra (``pip install -e '.[learn]'``); torch runs on one thread.
"""

import json
import time
from pathlib import Path

import numpy as np

from fish_learn.envs import BUSY_CAMERA, TASKS, FishVectorEnv, Fleet, check_task
from fish_msgs_py.figures import save_figure
from fish_msgs_py.progress import Progress
from fish_msgs_py.robot import PROTOTYPE
from fish_msgs_py.tables import write_csv
from fish_pilot.errors import PilotError
from fish_pilot.learned import MlpPolicy

#: PPO's settings (stable-baselines3 names), tuned on FishGoto.
PPO_SETTINGS = dict(
    n_steps=64,
    batch_size=256,
    n_epochs=10,
    learning_rate=3e-4,
    gamma=0.99,
    gae_lambda=0.95,
    clip_range=0.2,
    ent_coef=0.0,
)
#: The policy's hidden layers (tanh).
NET_ARCH = (64, 64)
#: Seeded episodes the final success rate is measured on (seeds 10**6 + i: not trained on).
EVAL_EPISODES = 50
EVAL_SEED = 10**6


def _sb3_vec_env(venv):
    """A stable-baselines3 VecEnv over a :class:`FishVectorEnv` (same-step autoreset)."""
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class FleetVecEnv(VecEnv):
        def __init__(self):
            super().__init__(
                venv.num_envs, venv.single_observation_space, venv.single_action_space
            )
            self._actions = None
            self._ret = np.zeros(venv.num_envs)
            self._len = np.zeros(venv.num_envs, dtype=int)
            self._t0 = time.perf_counter()
            self._seed = None

        def reset(self):
            obs, _ = venv.reset(seed=self._seed)
            self._seed = None
            return obs

        def seed(self, seed=None):
            self._seed = seed
            return [None if seed is None else seed + i for i in range(self.num_envs)]

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            obs, rewards, term, trunc, infos = venv.step(self._actions)
            self._ret += rewards
            self._len += 1
            out = []
            for f in range(self.num_envs):
                info = {}
                if term[f] or trunc[f]:
                    final = infos['final_info']
                    info = {k: v[f] for k, v in final.items() if not k.startswith('_')}
                    info['terminal_observation'] = infos['final_obs'][f]
                    info['TimeLimit.truncated'] = bool(trunc[f] and not term[f])
                    info['episode'] = {
                        'r': float(self._ret[f]),
                        'l': int(self._len[f]),
                        't': round(time.perf_counter() - self._t0, 3),
                    }
                    self._ret[f], self._len[f] = 0.0, 0
                out.append(info)
            return obs, rewards.astype(np.float32), term | trunc, out

        def close(self):
            pass

        def get_attr(self, attr_name, indices=None):
            return [getattr(venv, attr_name, None)] * len(self._get_indices(indices))

        def set_attr(self, attr_name, value, indices=None):
            pass

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [None] * len(self._get_indices(indices))

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._get_indices(indices))

    return FleetVecEnv()


def export_policy(model, vec_normalize, meta):
    """The :class:`MlpPolicy` of a trained PPO ``model`` and its VecNormalize statistics."""
    import torch

    layers = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    layers.append(model.policy.action_net)
    weights = [
        (
            m.weight.detach().cpu().numpy().astype(float),
            m.bias.detach().cpu().numpy().astype(float),
        )
        for m in layers
    ]
    rms = vec_normalize.obs_rms
    return MlpPolicy(
        weights,
        np.asarray(rms.mean, float),
        np.asarray(rms.var, float),
        vec_normalize.clip_obs,
        vec_normalize.epsilon,
        meta,
    )


def evaluate(policy, task, episodes=EVAL_EPISODES, seed=EVAL_SEED, robot=None, kernel='serial'):
    """Fly ``policy`` (numpy) on ``episodes`` seeded episodes of ``task`` in the environment;
    returns {'success_rate', 'wall_contacts', 'episodes', 'mean_time_s'}."""
    fleet = Fleet(task, episodes, robot=robot, kernel=kernel)
    for f in range(episodes):
        fleet.seed(f, seed + f)
    obs = np.stack([fleet.reset(f) for f in range(episodes)])
    done = np.zeros(episodes, dtype=bool)
    success = np.zeros(episodes, dtype=bool)
    contacts = np.zeros(episodes, dtype=bool)
    times = np.full(episodes, np.nan)
    while not done.all():
        actions = np.stack([policy.act(o) for o in obs])
        obs, _, term, trunc, infos = fleet.step(actions)
        for f in np.nonzero(~done & (term | trunc))[0]:
            done[f] = True
            success[f] = infos[f]['is_success']
            contacts[f] = infos[f]['wall_contact']
            times[f] = infos[f]['time_s']
    return {
        'episodes': episodes,
        'success_rate': float(success.mean()),
        'wall_contacts': int(contacts.sum()),
        'mean_time_s': float(np.nanmean(np.where(success, times, np.nan)))
        if success.any()
        else None,
    }


def train(task, steps, output, seed=0, n_envs=16, robot=None, progress=True, eval_episodes=None):
    """Train a policy for ``task`` for ``steps`` environment steps; returns the card (dict).

    Raises :class:`PilotError` for an unknown task, too few steps, or a missing extra.
    """
    check_task(task)
    if not (isinstance(steps, int) and steps >= 1):
        raise PilotError(f'--steps must be a whole number >= 1, received {steps!r}')
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import VecNormalize
    except ImportError as exc:
        raise PilotError(
            f"fish learn needs the learn extra ({exc.name} is missing): pip install -e '.[learn]'"
        ) from None
    torch.set_num_threads(1)
    robot = robot or PROTOTYPE
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    venv = FishVectorEnv(task, n_envs, robot=robot)
    env = VecNormalize(_sb3_vec_env(venv), norm_obs=True, norm_reward=True, gamma=0.99)
    env.seed(seed)
    rollout = min(PPO_SETTINGS['n_steps'], max(8, steps // n_envs))
    settings = dict(PPO_SETTINGS, n_steps=rollout)
    settings['batch_size'] = min(settings['batch_size'], rollout * n_envs)
    model = PPO(
        'MlpPolicy',
        env,
        seed=seed,
        device='cpu',
        verbose=0,
        policy_kwargs=dict(net_arch=list(NET_ARCH), activation_fn=torch.nn.Tanh),
        **settings,
    )
    rows = []
    bar = Progress(steps, f'learn {task}', enabled=progress, unit=' steps')

    class Curve(BaseCallback):
        def __init__(self):
            super().__init__()
            self.returns, self.successes = [], []

        def _on_step(self):
            for info in self.locals['infos']:
                if 'episode' in info:
                    self.returns.append(info['episode']['r'])
                    self.successes.append(bool(info.get('is_success')))
            bar.update(min(self.num_timesteps, steps))
            return True

        def _on_rollout_end(self):
            if self.returns:
                rows.append(
                    {
                        'steps': self.num_timesteps,
                        'episodes': len(self.returns),
                        'mean_return': float(np.mean(self.returns)),
                        'success_rate': float(np.mean(self.successes)),
                        'wall_time_s': round(time.perf_counter() - started, 2),
                    }
                )
            self.returns, self.successes = [], []

    model.learn(total_timesteps=steps, callback=Curve())
    bar.update(steps)
    trained_s = time.perf_counter() - started
    meta = {
        'task': task,
        'robot': robot.name,
        'body_length_m': float(sum(robot.lengths_m)),
        'seed': int(seed),
        'steps': int(model.num_timesteps),
    }
    policy = export_policy(model, env, meta)
    policy.save(output / 'policy.npz')
    n_eval = eval_episodes if eval_episodes is not None else EVAL_EPISODES
    final = evaluate(policy, task, n_eval, robot=robot) if n_eval else None
    card = {
        'task': task,
        'env_id': TASKS[task].env_id,
        'algorithm': 'PPO (stable-baselines3)',
        'seed': int(seed),
        'steps': int(model.num_timesteps),
        'n_envs': n_envs,
        'wall_time_s': round(time.perf_counter() - started, 1),
        'training_wall_time_s': round(trained_s, 1),
        'final_success_rate': None if final is None else final['success_rate'],
        'final_evaluation': final,
        'robot': robot.name,
        'camera': {
            'rate_hz': BUSY_CAMERA.rate,
            'noise_m': BUSY_CAMERA.noise_m,
            'noise_rad': BUSY_CAMERA.noise_rad,
            'delay_s': BUSY_CAMERA.delay_s,
        },
        'ppo': settings,
        'net_arch': list(NET_ARCH),
        'torch': torch.__version__,
    }
    (output / 'card.json').write_text(json.dumps(card, indent=2) + '\n')
    columns = ['steps', 'episodes', 'mean_return', 'success_rate', 'wall_time_s']
    write_csv(output / 'curve.csv', columns, [[r[k] for k in columns] for r in rows])
    try:
        plot_curve(rows, output / 'learning_curve.png', f'fish learn {task}: {steps} steps')
    except ImportError:
        pass
    return card


def plot_curve(rows, output, title):
    """Mean return and success rate per rollout against the environment steps."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    steps = [r['steps'] for r in rows]
    ax.plot(steps, [r['mean_return'] for r in rows], color='tab:blue', lw=1.0)
    ax.set_xlabel('environment steps')
    ax.set_ylabel('mean episode return', color='tab:blue')
    ax2 = ax.twinx()
    ax2.plot(steps, [100 * r['success_rate'] for r in rows], color='tab:green', lw=1.0)
    ax2.set_ylabel('episodes that succeeded (%)', color='tab:green')
    ax2.set_ylim(-2, 102)
    if not rows:
        ax.text(0.5, 0.5, 'no episode finished', ha='center', transform=ax.transAxes)
    return save_figure(fig, output, title=title)
