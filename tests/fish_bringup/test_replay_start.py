"""The pose a replay starts from (fish_bringup.replay.start_pose), on made-up tracks."""

import numpy as np
import pytest

from fish_bringup.replay import HEAD_POSE, ODOM, start_pose


def track(t, x):
    t = np.asarray(t, float)
    return {'t': t, 'x': np.full(t.size, x), 'y': np.zeros(t.size), 'yaw': np.zeros(t.size)}


def test_the_pose_at_the_first_target_is_the_start():
    pose, source, warning = start_pose(10.0, 14.0, track([10.02, 10.05], 1.5), HEAD_POSE)
    assert pose == (1.5, 0.0, 0.0) and source == HEAD_POSE and warning == ''


def test_a_later_pose_still_holds_while_the_fish_has_not_moved():
    # the tracker came up 3 s late, the fish at rest until 14 s: its first pose is the start
    pose, source, warning = start_pose(10.0, 14.0, track([13.0, 13.1], 1.5), HEAD_POSE)
    assert pose == (1.5, 0.0, 0.0) and source == HEAD_POSE and warning == ''


def test_a_head_pose_that_starts_after_the_fish_moved_gives_way_to_odom():
    # the failure this guards: head_pose from 4.5 s, the fish moving from 4.05 s, so its
    # first head pose was already 2 cm on; the recorded odom holds the start
    late = track([14.5, 14.6], 1.52)
    odom = track([10.15, 10.2, 14.5], 1.50)
    pose, source, warning = start_pose(10.0, 14.05, late, HEAD_POSE, odom)
    assert pose == (1.50, 0.0, 0.0) and source == ODOM and warning == ''


def test_without_odom_the_late_pose_is_taken_and_said():
    pose, source, warning = start_pose(10.0, 14.05, track([14.5], 1.52), HEAD_POSE)
    assert pose == (1.52, 0.0, 0.0) and source == HEAD_POSE
    assert warning.startswith(f'{HEAD_POSE} starts 4.50 s after the first joint target')


@pytest.mark.parametrize('rec', [None, track([], 0.0)])
def test_no_recorded_path_gives_no_pose(rec):
    assert start_pose(0.0, 1.0, rec, HEAD_POSE) == (None, None, '')
