"""The body kinematics of a simulated free swim (`fish_dynamics_sim.kinematics`): the joint
points against the simulator's own link centres and rates, rigid links, the body frame
moving with the head, and the tank frame against differences of positions."""

import numpy as np
import pytest

from fish_cpg.kinematics import to_tank
from fish_dynamics_sim.kinematics import run_kinematics
from fish_dynamics_sim.model import build_model
from fish_dynamics_sim.offline import simulate
from fish_msgs_py.gait import PRESETS
from fish_msgs_py.robot import load_robot

ROBOT = load_robot(None)


@pytest.fixture(scope='module')
def swim():
    result = simulate(
        PRESETS['c_turn'],
        duration=3.0,
        model=build_model({'walls': 0.0}),
        record_dt=0.002,
        dt=0.0005,
    )
    traj = result.trajectory
    return traj, run_kinematics(traj, ROBOT, 111)


def test_joint_points_straddle_the_simulators_link_centres_and_keep_the_lengths(swim):
    traj, k = swim
    mdl = traj.models[0]
    X, Y = mdl.link_positions(traj.theta[0], traj.cm[0])
    dX, dY = mdl.link_velocities(traj.theta[0], traj.dtheta[0], traj.cm_velocity[0])
    jp, jv = k['tank_joint_position'], k['tank_joint_velocity']
    np.testing.assert_allclose(
        0.5 * (jp[:, 1:] + jp[:, :-1]), np.stack([X, Y], axis=-1)[:, ::-1], atol=1e-12
    )
    np.testing.assert_allclose(
        0.5 * (jv[:, 1:] + jv[:, :-1]), np.stack([dX, dY], axis=-1)[:, ::-1], atol=1e-12
    )
    seg = np.diff(jp, axis=1)
    np.testing.assert_allclose(
        np.linalg.norm(seg, axis=-1), np.broadcast_to(ROBOT.lengths_m, seg.shape[:2]), atol=1e-12
    )
    # a rigid link's ends move alike along it
    np.testing.assert_allclose(np.sum(np.diff(jv, axis=1) * seg, axis=-1), 0.0, atol=1e-12)


def test_the_body_frame_holds_the_head_still_and_maps_back_onto_the_tank(swim):
    _, k = swim
    head = ROBOT.head_length_m
    np.testing.assert_allclose(
        k['joint_position'][:, :2],
        np.broadcast_to([[head / 2, 0.0], [-head / 2, 0.0]], k['joint_position'][:, :2].shape),
        atol=1e-12,
    )
    np.testing.assert_allclose(k['joint_velocity'][:, :2], 0.0, atol=1e-12)
    pos, vel = to_tank(k['position'], k['velocity'], k['head_pose'], k['head_twist'])
    np.testing.assert_allclose(pos, k['tank_position'], atol=1e-12)
    np.testing.assert_allclose(vel, k['tank_velocity'], atol=1e-12)


def test_tank_velocities_match_differences_of_the_tank_positions(swim):
    traj, k = swim
    dt = traj.t[1] - traj.t[0]
    fd = (k['tank_position'][2:] - k['tank_position'][:-2]) / (2 * dt)
    v = k['tank_velocity'][1:-1]
    # the head and the links ahead of the fin: the stiff fin's fast mode is not resolved by a
    # 2 ms difference (the simulator's own theta and its rate differ as much there)
    front = k['s'] <= sum(ROBOT.lengths_m[:-1])
    err = np.abs(fd - v)[:, front]
    assert err.max() < 0.01 * np.abs(v).max()
