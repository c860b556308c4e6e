"""Body kinematics of a simulated free swim, for a CFD solver (`fish kinematics --simulate`).

The simulator's own links (their angles, rates and the centre of mass) give the joint points
and their velocities in ``tank``; the body frame ``fish_head`` moves with the head. Midline
points and the outline are then placed along the straight links as for a gait
(:mod:`fish_cpg.kinematics`). No ROS.
"""

import numpy as np

from fish_cpg.kinematics import check_request, midline, outline


def joint_points_tank(traj, f=0):
    """Joint points (nose, joint_1 .. joint_n, tail tip) of fish ``f`` in ``tank``.

    Returns:
        (position, velocity), each (R, n_links + 1, 2), m and m/s.
    """
    mdl = traj.models[f]
    theta, dtheta = traj.theta[f], traj.dtheta[f]  # model order: tail first
    X, Y = mdl.link_positions(theta, traj.cm[f])
    dX, dY = mdl.link_velocities(theta, dtheta, traj.cm_velocity[f])
    half = mdl.l
    c, s = np.cos(theta), np.sin(theta)
    # each link's rear end, head first, then the head's front end (the nose) in front
    rear = np.stack([X - half * c, Y - half * s], axis=-1)[:, ::-1]
    rear_v = np.stack([dX + half * s * dtheta, dY - half * c * dtheta], axis=-1)[:, ::-1]
    nose = np.stack([X[:, -1] + half[-1] * c[:, -1], Y[:, -1] + half[-1] * s[:, -1]], axis=-1)
    nose_v = np.stack(
        [
            dX[:, -1] - half[-1] * s[:, -1] * dtheta[:, -1],
            dY[:, -1] + half[-1] * c[:, -1] * dtheta[:, -1],
        ],
        axis=-1,
    )
    return (
        np.concatenate([nose[:, None], rear], axis=1),
        np.concatenate([nose_v[:, None], rear_v], axis=1),
    )


def to_body(position, velocity, head_pose, head_twist):
    """Points in ``tank`` into ``fish_head``: r = R^T (p - c), r' = R^T (p' - c') - w z x r."""
    yaw = head_pose[:, 2][:, None]
    c, s = np.cos(yaw), np.sin(yaw)
    dx = position[..., 0] - head_pose[:, :1]
    dy = position[..., 1] - head_pose[:, 1:2]
    rx, ry = c * dx + s * dy, -s * dx + c * dy
    ux = velocity[..., 0] - head_twist[:, :1]
    uy = velocity[..., 1] - head_twist[:, 1:2]
    w = head_twist[:, 2][:, None]
    vx = c * ux + s * uy + w * ry
    vy = -s * ux + c * uy - w * rx
    return np.stack([rx, ry], axis=-1), np.stack([vx, vy], axis=-1)


def run_kinematics(traj, robot, points, f=0):
    """Midline (both frames), joint points and outline of a simulated run.

    Returns:
        dict like :func:`fish_cpg.kinematics.gait_kinematics` plus ``tank_position``,
        ``tank_velocity`` (R, P, 2), ``tank_joint_position``, ``tank_outline``, ``head_pose``
        (R, 3: x, y, yaw) and ``head_twist`` (R, 3: vx, vy in tank, yaw rate).
    """
    check_request(points, traj.t.size)
    jp, jv = joint_points_tank(traj, f)
    pose = traj.head_pose()[f]
    twist = np.column_stack([traj.head_velocity()[f], traj.dtheta[f][:, -1]])  # head last
    bp, bv = to_body(jp, jv, pose, twist)
    s, pos, vel = midline(bp, bv, robot, points)
    _, tpos, tvel = midline(jp, jv, robot, points)
    return {
        't': traj.t,
        's': s,
        'position': pos,
        'velocity': vel,
        'joint_position': bp,
        'joint_velocity': bv,
        'joint_targets': traj.joint_references()[f],
        'joint_angles': traj.joint_angles()[f],
        'outline': outline(bp, robot),
        'tank_position': tpos,
        'tank_velocity': tvel,
        'tank_joint_position': jp,
        'tank_joint_velocity': jv,
        'tank_outline': outline(jp, robot),
        'head_pose': pose,
        'head_twist': twist,
    }
