"""End to end: the pilot core in the loop of the real offline simulator (a few seconds each)."""

import math

import numpy as np
import pytest

from fish_msgs_py.gait import GaitCommand
from fish_pilot.offline import Camera, default_pilot, fly, per_cycle

GOAL = (2.0, 1.2)


@pytest.fixture(scope='module')
def goto_flight():
    """40 s of `goto 2.0 1.2` from (1.0, 1.0), facing away from the goal (yaw pi)."""
    pilot = default_pilot()
    return fly(pilot, [(0.0, f'goto {GOAL[0]} {GOAL[1]}')], 40.0, pose=(1.0, 1.0, math.pi))


def test_a_goto_in_the_simulator_reaches_the_goal(goto_flight):
    r = goto_flight
    cfg = r.pilot.config
    reached = r.status_times('reached')
    assert reached, [s['status'] for _, s in r.states[::30]]
    assert reached[0] < 40.0
    # the pilot judged on its per-cycle position; the true head is there too, within the
    # tolerance and the head's sideways swing (a few cm)
    head = r.trajectory.head_pose()[0]
    i = int(np.searchsorted(r.trajectory.t, reached[0]))
    assert math.dist(head[i, :2], GOAL) < cfg.goal_tolerance + 0.05
    # it stopped there: the last command is the stationary gait, and it stayed near the goal
    assert GaitCommand.parse(r.commands[-1][1]).resolve().M == 0.0
    assert math.dist(head[-1, :2], GOAL) < 2 * cfg.goal_tolerance
    assert r.states[-1][1]['status'] == 'reached'


def test_every_command_the_pilot_sent_is_a_valid_gait_command(goto_flight):
    r = goto_flight
    assert len(r.commands) >= 3
    for _, text in r.commands:
        gait = GaitCommand.parse(text).resolve()
        assert math.isfinite(gait.B) and gait.M >= 0
    times = [t for t, _ in r.commands]
    assert min(np.diff(times)) >= 1.0 / r.pilot.config.command_rate - 1e-9


def test_a_real_swimming_fish_is_never_taken_for_a_jump(goto_flight):
    r = goto_flight
    assert r.states[-1][1]['poses_dropped'] == 0
    head = r.trajectory.head_pose()[0]
    assert np.isfinite(head).all()
    assert (head[:, 0] > 0).all() and (head[:, 0] < 3.0).all()
    assert (head[:, 1] > 0).all() and (head[:, 1] < 2.0).all()


def test_an_occluded_fish_goes_safe_and_the_goto_resumes_in_the_simulator():
    pilot = default_pilot()
    cfg = pilot.config
    r = fly(
        pilot,
        [(0.0, 'goto 2.2 1.0')],
        25.0,
        pose=(0.8, 1.0, 0.0),
        camera=Camera(occlusions=[(5.0, 8.0)]),
    )
    frame = float(np.median(np.diff(r.t)))
    seen = np.isfinite(r.seen[:, 0])
    last_seen = r.t[seen & (r.t < 6.0)][-1]
    back = r.t[seen & (r.t > 6.0)][0]
    lost = r.status_times('lost_pose')
    assert lost
    assert last_seen + cfg.pose_timeout < lost[0] <= last_seen + cfg.pose_timeout + frame + 1e-9
    stops = [
        t
        for t, text in r.commands
        if last_seen < t < back and GaitCommand.parse(text).resolve().M == 0.0
    ]
    assert stops and stops[0] <= last_seen + cfg.pose_timeout + 1 / cfg.command_rate + frame
    resumed = [t for t in r.status_times('swimming') if t > back]
    assert resumed and resumed[0] <= back + 1.0 / cfg.cruise_frequency + 2 * frame
    assert r.status_times('reached'), 'the goto did not finish after the occlusion'


def test_in_a_cross_current_integral_los_holds_the_line_and_plain_los_drifts_downstream():
    """The full simulator in a 2 cm/s current across the line (+y), a camera 50 ms late with
    2 mm of noise. Plain LOS settles where the heading to the look-ahead point cancels the
    drift, Delta tan(asin(Vc / U)) downstream (about 0.25 m at U = 0.13 m/s; the 1.7 m line
    is too short to get all of it); integral LOS crabs into the current instead."""
    from fish_dynamics_sim.model import FishModel, Fluid

    model = FishModel(fluid=Fluid(current_m_s=(0.0, 0.02)))
    offsets = {}
    for sigma in (8.0, 0.0):
        r = fly(
            default_pilot(los_sigma=sigma),
            [(0.0, 'path 0.6 1.0 2.3 1.0')],
            25.0,
            model=model,
            pose=(0.6, 1.0, 0.0),
            camera=Camera(delay_s=0.05, noise_m=0.002),
        )
        reached = r.status_times('reached')
        assert reached, sigma
        t = r.trajectory.t
        pc = per_cycle(t, r.trajectory.head_pose()[0][:, :2], 1.0)
        # from half a metre along the line to its end, one tail-beat average
        keep = (pc[:, 0] >= 1.1) & (t <= reached[0])
        offsets[sigma] = pc[keep, 1] - 1.0
        crab = [s['los_integral_m'] for _, s in r.states if s['status'] == 'swimming']
        if sigma:
            assert max(crab) > 0.1  # into the current: steering as if further left
        else:
            assert max(np.abs(crab)) == 0.0
    rms = {s: float(np.sqrt(np.mean(e**2))) for s, e in offsets.items()}
    assert rms[8.0] < 0.05, rms
    assert np.mean(offsets[0.0]) > 0.08, rms  # downstream, as the closed form says
    assert rms[0.0] > 2.0 * rms[8.0], rms


LAP = [(0.7, 0.6), (2.3, 0.6), (2.3, 1.4), (0.7, 1.4)]  # 1.6 x 0.8 m, the tank centred


@pytest.mark.parametrize(
    'camera',
    [
        Camera(),
        # what a busy machine gives the live loop: frames at half the rate, 150 ms late, noisy
        Camera(rate=15.0, delay_s=0.15, noise_m=0.003, noise_rad=0.02, seed=1),
    ],
    ids=['clean', 'late_noisy'],
)
def test_a_looped_rectangle_is_lapped_through_every_corner_inside_the_walls(camera):
    """The live lap (tests/system/test_closed_loop.py, `make long`) in the offline loop,
    where its time is the simulator's and so can be bounded: one lap within 120 s."""
    pilot = default_pilot()
    text = 'path ' + ' '.join(f'{x} {y}' for x, y in LAP) + ' loop'
    r = fly(pilot, [(0.0, text)], 130.0, pose=(1.5, 1.0, 0.0), camera=camera)
    head, t = r.trajectory.head_pose()[0], r.trajectory.t
    d = [np.hypot(head[:, 0] - cx, head[:, 1] - cy) for cx, cy in LAP]
    first = int(np.argmax(d[0] <= 0.15))
    assert d[0][first] <= 0.15, f'first corner missed by {d[0].min():.3f} m'
    later = np.nonzero((d[0] <= 0.15) & (t > t[first] + 10.0))[0]
    assert later.size, 'the first corner was not reached a second time'
    misses = [float(di[first : later[0] + 1].min()) for di in d]
    assert max(misses) <= 0.15, f'closest approach to each corner: {misses}'
    assert t[later[0]] - t[first] < 120.0
    assert r.states[-1][1]['laps'] >= 1
    assert int(r.trajectory.wall_contacts[0]) == 0


def test_a_90_degree_heading_step_is_held_within_10_degrees_on_a_late_noisy_camera():
    """The live heading step's (tests/system/test_closed_loop.py, `make long`) offline
    counterpart, on the camera a busy machine gives the live loop: from a corner, 90 deg off
    the diagonal of what keep-in-tank's margin leaves (26.6 deg, 2.2 m), swimming at 0.4 Hz;
    the per-cycle swimming direction within 10 deg of the goal from 20 s to 40 s."""
    goal = math.atan2(2.0 - 2 * 0.5, 3.0 - 2 * 0.5)
    frequency = 0.4
    r = fly(
        default_pilot(cruise_frequency=frequency),
        [(0.0, f'heading {math.degrees(goal):.6f}')],
        42.0,
        pose=(0.55, 0.55, goal - math.pi / 2),
        camera=Camera(rate=15.0, delay_s=0.15, noise_m=0.003, noise_rad=0.02, seed=3),
    )
    t = r.trajectory.t
    head = r.trajectory.head_pose()[0]
    # the swimming direction: the true head yaw averaged over a tail beat (free of the head's
    # side-to-side swing), as the live test measures it, not the pilot's own estimate
    direction = per_cycle(t, np.unwrap(head[:, 2]), 1.0 / frequency)
    error = np.degrees((direction - goal + math.pi) % (2 * math.pi) - math.pi)
    window = (t >= 20.0) & (t <= 40.0)
    worst = np.abs(error[window]).max()
    assert worst < 10.0, f'{worst:.1f} deg off in 20..40 s: {error[window][::100].round(1)}'
    # at the start it was 90 deg off, so the step was really taken
    assert abs(error[(t > 1.0) & (t < 2.0)]).min() > 45.0
    assert r.states[-1][1]['mode'] == 'heading' and r.states[-1][1]['pose'] == 'ok'
    assert r.states[-1][1]['status'] != 'fence'
