"""End to end: the pilot core in the loop of the real offline simulator (a few seconds each)."""

import math

import numpy as np
import pytest

from fish_msgs_py.gait import GaitCommand
from fish_pilot.offline import Camera, default_pilot, fly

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
    r = fly(pilot, [(0.0, 'goto 2.2 1.0')], 25.0, pose=(0.8, 1.0, 0.0),
            camera=Camera(occlusions=[(5.0, 8.0)]))
    frame = float(np.median(np.diff(r.t)))
    seen = np.isfinite(r.seen[:, 0])
    last_seen = r.t[seen & (r.t < 6.0)][-1]
    back = r.t[seen & (r.t > 6.0)][0]
    lost = r.status_times('lost_pose')
    assert lost
    assert last_seen + cfg.pose_timeout < lost[0] <= last_seen + cfg.pose_timeout + frame + 1e-9
    stops = [t for t, text in r.commands
             if last_seen < t < back and GaitCommand.parse(text).resolve().M == 0.0]
    assert stops and stops[0] <= last_seen + cfg.pose_timeout + 1 / cfg.command_rate + frame
    resumed = [t for t in r.status_times('swimming') if t > back]
    assert resumed and resumed[0] <= back + 1.0 / cfg.cruise_frequency + 2 * frame
    assert r.status_times('reached'), 'the goto did not finish after the occlusion'
