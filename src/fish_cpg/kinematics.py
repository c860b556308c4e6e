"""Body kinematics of a gait for a CFD solver: midline points, their velocities, the outline.

Everything is sampled from the closed-form generator (the oscillator's exact solution and
the chain fit of eqs. 43-46), so two runs give identical numbers. No ROS.

The body is the robot's: the rigid head and the straight links, whose joint points lie on the
curve of eq. 7. Its midline is that polyline, from the nose (s = 0) to the tail tip
(s = body length); midline points are spaced evenly in s. Positions and velocities are in
``fish_head`` (origin at the head's centre, x forward, y to the fish's left, m and m/s).

Velocities are exact derivatives, not differences: b' and m' come from the critically damped
closed form (eqs. 2-3), phi' is the piecewise-constant rate of eq. 4 (at sin(phi) = 0, where
it jumps when R != 1, the rate of the half cycle that starts there), and each joint point's
rate follows from differentiating its two conditions (on the curve, at its link's length
from the point ahead) in time:

    x_i' (dx + dy h_x(x_i)) = dx x_(i-1)' + dy (y_(i-1)' - h_t(x_i)),   y_i' = h_x x_i' + h_t

with dx, dy the link's components in the curve frame.
"""

import numpy as np

from fish_cpg.body_wave import envelope, lateral_slope
from fish_cpg.chain import driven_lengths, joint_angles
from fish_cpg.errors import KinematicsError
from fish_cpg.oscillator import Oscillator, critically_damped, phase_rates

#: At most this many midline points per time step. The points are for a solver's body
#: description, not its grid: 10,000 puts them 0.05 mm apart on the 0.545 m prototype, far
#: finer than any flow grid around it, and more only multiplies the files.
MAX_POINTS = 10_000
#: At most this many numbers in one export (time steps x points x 8, plus the outline): about
#: 400 MB as .npz and 600 MB as CSV (measured: 95 bytes a row). Fewer steps or points, or
#: several exports.
MAX_VALUES = 50_000_000


def check_request(points, steps):
    """Refuse a point count outside 2..MAX_POINTS or an export beyond MAX_VALUES."""
    if isinstance(points, bool) or int(points) != points or not 2 <= points <= MAX_POINTS:
        raise KinematicsError(
            f'points must be a whole number from 2 (the nose and the tail tip) to '
            f'{MAX_POINTS} (0.05 mm apart on the prototype: far finer than a flow grid); '
            f'received {points}'
        )
    if steps < 1:
        raise KinematicsError(f'at least one time step is needed, received {steps}')
    values = steps * points * 8
    if values > MAX_VALUES:
        raise KinematicsError(
            f'{steps} time steps x {points} points x 8 values = {values:,} numbers is more '
            f'than the {MAX_VALUES:,} one export may hold (about 400 MB as .npz, 600 MB as '
            'CSV): give fewer points or steps, or export in several pieces'
        )


def oscillator_rates(osc, t):
    """(b, b', m, m', phi, phi') at times ``t`` (s, >= 0, from the oscillator's state)."""
    t = np.asarray(t, dtype=float)
    s = osc.state
    b, db = critically_damped(s.b, s.db, osc.B, osc.k_b, t)
    m, dm = critically_damped(s.m, s.dm, osc.M, osc.k_m, t)
    phi = osc.sample(t)[2]
    w_pos, w_neg = phase_rates(osc.omega, osc.R)
    # [0, pi) is the sin(phi) > 0 half (phi = 0 starts it), [pi, 2 pi) the other
    dphi = np.where(phi < np.pi, w_pos, w_neg)
    return b, db, m, dm, phi, dphi


def curve_rate(x, b, db, m, dm, phi, dphi, k, c0, c1, c2):
    """dh/dt of eq. 7 at fixed x (curve units per s); arrays broadcast."""
    return envelope(x, c0, c1, c2) * (
        db + dm * np.cos(phi - k * x) - m * dphi * np.sin(phi - k * x)
    )


def chain_rates(fx, fy, b, db, m, dm, phi, dphi, k, c0, c1, c2):
    """Rates (x', y') of the fitted joint points (S, n + 1) in the curve frame."""
    b, db, m, dm, phi, dphi = (
        np.asarray(a, dtype=float).reshape(-1, 1) for a in (b, db, m, dm, phi, dphi)
    )
    ht = curve_rate(fx, b, db, m, dm, phi, dphi, k, c0, c1, c2)
    hx = lateral_slope(fx, b, m, phi, k, c0, c1, c2)
    vx = np.zeros_like(fx)
    vy = np.zeros_like(fx)
    vy[:, 0] = ht[:, 0]
    for i in range(1, fx.shape[1]):
        dx = fx[:, i] - fx[:, i - 1]
        dy = fy[:, i] - fy[:, i - 1]
        vx[:, i] = (dx * vx[:, i - 1] + dy * (vy[:, i - 1] - ht[:, i])) / (dx + dy * hx[:, i])
        vy[:, i] = hx[:, i] * vx[:, i] + ht[:, i]
    return vx, vy


def joint_points(gait, robot, t, settled=True, phase=0.0):
    """The body's joint points in ``fish_head`` and their velocities, at times ``t``.

    Args:
        gait: a :class:`~fish_msgs_py.gait.Gait`.
        robot: a :class:`~fish_msgs_py.robot.Robot` (link lengths).
        t: (S,) times, s, >= 0. t = 0 is the oscillator at phase ``phase``.
        settled: the steady gait (b = B, m = M from t = 0); else from rest (b = m = 0).
        phase: phi at t = 0, rad.

    Returns:
        dict: ``position`` and ``velocity`` (S, n_links + 1, 2): the nose, joint_1 .. joint_n,
        the tail tip; ``fit_x``, ``fit_y`` the chain fit in the curve frame (S, n_driven + 1);
        ``alpha`` the joint targets (S, n_joints), rad; ``b, m, phi`` (S,).
    """
    t = np.asarray(t, dtype=float).ravel()
    lengths = np.asarray(robot.driven_link_lengths_m, dtype=float)
    head = float(robot.head_length_m)
    osc = Oscillator()
    osc.set_targets(B=gait.B, M=gait.M, omega=gait.omega, R=gait.R, k_b=gait.k_b, k_m=gait.k_m)
    osc.state.phi = float(np.mod(phase, 2.0 * np.pi))
    if settled:
        osc.settle()
    b, db, m, dm, phi, dphi = oscillator_rates(osc, t)
    alpha, fit = joint_angles(
        b, m, phi, gait.k, gait.c0, gait.c1, gait.c2, lengths, gait.driven_joints
    )
    drv, n_undriven = driven_lengths(lengths, gait.driven_joints)
    L = float(drv.sum())
    vx, vy = chain_rates(fit.x, fit.y, b, db, m, dm, phi, dphi, gait.k, gait.c0, gait.c1, gait.c2)
    S = t.size
    # the nose, the head's back (joint_1) and the undriven joints lie along -x, still
    fixed_x = 0.5 * head - np.concatenate(
        [[0.0], head + np.cumsum(np.concatenate([[0.0], lengths[:n_undriven]]))]
    )
    x_joint = fixed_x[-1]
    pos = np.zeros((S, lengths.size + 2, 2))
    vel = np.zeros_like(pos)
    pos[:, : fixed_x.size - 1, 0] = fixed_x[:-1]
    # the curve frame is fish_head turned by 180 degrees about z, from the first driven joint
    pos[:, fixed_x.size - 1 :, 0] = x_joint - fit.x * L
    pos[:, fixed_x.size - 1 :, 1] = -(fit.y - fit.y[:, :1]) * L
    vel[:, fixed_x.size - 1 :, 0] = -vx * L
    vel[:, fixed_x.size - 1 :, 1] = -(vy - vy[:, :1]) * L
    return {
        'position': pos,
        'velocity': vel,
        'fit_x': fit.x,
        'fit_y': fit.y,
        'alpha': alpha,
        'b': b,
        'm': m,
        'phi': phi,
        'driven_length_m': L,
    }


def link_lengths_head_first(robot):
    return np.asarray(robot.lengths_m, dtype=float)


def arc_positions(robot, points):
    """(points,) arc length s from the nose, m, evenly from 0 to the body's length."""
    return np.linspace(0.0, float(sum(robot.lengths_m)), int(points))


def midline(joint_pos, joint_vel, robot, points):
    """Midline points spaced evenly along the body (the links are straight and rigid, so a
    point a fraction u along link i is (1 - u) p_i + u p_(i+1), and so is its velocity).

    Returns:
        (s, position, velocity): (P,), (S, P, 2), (S, P, 2).
    """
    lengths = link_lengths_head_first(robot)
    ends = np.concatenate([[0.0], np.cumsum(lengths)])
    s = arc_positions(robot, points)
    link = np.clip(np.searchsorted(ends, s, side='right') - 1, 0, lengths.size - 1)
    u = (s - ends[link]) / lengths[link]
    u = u[None, :, None]
    pos = (1.0 - u) * joint_pos[:, link] + u * joint_pos[:, link + 1]
    vel = (1.0 - u) * joint_vel[:, link] + u * joint_vel[:, link + 1]
    return s, pos, vel


def outline(joint_pos, robot, tol=1e-12):
    """The body's outline as a closed polygon, counter-clockwise (S, V, 2), m.

    Each link is a strip of its in-plane half width b (the robot file's ``width_m``, the
    ellipse semi-axis) about its midline. Where two links of the same width meet, the sides
    meet at the mitre (the crossing of the two offset lines); where the width changes, the
    side has a corner of each link at the joint (two vertices). The vertices run along the
    fish's left side from the nose to the tail tip, then back along its right side; the last
    vertex joins the first. V is the same at every step.
    """
    widths = np.asarray(robot.width_m, dtype=float)
    d = np.diff(joint_pos, axis=1)  # (S, n, 2), nose to tail
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    left = np.stack([d[..., 1], -d[..., 0]], axis=-1)  # the fish's left of -d (forward)
    sides = []
    for sign in (1.0, -1.0):
        normal = sign * left
        vertices = [joint_pos[:, 0] + widths[0] * normal[:, 0]]
        for j in range(1, widths.size):
            p = joint_pos[:, j]
            n1, n2 = normal[:, j - 1], normal[:, j]
            if abs(widths[j] - widths[j - 1]) <= tol:
                dot = np.sum(n1 * n2, axis=-1, keepdims=True)
                vertices.append(p + widths[j] * (n1 + n2) / (1.0 + dot))
            else:
                vertices.append(p + widths[j - 1] * n1)
                vertices.append(p + widths[j] * n2)
        vertices.append(joint_pos[:, -1] + widths[-1] * normal[:, -1])
        sides.append(np.stack(vertices, axis=1))
    return np.concatenate([sides[0], sides[1][:, ::-1]], axis=1)


def to_tank(position, velocity, head_pose, head_twist):
    """Body-frame points into ``tank``.

    Args:
        position: (S, P, 2) in ``fish_head``.
        velocity: (S, P, 2) in ``fish_head``.
        head_pose: (S, 3) x, y, yaw of ``fish_head`` in ``tank`` (m, rad).
        head_twist: (S, 3) the head centre's vx, vy in ``tank`` and its yaw rate (m/s, rad/s).

    Returns:
        (position, velocity) in ``tank``: p = c + R r, v = c' + R (r' + w z x r).
    """
    yaw = head_pose[:, 2][:, None]
    c, s = np.cos(yaw), np.sin(yaw)
    rx, ry = position[..., 0], position[..., 1]
    px = head_pose[:, :1] + c * rx - s * ry
    py = head_pose[:, 1:2] + s * rx + c * ry
    w = head_twist[:, 2][:, None]
    ux = velocity[..., 0] - w * ry
    uy = velocity[..., 1] + w * rx
    vx = head_twist[:, :1] + c * ux - s * uy
    vy = head_twist[:, 1:2] + s * ux + c * uy
    return np.stack([px, py], axis=-1), np.stack([vx, vy], axis=-1)


def gait_kinematics(
    gait, robot, points=101, steps_per_cycle=100, cycles=1.0, settled=True, phase=0.0
):
    """The body kinematics of ``gait`` on ``robot``, sampled at t_j = j T / steps_per_cycle.

    The rows run from t = 0 to t = cycles T inclusive, so for a steady gait (``settled``) the
    last row of a whole number of cycles repeats the first: one cycle is the whole motion.

    Returns:
        dict of arrays: ``t`` (S,), ``s`` (P,), ``position``, ``velocity`` (S, P, 2) in
        ``fish_head``, ``joint_position``, ``joint_velocity`` (S, n_links + 1, 2),
        ``joint_targets`` (S, n_joints), ``outline`` (S, V, 2).
    """
    if not (np.isfinite(cycles) and cycles > 0):
        raise KinematicsError(f'cycles must be > 0, received {cycles}')
    if (
        isinstance(steps_per_cycle, bool)
        or int(steps_per_cycle) != steps_per_cycle
        or steps_per_cycle < 2
    ):
        raise KinematicsError(
            f'steps per cycle must be a whole number >= 2, received {steps_per_cycle}'
        )
    steps = int(np.floor(cycles * steps_per_cycle + 1e-9)) + 1
    check_request(points, steps)
    t = gait.period * np.arange(steps) / steps_per_cycle
    joints = joint_points(gait, robot, t, settled=settled, phase=phase)
    s, pos, vel = midline(joints['position'], joints['velocity'], robot, points)
    return {
        't': t,
        's': s,
        'position': pos,
        'velocity': vel,
        'joint_position': joints['position'],
        'joint_velocity': joints['velocity'],
        'joint_targets': joints['alpha'],
        'outline': outline(joints['position'], robot),
    }
