"""The learned pilot's gymnasium environments: the checker, seeds, the vectorised env
against single ones, and a short training run whose policy the pilot core flies."""

import json

import numpy as np
import pytest

gym = pytest.importorskip('gymnasium', reason='the learned pilot needs the learn extra')

from gymnasium.utils.env_checker import check_env  # noqa: E402

import fish_learn  # noqa: E402, F401  (registers the environments)
from fish_learn.envs import (  # noqa: E402
    FRAMES_PER_ACTION,
    FishGoto,
    FishHeading,
    FishPath,
    FishVectorEnv,
    sample_episode,
)
from fish_pilot.errors import PilotError  # noqa: E402
from fish_pilot.learned import ACTION_LIMITS, OBSERVATION_SIZE  # noqa: E402
from fish_pilot.offline import default_pilot, fly  # noqa: E402


@pytest.mark.parametrize('cls', [FishGoto, FishHeading, FishPath])
def test_each_environment_passes_gymnasiums_checker(cls):
    env = cls()
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (OBSERVATION_SIZE,) and np.all(np.isfinite(obs))


def test_the_environments_are_registered():
    for env_id in ('FishGoto-v0', 'FishHeading-v0', 'FishPath-v0'):
        env = gym.make(env_id)
        assert env.observation_space.shape == (OBSERVATION_SIZE,)
        assert env.action_space.shape == (len(ACTION_LIMITS),)
        venv = gym.make_vec(env_id, num_envs=2, vectorization_mode='vector_entry_point')
        assert venv.unwrapped.fleet.task.env_id == env_id and venv.num_envs == 2


def test_an_unknown_task_is_refused_naming_the_known_ones():
    with pytest.raises(PilotError, match=r"unknown task 'dance'; known: goto, heading, path"):
        FishVectorEnv('dance', 2)


def test_episodes_start_inside_the_margin_and_goals_are_half_a_metre_away():
    tank = default_pilot().tank
    for seed in range(50):
        pose, request = sample_episode('goto', np.random.default_rng(seed), tank)
        words = request.split()
        goal = (float(words[1]), float(words[2]))
        assert words[0] == 'goto'
        assert tank.why_not(goal, 'goal') is None
        assert min(pose[0], pose[1], 3.0 - pose[0], 2.0 - pose[1]) >= 0.55 - 1e-9
        assert np.hypot(goal[0] - pose[0], goal[1] - pose[1]) >= 0.5


def _roll(env, actions):
    out = []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append((obs, r))
        if term or trunc:
            obs, _ = env.reset()
            out.append((obs, 0.0))
    return out


def test_the_same_seed_gives_the_same_episode_and_another_seed_another():
    actions = np.random.default_rng(0).uniform(-1, 1, (6, 4))
    a, b, c = FishGoto(), FishGoto(), FishGoto()
    a.reset(seed=7)
    b.reset(seed=7)
    c.reset(seed=8)
    ra, rb, rc = _roll(a, actions), _roll(b, actions), _roll(c, actions)
    assert all(np.array_equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(ra, rb, strict=True))
    assert not np.array_equal(ra[-1][0], rc[-1][0])


def test_the_vectorised_env_matches_single_envs_step_for_step_through_autoresets():
    n, steps = 3, 12
    # 1.2 s episodes: every fish is truncated and reset (same step) within the 12 steps
    venv = FishVectorEnv('goto', n, episode_s=1.2)
    singles = [FishGoto(episode_s=1.2) for _ in range(n)]
    obs, _ = venv.reset(seed=20)
    first = np.stack([e.reset(seed=20 + i)[0] for i, e in enumerate(singles)])
    assert np.array_equal(obs, first)
    rng = np.random.default_rng(3)
    resets = 0
    for _ in range(steps):
        actions = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
        obs, rewards, term, trunc, infos = venv.step(actions)
        for i, env in enumerate(singles):
            o, r, te, tr, _ = env.step(actions[i])
            assert (te, tr) == (term[i], trunc[i])
            assert r == rewards[i]
            if te or tr:
                resets += 1
                assert np.array_equal(infos['final_obs'][i], o)
                o, _ = env.reset()
            assert np.array_equal(obs[i], o), f'fish {i} differs'
    assert resets >= n
    # a step is FRAMES_PER_ACTION camera frames of 33 ms: 1.2 s is 5 steps (4.5 rounded up)
    assert venv.fleet.max_steps == 5 and FRAMES_PER_ACTION * 0.033 * 4 < 1.2


def _train(tmp_path):
    pytest.importorskip('stable_baselines3', reason='training needs the learn extra')
    torch = pytest.importorskip('torch', reason='training needs the learn extra (torch)')
    torch.set_num_threads(1)
    from fish_learn.train import train

    return train('goto', 2048, tmp_path, seed=0, n_envs=8, progress=False, eval_episodes=3)


@pytest.fixture(scope='module')
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp('learn')
    return out, _train(out)


def test_a_short_training_run_writes_a_policy_the_pilot_flies(trained):
    out, card = trained
    for name in ('policy.npz', 'card.json', 'curve.csv', 'learning_curve.png'):
        assert (out / name).is_file(), name
    on_disk = json.loads((out / 'card.json').read_text())
    assert on_disk['task'] == 'goto' and on_disk['steps'] >= 2048 and on_disk['seed'] == 0
    assert 0.0 <= on_disk['final_success_rate'] <= 1.0 and on_disk['wall_time_s'] > 0
    lines = (out / 'curve.csv').read_text().splitlines()
    assert lines[0] == 'steps,episodes,mean_return,success_rate,wall_time_s'
    steps = [int(line.split(',')[0]) for line in lines[1:]]
    assert steps == sorted(steps) and steps[-1] <= on_disk['steps']
    pilot = default_pilot(controller='learned', policy_file=str(out / 'policy.npz'))
    result = fly(pilot, [(0.0, 'goto 2.2 1.3')], 12.0, pose=(0.8, 0.7, 0.0))
    import yaml

    sent = [yaml.safe_load(text) for _, text in result.commands]
    learned = [c for c in sent if c.get('motion') == 'cruising_straight' and 'R' in c]
    assert learned, 'the policy sent no command'
    for c in learned:
        for name, (lo, hi) in ACTION_LIMITS.items():
            assert lo - 1e-3 <= c[name] <= hi + 1e-3, (name, c)
    # at the pilot's 4 Hz rate: never two commands within 0.25 s
    times = [t for t, _ in result.commands]
    assert min(np.diff(times)) >= 0.25 - 1e-9


def test_the_numpy_forward_pass_equals_torchs_on_the_same_weights(tmp_path):
    pytest.importorskip('stable_baselines3', reason='training needs the learn extra')
    torch = pytest.importorskip('torch', reason='training needs the learn extra (torch)')
    torch.set_num_threads(1)
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from fish_learn.train import NET_ARCH, _sb3_vec_env, export_policy

    env = VecNormalize(_sb3_vec_env(FishVectorEnv('goto', 2)), norm_obs=True)
    model = PPO(
        'MlpPolicy',
        env,
        seed=5,
        device='cpu',
        n_steps=8,
        batch_size=16,
        policy_kwargs=dict(net_arch=list(NET_ARCH), activation_fn=torch.nn.Tanh),
    )
    rng = np.random.default_rng(1)
    # statistics that are not the identity, so that the normalisation is checked too
    env.obs_rms.mean = rng.normal(0, 1, OBSERVATION_SIZE)
    env.obs_rms.var = rng.uniform(0.1, 3.0, OBSERVATION_SIZE)
    policy = export_policy(model, env, {'task': 'goto'})
    obs = rng.normal(0, 2, (50, OBSERVATION_SIZE)).astype(np.float32)
    with torch.no_grad():
        z = torch.as_tensor(env.normalize_obs(obs))
        mean = model.policy.get_distribution(z).distribution.mean.numpy()
    ours = np.stack([policy.act(o) for o in obs])
    assert np.allclose(ours, mean, atol=1e-5), np.abs(ours - mean).max()
    assert np.std(mean) > 1e-3  # the outputs differ between observations


def test_fish_learn_refuses_an_unknown_task_in_one_line(tmp_path, capsys):
    from fish_bringup.cli import main

    code = main(['learn', 'dance', '--steps', '10', '-o', str(tmp_path / 'x')])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err == "fish: unknown task 'dance'; known: goto, heading, path"
    assert not (tmp_path / 'x').exists()
