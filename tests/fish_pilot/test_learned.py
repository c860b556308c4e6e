"""The learned controller in the pilot core: its observation, its action mapping, its policy
file's refusals, and the safety rules it cannot override (no torch, no gymnasium)."""

import math

import numpy as np
import pytest
import yaml

from fish_pilot.errors import PilotError
from fish_pilot.estimator import Estimate
from fish_pilot.geometry import Tank
from fish_pilot.learned import (
    ACTION_LIMITS,
    OBSERVATION_SIZE,
    MlpPolicy,
    action_to_command,
    command_to_action,
    load_policy,
    observation,
)
from fish_pilot.offline import Camera, default_pilot, flight_metrics, fly
from fish_pilot.pilot import AT_REST, STOP_COMMAND


def _constant_policy(command, meta=None, hidden=8):
    """A policy whose every output is the action of ``command`` (zero weights, that bias)."""
    action = command_to_action(command)
    weights = [
        (np.zeros((hidden, OBSERVATION_SIZE)), np.zeros(hidden)),
        (np.zeros((4, hidden)), action),
    ]
    meta = {'task': 'goto', 'robot': 'prototype', 'body_length_m': _body(), **(meta or {})}
    return MlpPolicy(weights, np.zeros(OBSERVATION_SIZE), np.ones(OBSERVATION_SIZE), meta=meta)


def _body():
    from fish_msgs_py.robot import PROTOTYPE

    return float(sum(PROTOTYPE.lengths_m))


def test_the_action_ends_and_middle_map_onto_the_limits_derived_by_hand():
    low = action_to_command([-1, -1, -1, -1])
    assert (low['B'], low['M'], low['frequency'], low['R']) == (-5.0, 1.0, 0.4, 0.333)
    mid = action_to_command([0, 0, 0, 0])
    # the middle of -5..5, 1..5 and 0.4..2.0; R on a log scale: sqrt(1/3 * 3) = 1
    assert (mid['B'], mid['M'], mid['frequency'], mid['R']) == (0.0, 3.0, 1.2, 1.0)
    high = action_to_command([7, 7, 7, 7])  # clipped to 1
    assert (high['B'], high['M'], high['frequency'], high['R']) == (5.0, 5.0, 2.0, 3.0)
    assert action_to_command([0, math.nan, 0, 0]) is None
    assert action_to_command([0, 0, 0]) is None
    assert list(ACTION_LIMITS) == ['B', 'M', 'frequency', 'R']


def test_the_observation_puts_the_goal_in_the_fish_frame():
    tank = Tank(3.0, 2.0, margin=0.5)
    gait = {'B': 2.5, 'M': 3.0, 'frequency': 1.0, 'R': math.e}
    east = Estimate(0.0, 1.0, 1.0, 0.0, 0.1, 0.0, 0.0, 0.0, True)
    obs = observation(east, 0.0, (2.0, 1.0), None, gait, tank)
    # heading +x, goal 1 m ahead: no error, target (1, 0), 0.1 m/s forward = 0.5 of 0.2
    assert obs[:8] == pytest.approx([1, 0, 1, 0, 0, 0.5, 0, 0], abs=1e-6)
    # (1, 1) in a 3 x 2 tank: x at a third of the way from -1 to 1, y in the middle
    assert obs[8:10] == pytest.approx([2 / 3 - 1, 0.0], abs=1e-6)
    assert obs[12:] == pytest.approx([0.5, 0.6, 0.5, 1.0], abs=1e-6)
    north = Estimate(0.0, 1.0, 1.0, math.pi / 2, 0.0, 0.1, 0.0, 0.0, True)
    obs = observation(north, 0.0, (2.0, 1.0), 0.25, gait, tank)
    # heading +y, the goal due east: 1 m to the right (left -1), the error -90 deg
    assert obs[:5] == pytest.approx([0, -1, 0, -1, 0.25], abs=1e-6)
    far = observation(east, 0.0, (11.0, 1.0), None, gait, tank)
    assert far[2:4] == pytest.approx([3.0, 0.0])  # clipped to 3 m along its bearing


def test_the_numpy_forward_pass_is_tanh_layers_then_linear_computed_by_hand(tmp_path):
    W0 = np.arange(2 * OBSERVATION_SIZE, dtype=float).reshape(2, OBSERVATION_SIZE) / 100
    W1 = np.array([[1.0, -1.0], [0.5, 0.5], [0.0, 2.0], [-1.0, 0.0]])
    mean, var = np.full(OBSERVATION_SIZE, 0.5), np.full(OBSERVATION_SIZE, 4.0)
    p = MlpPolicy([(W0, np.zeros(2)), (W1, np.ones(4))], mean, var, obs_clip=10, epsilon=0.0)
    obs = np.full(OBSERVATION_SIZE, 2.5)  # (2.5 - 0.5) / 2 = 1 everywhere
    h = np.tanh(W0.sum(axis=1))
    expected = W1 @ h + 1.0
    assert p.act(obs) == pytest.approx(expected)
    path = p.save(tmp_path / 'p.npz')
    with pytest.raises(PilotError, match='unknown task None'):
        load_policy(path)  # no meta: no task
    q = MlpPolicy(p.weights, mean, var, 10, 0.0, {'task': 'goto'})
    loaded = load_policy(q.save(tmp_path / 'q.npz'))
    assert loaded.act(obs) == pytest.approx(expected)


def test_a_policy_for_another_observation_size_is_refused_with_both_shapes(tmp_path):
    bad = MlpPolicy(
        [(np.zeros((4, 20)), np.zeros(4))], np.zeros(20), np.ones(20), meta={'task': 'goto'}
    )
    path = bad.save(tmp_path / 'bad.npz')
    with pytest.raises(
        PilotError, match=r'maps 20 observations to 4 actions; this pilot gives 16'
    ):
        default_pilot(controller='learned', policy_file=str(path))


def test_a_policy_for_another_robot_or_task_or_no_file_is_refused(tmp_path):
    other = _constant_policy(
        AT_REST.as_dict() | {'M': 3.0}, {'robot': 'eel', 'body_length_m': 1.2}
    )
    path = other.save(tmp_path / 'eel.npz')
    with pytest.raises(PilotError, match=r"trained for robot 'eel' \(1.200 m long\); this pilot"):
        default_pilot(controller='learned', policy_file=str(path))
    task = _constant_policy(AT_REST.as_dict() | {'M': 3.0}, {'task': 'dance'})
    with pytest.raises(PilotError, match=r"unknown task 'dance'; known: goto, heading, path"):
        default_pilot(controller='learned', policy_file=str(task.save(tmp_path / 't.npz')))
    with pytest.raises(PilotError, match='cannot read it as a policy.npz'):
        default_pilot(controller='learned', policy_file=str(tmp_path / 'missing.npz'))
    (tmp_path / 'junk.npz').write_bytes(b'not a zip')
    with pytest.raises(PilotError, match='cannot read it as a policy.npz'):
        default_pilot(controller='learned', policy_file=str(tmp_path / 'junk.npz'))
    with pytest.raises(PilotError, match='controller must be one of los, learned'):
        default_pilot(controller='neural')


CRUISE = {'B': 0.0, 'M': 4.0, 'frequency': 1.5, 'R': 1.0}


@pytest.fixture(scope='module')
def wall_run(tmp_path_factory):
    """A policy that only ever swims straight on, flown at the near wall."""
    path = _constant_policy(CRUISE).save(tmp_path_factory.mktemp('p') / 'straight.npz')
    pilot = default_pilot(controller='learned', policy_file=str(path))
    camera = Camera(noise_m=0.002, noise_rad=0.05, delay_s=0.1, seed=1)
    return fly(pilot, [(0.0, 'heading 0')], 40.0, camera=camera, pose=(1.5, 1.0, 0.0))


def test_the_fence_overrides_a_policy_that_would_swim_into_the_wall(wall_run):
    result = wall_run
    m = flight_metrics(result)
    assert m['fence_events'] >= 1
    assert m['wall_contacts'] == 0
    commands = [yaml.safe_load(text) for _, text in result.commands]
    policy = [c for c in commands if c.get('motion') == 'cruising_straight' and c.get('M') == 4.0]
    assert policy, 'the policy never steered'
    assert all(c['B'] == 0.0 and c['frequency'] == 1.5 for c in policy)
    # under the fence the heading controller steers (its B, at the cruise amplitude 3)
    fence_times = result.status_times('fence')
    assert any(
        t >= fence_times[0] and c != {'motion': 'cruising_straight', **CRUISE}
        for (t, _), c in zip(result.commands, commands, strict=True)
    )
    # the fish's head never went closer to the wall than the skin of its own body allows
    assert m['min_link_clearance_m'] > 0


def test_a_lost_pose_and_the_goal_timeout_stop_a_learned_pilot(tmp_path):
    path = _constant_policy(CRUISE).save(tmp_path / 'straight.npz')
    pilot = default_pilot(controller='learned', policy_file=str(path), goal_timeout=12.0)
    camera = Camera(occlusions=[(5.0, 7.0)])
    result = fly(pilot, [(0.0, 'goto 0.6 0.6')], 14.0, camera=camera, pose=(2.2, 1.4, 0.0))
    lost = result.status_times('lost_pose')
    assert lost and 5.0 < lost[0] < 7.0
    texts = [(t, yaml.safe_load(c)) for t, c in result.commands]
    # the first command after the loss is the stationary gait, the policy's come back after
    after = [c for t, c in texts if t >= lost[0]]
    assert after[0] == STOP_COMMAND
    assert any(c.get('M') == 4.0 for t, c in texts if t > 7.0)
    assert result.pilot.status == 'failed'
    assert texts[-1][1] == STOP_COMMAND and texts[-1][0] >= 12.0


def test_non_finite_policy_outputs_hold_the_last_gait_and_say_so(tmp_path):
    path = _constant_policy(CRUISE).save(tmp_path / 'straight.npz')
    pilot = default_pilot(controller='learned', policy_file=str(path))

    class Broken:
        calls = 0

        def act(self, obs):
            Broken.calls += 1
            good = command_to_action({'B': 0.0, 'M': 4.0, 'frequency': 1.5, 'R': 1.0})
            return good if Broken.calls <= 3 else np.full(4, np.nan)

    pilot.policy = Broken()
    result = fly(pilot, [(0.0, 'heading 0')], 6.0, pose=(1.0, 1.0, 0.0))
    assert pilot.policy_faults > 0
    assert 'non-finite action' in pilot.reason and 'holding the last safe gait' in pilot.reason
    # one command from the policy (three equal actions: one sent), then nothing more
    assert len(result.commands) == 1
    assert yaml.safe_load(result.commands[0][1])['M'] == 4.0
    assert result.states[-1][1]['policy_faults'] == pilot.policy_faults


def test_a_training_pilot_returns_the_mapping_of_the_text_the_node_would_publish():
    from fish_pilot.config import PilotConfig
    from fish_pilot.pilot import Pilot

    config = PilotConfig().replace(controller='learned')
    pilots = [Pilot(config, external_policy=True, text_commands=t) for t in (True, False)]
    rng = np.random.default_rng(1)
    sent = []
    for pilot in pilots:
        pilot.request('goto 2.2 1.3', 0.0)
    for k in range(1, 240):  # 8 s of a fish at rest at 30 Hz, an action every 8 frames
        now = k / 30.0
        action = rng.uniform(-1, 1, 4)
        out = []
        for pilot in pilots:
            pilot.add_pose(now, 1.0, 1.0, 0.3)
            stepped = pilot.step(now)
            acted = pilot.apply_action(action, now) if k % 8 == 0 else None
            out.append((stepped, acted))
        (text_step, text_act), (map_step, map_act) = out
        for text, mapping in ((text_step, map_step), (text_act, map_act)):
            assert (text is None) == (mapping is None)
            if text is not None:
                assert isinstance(text, str) and isinstance(mapping, dict)
                assert yaml.safe_load(text) == mapping
                sent.append(mapping)
        assert pilots[0].gait == pilots[1].gait
    assert len(sent) >= 20  # the actions went out as commands
