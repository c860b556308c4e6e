"""The robot description: the prototype file holds the paper's numbers; bad files say why."""

import math

import pytest
import yaml

from fish_msgs_py.robot import (
    PROTOTYPE,
    ROBOTS_DIR,
    RobotError,
    load_robot,
    robot_from_mapping,
    shipped_robots,
)


def test_the_prototype_file_holds_the_paper_s_robot():
    # section IV-D of the paper: a 0.115 m head, four 0.08 m links and a 0.11 m tail fin;
    # 0.2, 0.16 x 4 and 0.01 kg; a = 0.045 m; b = 0.04 m (the fin 0.005 m); a 3 x 2 m tank
    r = PROTOTYPE
    assert r.lengths_m == (0.115, 0.08, 0.08, 0.08, 0.08, 0.11)
    assert r.masses_kg == (0.2, 0.16, 0.16, 0.16, 0.16, 0.01)
    assert r.height_m == (0.045,) * 6
    assert r.width_m == (0.04, 0.04, 0.04, 0.04, 0.04, 0.005)
    assert r.joints == ('joint_1', 'joint_2', 'joint_3', 'joint_4', 'joint_5')
    assert r.tank.size == (3.0, 2.0) and r.tank.centre == (1.5, 1.0)
    assert r.head_length_m == 0.115 and r.driven_link_lengths_m == (0.08,) * 4 + (0.11,)


def test_every_constant_of_the_prototype_comes_from_its_file():
    from fish_dynamics_sim import camera, model, simulator
    from fish_msgs_py import contract
    from fish_tracker import homography, tracker

    assert contract.N_JOINTS == PROTOTYPE.n_joints
    assert contract.DRIVEN_LINK_LENGTHS_M == PROTOTYPE.driven_link_lengths_m
    assert model.Body() == model.Body.from_robot(PROTOTYPE)
    assert simulator.DEFAULT_POSE == (1.5, 1.0, 0.0)
    assert camera.CameraConfig().tank_size == homography.TANK_SIZE_M == PROTOTYPE.tank.size
    assert tracker.TrackerConfig().marker_distance_m == PROTOTYPE.markers.distance_m


def test_the_eel_is_shipped_and_loads_by_name():
    assert {'prototype', 'eel'} <= set(shipped_robots())
    eel = load_robot('eel')
    assert eel.n_links == 9 and eel.n_joints == 8
    assert eel.joints[-1] == 'joint_8' and eel.source == str(ROBOTS_DIR / 'eel.yaml')


def good():
    return yaml.safe_load((ROBOTS_DIR / 'prototype.yaml').read_text())


@pytest.mark.parametrize(
    'change, match',
    [
        (lambda d: d.update(links=d['links'][:1]), 'at least 2 links'),
        (
            lambda d: d['links'][2].update(mass_kg=-0.1),
            r'links\[2\].mass_kg must be a finite '
            r'number > 0, received -0.1',
        ),
        (lambda d: d['links'][1].update(length_m='long'), r'links\[1\].length_m must be a finite'),
        (lambda d: d['links'][3].pop('width_m'), r'links\[3\] lacks width_m'),
        (lambda d: d['links'][0].update(colour='red'), r"unknown key\(s\) \['colour'\]"),
        (lambda d: d.update(joints=['a', 'b']), 'joints must list 5 names'),
        (lambda d: d.update(joints=['j'] * 5), 'joint names must differ'),
        (lambda d: d.update(markers={'distance_m': 0.2}), 'do not fit on the head'),
        (lambda d: d.update(tank={'length_m': float('inf')}), 'tank.length_m must be a finite'),
        (lambda d: d.update(fins=3), r"unknown key\(s\) \['fins'\]"),
        (
            lambda d: d['body_markers'].update(points=['joint_2', 'joint_3']),
            'a run of at least 2 consecutive chain points from joint_1',
        ),
        (
            lambda d: d['body_markers'].update(points=['joint_1', 'fin']),
            'consecutive chain points',
        ),
        (lambda d: d['body_markers'].update(radius_m=0.006), 'would touch the rear head marker'),
        (lambda d: d['body_markers'].update(colour='blue'), r"unknown key\(s\) \['colour'\]"),
    ],
)
def test_a_bad_robot_file_is_refused_with_the_key_and_value(change, match):
    data = good()
    change(data)
    with pytest.raises(RobotError, match=match):
        robot_from_mapping(data, 'my_fish.yaml')


def test_a_missing_or_broken_file_says_so(tmp_path):
    with pytest.raises(RobotError, match='No such file'):
        load_robot(tmp_path / 'none.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('links: [\n')
    with pytest.raises(RobotError, match='not valid YAML'):
        load_robot(bad)


def test_a_parameter_that_contradicts_the_file_is_named():
    PROTOTYPE.check_agrees('lengths_m', list(PROTOTYPE.lengths_m), PROTOTYPE.lengths_m)
    with pytest.raises(
        RobotError,
        match=r'lengths_m = \[0.1, 0.08\] contradicts the robot file'
        r' .*prototype.yaml \(lengths_m = \[0.115, 0.08',
    ):
        PROTOTYPE.check_agrees('lengths_m', [0.1, 0.08], PROTOTYPE.lengths_m)


def test_the_prototype_carries_a_body_marker_at_every_joint_and_the_tail_tip():
    body = load_robot().body_markers
    assert body.points == ('joint_1', 'joint_2', 'joint_3', 'joint_4', 'joint_5', 'tail_tip')
    assert body.radius_m == 0.005
    data = good()
    del data['body_markers']
    assert robot_from_mapping(data, 'my_fish.yaml').body_markers.count == 0  # none: as before


def test_chain_points_lay_the_links_out_from_the_head_pose():
    robot = load_robot()
    # heading +y; joint_1 half the head behind the centre, each link turned by its angle
    pts = robot.chain_points(1.0, 1.0, math.pi / 2, [math.pi / 2, 0, 0, 0, 0])
    assert pts[0] == pytest.approx((1.0, 1.0 - 0.0575))
    # a positive joint_1 turns link_1 counter-clockwise from pointing -y: it points +x,
    # to the fish's right (the fish heads +y, its right is +x)
    assert pts[1] == pytest.approx((1.08, 1.0 - 0.0575))
    assert pts[-1] == pytest.approx((1.0 + 0.32 + 0.11, 1.0 - 0.0575))
