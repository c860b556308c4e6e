"""Mode velocity: the velocity map, its reachable set and inverse, the pilot's cmd_vel rules
on an injected clock, and the closed loop on the offline simulator (sim time throughout)."""

import math

import numpy as np
import pytest
import yaml

from fish_dynamics_sim.model import build_model
from fish_msgs_py.contract import YAW_SIGN_OF_POSITIVE_B
from fish_msgs_py.gait import GaitCommand
from fish_pilot.config import PilotConfig
from fish_pilot.errors import PilotError
from fish_pilot.offline import cmd_vel_requests, default_pilot, fly
from fish_pilot.pilot import Pilot
from fish_pilot.velocity import DEFAULT_MAP_PATH, VelocityMap, check_twist

VMAP = VelocityMap.load()


# --- the map ------------------------------------------------------------------------------
def test_the_shipped_map_names_the_command_that_made_it_and_obeys_the_sign_convention():
    head = DEFAULT_MAP_PATH.read_text().splitlines()[:3]
    assert any('fish velocity-map' in line for line in head if line.startswith('#'))
    zero = int(np.argmin(np.abs(VMAP.B)))
    assert VMAP.B[zero] == 0.0
    # straight at B = 0, faster with the frequency; a positive B turns clockwise (the
    # contract), and the mirror gait -B mirrors the turn at the same speed
    assert np.all(np.abs(VMAP.yaw_rate[:, zero]) < 1e-3)
    assert np.all(np.diff(VMAP.speed[:, zero]) > 0)
    right = VMAP.B > 0
    assert np.all(np.sign(VMAP.yaw_rate[:, right]) == YAW_SIGN_OF_POSITIVE_B)
    np.testing.assert_allclose(VMAP.yaw_rate, -VMAP.yaw_rate[:, ::-1], atol=2e-3)
    np.testing.assert_allclose(VMAP.speed, VMAP.speed[:, ::-1], atol=2e-3)


def test_the_shipped_map_is_what_the_sweep_gives_at_its_own_grid_points():
    from fish_pilot.velocity_build import build_map

    # three of its frequencies and offsets, swept again (the same model, the same run)
    f = VMAP.frequency[[0, 4, 8]]
    B = VMAP.B[[0, 4, 8]]
    fresh, _ = build_map(frequency=(f[0], f[-1], 3), B=(B[0], B[-1], 3))
    np.testing.assert_allclose(fresh.speed, VMAP.speed[np.ix_([0, 4, 8], [0, 4, 8])], atol=1e-5)
    np.testing.assert_allclose(
        fresh.yaw_rate, VMAP.yaw_rate[np.ix_([0, 4, 8], [0, 4, 8])], atol=1e-5
    )


def test_inverting_the_map_at_its_grid_points_gives_back_their_gaits():
    for i, f in enumerate(VMAP.frequency):
        for j, B in enumerate(VMAP.B):
            gait = VMAP.gait(VMAP.speed[i, j], VMAP.yaw_rate[i, j])
            assert gait['frequency'] == pytest.approx(f, abs=0.011)
            assert gait['B'] == pytest.approx(B, abs=0.026)
            assert (gait['M'], gait['R']) == (3.0, 1.0)
            GaitCommand.parse(yaml.safe_dump(gait)).resolve()  # a valid gait command


def _on_edge(vmap, n=400):
    """The reachable set's edge sampled densely (scaled coordinates), by hand."""
    a = vmap.polygon / vmap.scale
    b = np.roll(a, -1, axis=0)
    u = np.linspace(0.0, 1.0, n)[:, None, None]
    return (a + u * (b - a)).reshape(-1, 2)


def test_nearest_brings_a_command_outside_to_the_closest_reachable_point_brute_force():
    rng = np.random.default_rng(3)
    edge = _on_edge(VMAP)
    for _ in range(200):
        v, w = rng.uniform(-0.1, 0.4), rng.uniform(-0.6, 0.6)
        near = VMAP.nearest(v, w)
        p = np.array([v, w]) / VMAP.scale
        if not near.clamped:
            assert (near.speed, near.yaw_rate) == (v, w)
            continue
        got = math.dist(p, np.array([near.speed, near.yaw_rate]) / VMAP.scale)
        # no point of the edge, nor rest, is nearer (to the edge sampling's resolution)
        best = min(np.min(np.hypot(*(edge - p).T)), math.hypot(*p))
        assert got <= best + 1e-9
        assert got >= best - 2e-3


def test_inside_points_are_kept_and_rest_is_reachable():
    v = float(np.mean(VMAP.speed_range))
    assert VMAP.nearest(v, 0.0) == (VMAP.nearest(v, 0.0))
    near = VMAP.nearest(v, 0.0)
    assert (near.speed, near.yaw_rate, near.clamped, near.rest) == (v, 0.0, False, False)
    assert VMAP.nearest(0.0, 0.0).rest and not VMAP.nearest(0.0, 0.0).clamped
    backwards = VMAP.nearest(-0.2, 0.0)  # a fish cannot swim backwards: rest, said
    assert backwards.rest and backwards.clamped


def test_a_twist_with_a_nan_is_refused_naming_it_and_sideways_components_are_ignored():
    with pytest.raises(PilotError, match=r'angular\.z=nan is not finite'):
        check_twist((0.1, 0.0, 0.0), (0.0, 0.0, math.nan))
    with pytest.raises(PilotError, match=r'linear\.y=inf'):
        check_twist((0.1, math.inf, 0.0), (0.0, 0.0, 0.0))
    assert check_twist((0.1, 0.2, 0.0), (0.3, 0.0, -0.1)) == (
        0.1,
        -0.1,
        ('linear.y', 'angular.x'),
    )


# --- the pilot's rules, on an injected clock ----------------------------------------------
def _swimming_pilot(**settings):
    """A pilot that has seen a fish swim straight along +x at 0.1 m/s for 2 s (30 Hz)."""
    pilot = default_pilot(**settings)
    for k in range(61):
        t = k / 30.0
        pilot.add_pose(t, 1.0 + 0.1 * t, 1.0, 0.0)
    return pilot, 2.0


def test_cmd_vel_sends_the_maps_gait_and_a_timeout_sends_the_fish_to_rest():
    pilot, now = _swimming_pilot()
    pilot.command_velocity(0.1, 0.0, now)
    text = pilot.step(now)
    sent = GaitCommand.parse(text).resolve()
    expected = VMAP.gait(0.1, 0.0)
    assert (sent.frequency, sent.B, sent.M) == (expected['frequency'], expected['B'], 3.0)
    assert pilot.state(now)['mode'] == 'velocity'
    # the timeout counts on the clock it is given: 0.5 s later it still swims ...
    for k in range(1, 16):
        t = now + k / 30.0
        pilot.add_pose(t, 1.2 + 0.1 * (t - now), 1.0, 0.0)
        pilot.step(t)
    assert pilot.status == 'swimming'
    # ... and past 0.5 s without a command the stationary gait goes out at once
    t = now + 0.5 + 1 / 30.0
    pilot.add_pose(t, 1.25, 1.0, 0.0)
    rest = GaitCommand.parse(pilot.step(t)).resolve()
    assert rest.M == 0.0
    assert pilot.status == 'timeout' and 'cmd_vel_timeout 0.5 s' in pilot.reason
    # a new command swims again
    pilot.command_velocity(0.1, 0.0, t + 0.01)
    assert pilot.status == 'swimming'


def test_a_refused_command_keeps_the_last_good_one_and_its_timeout():
    pilot, now = _swimming_pilot()
    pilot.command_velocity(0.1, 0.05, now)
    with pytest.raises(PilotError, match='must be finite'):
        pilot.command_velocity(math.nan, 0.0, now + 0.1)
    state = pilot.state(now + 0.1)['velocity']
    assert state['commanded'] == [0.1, 0.05]
    assert state['refused'] == 1 and 'finite' in state['refusal']
    assert state['age_s'] == pytest.approx(0.1)


def test_ignored_components_are_said_once():
    pilot, now = _swimming_pilot()
    assert pilot.command_velocity(0.1, 0.0, now, ignored=('linear.y',)) == ['linear.y']
    note = pilot.state(now)['velocity']['note']
    assert 'ignored linear.y' in note and 'said once' in note
    assert pilot.command_velocity(0.1, 0.0, now + 0.1, ignored=('linear.y',)) == []
    assert pilot.command_velocity(0.1, 0.0, now + 0.2, ignored=('angular.x',)) == ['angular.x']
    assert pilot.state(now)['velocity']['ignored'] == ['angular.x', 'linear.y']


def test_outside_the_reachable_set_the_nearest_point_is_swum_and_said():
    pilot, now = _swimming_pilot()
    pilot.command_velocity(0.5, 0.0, now)  # faster than the fish can swim
    text = pilot.step(now)
    top = VMAP.nearest(0.5, 0.0)
    assert top.clamped and top.speed == pytest.approx(VMAP.speed_range[1], rel=1e-6)
    assert GaitCommand.parse(text).resolve().frequency == pytest.approx(VMAP.frequency[-1])
    state = pilot.state(now)
    assert state['velocity']['clamped'] is True
    assert 'outside the reachable set' in state['reason'] and '0.500 m/s' in state['reason']


def test_a_goal_takes_over_from_cmd_vel_and_cmd_vel_from_a_goal_said_on_the_state():
    pilot, now = _swimming_pilot()
    pilot.request('goto 2.5 1.5', now)
    pilot.command_velocity(0.1, 0.0, now + 0.1)
    assert pilot.mode == 'velocity' and pilot.goal is None
    assert pilot.state(now)['switch'] == 'cmd_vel took over from goto'
    pilot.request('path 2 1 2.5 1.5', now + 0.2)
    assert pilot.mode == 'path'
    state = pilot.state(now + 0.2)
    assert state['switch'] == 'path took over from velocity'
    assert state['velocity']['commanded'] is None


# --- the closed loop on the simulator -----------------------------------------------------
#: (start s, (speed m/s, yaw rate rad/s)): steps inside the reachable set, 10 s each.
STEPS = [(0.0, (0.15, 0.0)), (10.0, (0.10, 0.10)), (20.0, (0.22, -0.2)), (30.0, (0.06, 0.05))]
DURATION = 40.0


@pytest.fixture(scope='module')
def steps_flight():
    """40 s of teleop-like commands (10 Hz) in open water: a tank too big to reach."""
    pilot = Pilot(PilotConfig(), tank=(60.0, 60.0))
    model = build_model({'walls': 0.0})
    return fly(pilot, cmd_vel_requests(STEPS, DURATION), DURATION, model=model, pose=(30, 30, 0))


def _per_cycle_truth(result, t0, t1):
    """(times, speed, yaw rate) of the simulated fish over each period centred at the
    times, from its centre of mass and head yaw (the period of the gait in force)."""
    traj = result.trajectory
    t, cm = traj.t, traj.cm[0]
    heading = np.unwrap(traj.head_pose()[0][:, 2])
    stamps = np.array([c[0] for c in result.commands])
    freqs = np.array([yaml.safe_load(c[1]).get('frequency', 1.0) for c in result.commands])
    grid = np.arange(t0, t1, 0.02)
    period = 1.0 / freqs[np.clip(np.searchsorted(stamps, grid, side='right') - 1, 0, None)]
    lo, hi = grid - period / 2, grid + period / 2
    keep = (lo >= t0) & (hi <= t1)
    grid, period, lo, hi = grid[keep], period[keep], lo[keep], hi[keep]
    dx = np.interp(hi, t, cm[:, 0]) - np.interp(lo, t, cm[:, 0])
    dy = np.interp(hi, t, cm[:, 1]) - np.interp(lo, t, cm[:, 1])
    turn = np.interp(hi, t, heading) - np.interp(lo, t, heading)
    return grid, np.hypot(dx, dy) / period, turn / period, period


@pytest.mark.parametrize('k', range(len(STEPS)))
def test_each_step_settles_within_3_periods_to_10_percent_of_the_reachable_range(steps_flight, k):
    t0, (v, w) = STEPS[k]
    t1 = STEPS[k + 1][0] if k + 1 < len(STEPS) else DURATION
    assert not VMAP.nearest(v, w).clamped  # inside the reachable set
    band_v = 0.1 * np.ptp(VMAP.speed)
    band_w = 0.1 * np.ptp(VMAP.yaw_rate)
    grid, speed, yaw, period = _per_cycle_truth(steps_flight, t0, t1)
    ok = (np.abs(speed - v) <= band_v) & (np.abs(yaw - w) <= band_w)
    # settled: from some time on, every per-cycle measure is in the band; that time (the
    # end of the last period out of it) is within 3 periods of the step
    bad = np.flatnonzero(~ok)
    settled_at = (grid[bad[-1]] + period[bad[-1]] / 2) if bad.size else t0
    assert settled_at - t0 <= 3 * period[-1], (settled_at - t0, period[-1])
    # the steady state, the last 3 periods: within the band (the settling says so already
    # for each cycle; the mean too, by a wide margin)
    last = grid > t1 - 3 * period[-1]
    assert abs(speed[last].mean() - v) <= band_v / 2
    assert abs(yaw[last].mean() - w) <= band_w / 2


def test_without_cmd_vel_the_fish_comes_to_rest_in_the_simulator():
    pilot = Pilot(PilotConfig(), tank=(60.0, 60.0))
    model = build_model({'walls': 0.0})
    # 6 s of commands, then none (the key released): 14 s more
    result = fly(
        pilot,
        cmd_vel_requests([(0.0, (0.15, 0.0)), (6.0, None)], 20.0),
        20.0,
        model=model,
        pose=(30, 30, 0),
    )
    timeouts = result.status_times('timeout')
    assert len(timeouts) == 1
    assert 6.0 < timeouts[0] <= 6.0 + 0.5 + 0.1  # the last command + cmd_vel_timeout
    last_gait = GaitCommand.parse(result.commands[-1][1]).resolve()
    assert last_gait.M == 0.0 and result.commands[-1][0] == pytest.approx(timeouts[0])
    traj = result.trajectory
    speed = np.hypot(*traj.cm_velocity[0].T)
    end = traj.t > 18.0
    assert speed[traj.t < 6.0].max() > 0.1
    assert speed[end].max() < 0.01  # at rest: the drag took its speed


def test_the_fence_overrides_cmd_vel_near_a_wall_and_says_so():
    # the prototype's tank (3 x 2 m, 0.5 m margin), full speed at the +x wall
    pilot = default_pilot()
    result = fly(pilot, cmd_vel_requests([(0.0, (0.25, 0.0))], 25.0), 25.0, pose=(1.5, 1.0, 0.0))
    fenced = [s for _, s in result.states if s['status'] == 'fence']
    assert fenced, 'the fence never tripped'
    assert all(s['reason'].startswith('the fence overrides cmd_vel') for s in fenced)
    assert all(s['mode'] == 'velocity' for _, s in result.states)
    X, Y = result.trajectory.link_positions()
    assert result.trajectory.wall_contacts[0] == 0
    assert X[0].min() > 0.2 and X[0].max() < 2.8  # the head never neared a wall
