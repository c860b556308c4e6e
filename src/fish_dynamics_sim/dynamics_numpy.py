"""Equations of motion of the N-link fish, vectorised over a batch of fish (numpy backend).

The state of each fish is y = [theta (n), p (2), theta' (n), p' (2)] in model order (tail
first; see :mod:`fish_dynamics_sim.model`). With q = [theta; p], the link CM velocities are
X' = Ax q', Y' = Ay q' with Ax = [Kt S, e, 0], Ay = [-Kt C, 0, e] (S, C = diag(sin, cos
theta)). Eliminating the joint constraint forces (virtual power: Ax^T (M X'' - f_x) +
Ay^T (M Y'' - f_y) + (J theta'' - D^T u - tau) = 0, exactly the paper's eqs. 31-33 with
h = Q^T (M X'' - f)) gives one symmetric positive definite (n+2) x (n+2) system

    H q'' = r,
    H = Ax^T M Ax + Ay^T M Ay + N^T mu N + diag(J + lambda1, 0, 0),
    N = -S Ax + C Ay  (the links' normal accelerations a_n = N q'' + c_n),

where the added mass f_A = -mu (a_n + theta' t.V) n (normal only, docs/model.md) enters H through
N^T mu N. Because m^T Kt = 0, the inertia part is block diagonal: H_theta,theta has entries
G_ij cos(theta_i - theta_j) and H_pp = m_total I; only added mass couples them.

The tank's walls (:class:`fish_dynamics_sim.model.Walls`) are a penalty contact at both end
points of every link against the four walls, with the link's half-width b as skin. A point's
force F = f_n N + f_t T acts at its surface point C = P - b N (N the wall's inward normal,
T = (-N_y, N_x) along it); it enters r as any link force does (Ax^T F + Ay^T F at the CMs)
plus its moment about the link's CM, (C - CM) x F = e l (t x F) - b f_t: the virtual power of
F at C. Its stiffness w k A J_n^T and damping w c A J_n^T (+ the friction's slope
J_t^T J_t) join the integrator's W (:func:`wall_jacobian`): J_n and J_t are the rows of
q' -> the normal and tangential speed of C, A = J_n - mu sigma J_t ties the friction to the
normal force, and w fades the contact in over its first eps of depth, taken at the deepest
penetration the step finds (at its start, its stage point or its end: a step that finds a
point deeper than its W assumed is done again), so the stiff contact stays stable at any
step and the step stays continuous in the state. With the walls off, or the fish farther
than its reach from every wall, nothing is added: the dynamics are exactly those without
walls.

The joints' servos (:class:`fish_dynamics_sim.model.Servos`) act on the joint torques and on
their reference. The deadband and the torque limit are in :func:`joint_torques`: u =
clip(K_p (e - clip(e, -d, d)) - K_d alpha', -u_max, u_max), e = r - alpha, continuous in the
state, so the integrator evaluates them wherever it evaluates the torques and its W keeps
the PD's K_p and K_d (the exact Jacobian inside the band or in saturation is smaller; ROS2
stays second order for any W). The speed limit makes the reference r a state of its own
that moves at most v towards the target: :func:`slew` advances it over a step exactly for a
target linear within the step, and the step then drives the PD with r at its start and its
end instead of the target (the time column of W with r' = (r1 - r0) / dt), as it does with
the target itself. A limit that is off is skipped, not computed with inf or 0: the targets
and the torques are then exactly those of the PD alone.

Every function takes arrays with a leading batch axis (N fish) and a parameter dict ``P``
from :func:`pack` whose arrays also lead with N, so each fish may have its own parameters.
"""

import numpy as np

from fish_dynamics_sim.errors import ModelError

#: Per-fish parameter arrays the kernels use (all in model order).
PARAM_KEYS = (
    'm',
    'J1',
    'c_t',
    'c_n',
    'mu_n',
    'lambda2',
    'lambda3',
    'K_p',
    'K_d',
    'current',
    'm_total',
    'Kt',
    'G',
    'l',
    'skin',
    'tank',
    'walls_on',
    'wall_k',
    'wall_c',
    'wall_mu',
    'wall_v_slip',
    'wall_eps',
    'wall_reach',
    'servo_speed',
    'servo_torque',
    'servo_band',
)
#: The walls, in the order of a contact point's last index: inward normals N (x, y) and the
#: wall's offset o, so that a point P is N . P + o inside the wall (o = the tank's length or
#: width for the far walls, scaled by WALL_FAR).
WALL_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
WALL_FAR = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])  # o = WALL_FAR @ tank
#: Link ends: -1 the rear end, +1 the front end (P = CM + e l t).
ENDS = np.array([-1.0, 1.0])
#: A link stops touching a wall (for the contact count) once all its surface is this far
#: from every wall, m: a link resting on a wall does not count a contact per jitter.
CONTACT_RELEASE_M = 1.0e-3
#: Times a step is done again with the contacts it found (each adds every new one to W).
MAX_CONTACT_REDOS = 4


def pack(models):
    """Stack the constants of one or more :class:`FishModel` (same link count) for kernels."""
    models = list(models)
    n = {mdl.n for mdl in models}
    if len(n) != 1:
        raise ModelError(f'every fish of a batch needs the same number of links, got {n}')
    out = {}
    for key in PARAM_KEYS:
        if key == 'J1':
            values = [mdl.J + mdl.lambda1 for mdl in models]
        else:
            values = [getattr(mdl, key) for mdl in models]
        out[key] = np.ascontiguousarray(np.stack([np.asarray(v, dtype=float) for v in values]))
    out['wall'] = wall_table(out)
    return out


def wall_table(P):
    """The walls of each fish as one row (N, 9 + 2n) for the numba kernels: walls_on,
    tank length, tank width, reach, k, c, mu, v_s, eps, then l (n) and b (n), model
    order. A fish without walls has an infinite tank and a reach of -inf: it is never near
    a wall, on the same code path as a fish far from its walls."""
    off = P['walls_on'] == 0
    length = np.where(off, np.inf, P['tank'][:, 0])
    width = np.where(off, np.inf, P['tank'][:, 1])
    reach = np.where(off, -np.inf, P['wall_reach'])
    scalars = [
        P['walls_on'],
        length,
        width,
        reach,
        P['wall_k'],
        P['wall_c'],
        P['wall_mu'],
        P['wall_v_slip'],
        P['wall_eps'],
    ]
    return np.ascontiguousarray(np.column_stack(scalars + [P['l'], P['skin']]))


def split(y, n):
    """Views theta, p, theta', p' of a batch of states (N, 2n + 4)."""
    return y[:, :n], y[:, n : n + 2], y[:, n + 2 : 2 * n + 2], y[:, 2 * n + 2 :]


def joint_torques(theta, dtheta, targets, P):
    """PD torques u = K_p (alpha* - D theta) - K_d D theta' (eq. 47), model order, with the
    servos' deadband d and torque limit u_max where they are on: the error e = alpha* - D
    theta shrunk by d (no torque inside +-d) and u clipped to +-u_max (``targets``: the
    servos' references where a speed limit is on)."""
    phi = theta[:, :-1] - theta[:, 1:]
    dphi = dtheta[:, :-1] - dtheta[:, 1:]
    error = targets - phi
    band = P.get('servo_band')
    if band is not None and np.any(band > 0):
        error = np.where(band > 0, error - np.clip(error, -band, band), error)
    u = P['K_p'] * error - P['K_d'] * dphi
    limit = P.get('servo_torque')
    if limit is not None and np.any(np.isfinite(limit)):
        u = np.where(np.isfinite(limit), np.clip(u, -limit, limit), u)
    return u


def slew(ref, targets0, targets1, speed, dt):
    """The servos' references at the end of a step: each moves towards its target at most
    at ``speed`` (rad/s; inf: no limit, the reference is the target).

    Exact for a target linear in the step (from ``targets0`` to ``targets1``): the reference
    r (``ref`` at the start) moves at v sgn(alpha* - r) until it meets the target, then
    follows it while the target moves slower than v, else goes on at v in the target's
    direction (a target that overtakes it). So |r1 - r0| <= v dt.

    Returns:
        (r1, limited): the references at the step's end, and where a reference is not at
        its target there (the servo at its speed limit).
    """
    out = np.array(targets1, dtype=float)
    lim = np.isfinite(speed)
    if not np.any(lim):
        return out, np.zeros(out.shape, dtype=bool)
    r, a, b, v = ref[lim], targets0[lim], targets1[lim], speed[lim]
    s = (b - a) / dt  # the target's rate in the step
    gap = a - r
    d = np.sign(gap)
    closing = v - d * s  # how fast the gap closes while r slews towards the target
    never = (d != 0) & ((closing <= 0) | (np.abs(gap) >= closing * dt))
    tau = np.where(d != 0, np.abs(gap) / np.where(closing > 0, closing, 1.0), 0.0)
    met = r + d * v * tau
    ends = np.where(np.abs(s) <= v, b, met + np.sign(s) * v * (dt - tau))
    out[lim] = np.where(never, r + d * v * dt, ends)
    return out, lim & (out != targets1)


def _dt_u(u):
    """D^T u: the joint torques acting on each link."""
    out = np.zeros((u.shape[0], u.shape[1] + 1))
    out[:, :-1] += u
    out[:, 1:] -= u
    return out


def kinematics(theta, dtheta, dp, P):
    """Sines, cosines and link CM velocities of a batch."""
    s, c = np.sin(theta), np.cos(theta)
    Kt = P['Kt']
    dX = np.einsum('nij,nj->ni', Kt, s * dtheta) + dp[:, :1]
    dY = -np.einsum('nij,nj->ni', Kt, c * dtheta) + dp[:, 1:]
    return s, c, dX, dY


def drag_forces(s, c, dX, dY, P):
    """Linear plus quadratic drag (eqs. 37, 41-42) in ``tank``, per link."""
    V = P['current']
    ux, uy = dX - V[:, :1], dY - V[:, 1:]
    vt = c * ux + s * uy  # tangential relative velocity
    vn = -s * ux + c * uy  # normal relative velocity
    wt = vt + np.abs(vt) * vt
    wn = vn + np.abs(vn) * vn
    ft, fn = P['c_t'] * wt, P['c_n'] * wn
    return -ft * c + fn * s, -ft * s - fn * c


def damping_matrix(y, P):
    """-dr/dq' without the joint damping and the Coriolis terms (N, n+2, n+2), symmetric PSD:

    T^T diag(c_t (1 + 2|v_t|)) T + N^T diag(c_n (1 + 2|v_n|)) N + diag(lambda2 +
    2 lambda3 |theta'|), where T and N map q' to the links' tangential and normal
    velocities. The fin's drag against its tiny mass makes this part stiff too, so the
    integrator's W includes it (with it the C-turn error at 2 ms drops tenfold).
    """
    n = P['m'].shape[1]
    theta, _, dtheta, dp = split(y, n)
    s, c, dX, dY = kinematics(theta, dtheta, dp, P)
    V = P['current']
    ux, uy = dX - V[:, :1], dY - V[:, 1:]
    vt = c * ux + s * uy
    vn = -s * ux + c * uy
    Kt = P['Kt']
    sind = s[:, :, None] * c[:, None, :] - c[:, :, None] * s[:, None, :]
    cosd = c[:, :, None] * c[:, None, :] + s[:, :, None] * s[:, None, :]
    T = np.concatenate([-Kt * sind, c[:, :, None], s[:, :, None]], axis=2)
    N = np.concatenate([-Kt * cosd, -s[:, :, None], c[:, :, None]], axis=2)
    ct = P['c_t'] * (1.0 + 2.0 * np.abs(vt))
    cn = P['c_n'] * (1.0 + 2.0 * np.abs(vn))
    C = np.einsum('nki,nk,nkj->nij', T, ct, T) + np.einsum('nki,nk,nkj->nij', N, cn, N)
    idx = np.arange(n)
    C[:, idx, idx] += P['lambda2'] + 2.0 * P['lambda3'] * np.abs(dtheta)
    return C


def near_walls(y, P):
    """(N,) True for a fish with walls whose CM is within its reach of a wall (only then can
    a contact exist)."""
    n = P['m'].shape[1]
    p = y[:, n : n + 2]
    reach = P['wall_reach'][:, None]
    out = np.any((p < reach) | (p > P['tank'] - reach), axis=1)
    return out & (P['walls_on'] > 0)


def wall_points(y, P, s=None, c=None, dX=None, dY=None):
    """Every link end against every wall: a dict of (N, n, 2, 4) arrays (link, end, wall).

    ``pen``: the penetration delta of the surface (skin b) beyond the wall, m (> 0: in
    contact); ``rate``: delta'; ``vt``: the surface point's speed along the wall (T).
    Fish without walls get pen = -inf.
    """
    n = P['m'].shape[1]
    theta, p, dtheta, dp = split(y, n)
    if s is None:
        s, c, dX, dY = kinematics(theta, dtheta, dp, P)
    Kt, half, skin = P['Kt'], P['l'], P['skin']
    X = -np.einsum('nij,nj->ni', Kt, c) + p[:, :1]
    Y = -np.einsum('nij,nj->ni', Kt, s) + p[:, 1:]
    e = ENDS[None, None, :]
    lc, ls = (half * c)[:, :, None], (half * s)[:, :, None]
    w = dtheta[:, :, None]
    px, py = X[:, :, None] + e * lc, Y[:, :, None] + e * ls  # (N, n, 2)
    vx, vy = dX[:, :, None] - e * ls * w, dY[:, :, None] + e * lc * w
    Nx, Ny = WALL_NORMALS[:, 0], WALL_NORMALS[:, 1]
    offset = P['tank'] @ WALL_FAR.T  # (N, 4)
    dist = px[..., None] * Nx + py[..., None] * Ny + offset[:, None, None, :]
    pen = skin[:, :, None, None] - dist
    pen = np.where(P['walls_on'][:, None, None, None] > 0, pen, -np.inf)
    rate = -(vx[..., None] * Nx + vy[..., None] * Ny)
    vt = -vx[..., None] * Ny + vy[..., None] * Nx - skin[:, :, None, None] * w[..., None]
    return {'pen': pen, 'rate': rate, 'vt': vt, 's': s, 'c': c}


def fade(pen, eps):
    """The share (0 to 1) of a contact's stiffness and damping at penetration ``pen``: it
    grows linearly over the first ``eps`` (the model's wall_eps)."""
    return np.clip(pen / eps, 0.0, 1.0)


def wall_normal_force(pts, P):
    """f_n (N, n, 2, 4) = max(0, S(delta) + c fade(delta) delta') where delta > 0, and f_t
    along T. S is k (delta - eps/2) beyond eps and k delta^2 / (2 eps) within it: the
    force and its stiffness k fade(delta) are continuous (so is the integrator's step in
    the state)."""
    k = P['wall_k'][:, None, None, None]
    cw = P['wall_c'][:, None, None, None]
    mu = P['wall_mu'][:, None, None, None]
    vs = P['wall_v_slip'][:, None, None, None]
    eps = P['wall_eps'][:, None, None, None]
    pen, vt = pts['pen'], pts['vt']
    spring = np.where(pen >= eps, k * (pen - 0.5 * eps), k * pen * pen / (2.0 * eps))
    fn = np.where(pen > 0, np.maximum(0.0, spring + cw * fade(pen, eps) * pts['rate']), 0.0)
    ft = -mu * fn * vt / np.sqrt(vt * vt + vs * vs)
    return fn, ft


def wall_link_forces(pts, P):
    """The walls' force on each link (N, n) x and y in ``tank`` and moment about its CM."""
    fn, ft = wall_normal_force(pts, P)
    Nx, Ny = WALL_NORMALS[:, 0], WALL_NORMALS[:, 1]
    Fx = fn * Nx - ft * Ny  # F = f_n N + f_t T, T = (-N_y, N_x)
    Fy = fn * Ny + ft * Nx
    s, c = pts['s'][:, :, None, None], pts['c'][:, :, None, None]
    e = ENDS[None, None, :, None]
    arm = P['l'][:, :, None, None] * e
    moment = arm * (c * Fy - s * Fx) - P['skin'][:, :, None, None] * ft
    return Fx.sum(axis=(2, 3)), Fy.sum(axis=(2, 3)), moment.sum(axis=(2, 3))


def wall_jacobian(y, P, deep):
    """Stiffness K = sum w k A J_n^T and damping C = sum (w c A J_n^T + slope J_t^T J_t)
    (N, n+2, n+2) of the walls, w = fade(deep), ``deep`` (N, n, 2, 4) the deepest
    penetration of each point the step found (at y, its stage point, its end): -dr/dq and
    -dr/dq' of the walls at that depth (without the terms of the rows' own change with q).

    A = J_n - mu sigma J_t, sigma = v_t / sqrt(v_t^2 + v_s^2): the wall's generalised force
    is A f_n, its friction tied to its normal force, so the integrator's implicit part, which
    carries most of a stiff contact's impulse, keeps |friction| <= mu normal as well (with
    J_n alone, the friction of a stiff contact came out twice the Coulomb bound at 1 ms).
    K and C are not symmetric; slope = mu f_n v_s^2 / (v_t^2 + v_s^2)^(3/2)."""
    n = P['m'].shape[1]
    N = y.shape[0]
    pts = wall_points(y, P)
    s, c = pts['s'], pts['c']
    Kt, half = P['Kt'], P['l']
    # dP/dtheta_j of the end e of link i: Kt_ij (s_j, -c_j) + [i = j] e l_i (-s_i, c_i)
    dPx = np.einsum('nij,nj->nij', Kt, s)[:, :, None, :].repeat(2, axis=2)
    dPy = -np.einsum('nij,nj->nij', Kt, c)[:, :, None, :].repeat(2, axis=2)
    idx = np.arange(n)
    dPx[:, idx, :, idx] -= ENDS[None, :] * (half * s).T[:, :, None]
    dPy[:, idx, :, idx] += ENDS[None, :] * (half * c).T[:, :, None]
    Nx, Ny = WALL_NORMALS[:, 0], WALL_NORMALS[:, 1]
    Jn = np.zeros((N, n, 2, 4, n + 2))
    Jn[..., :n] = dPx[:, :, :, None, :] * Nx[:, None] + dPy[:, :, :, None, :] * Ny[:, None]
    Jn[..., n] = Nx
    Jn[..., n + 1] = Ny
    Jt = np.zeros_like(Jn)
    Jt[..., :n] = -dPx[:, :, :, None, :] * Ny[:, None] + dPy[:, :, :, None, :] * Nx[:, None]
    Jt[:, idx, :, :, idx] -= P['skin'].T[:, :, None, None]
    Jt[..., n] = -Ny
    Jt[..., n + 1] = Nx
    fn, _ = wall_normal_force(pts, P)
    vs2 = (P['wall_v_slip'] ** 2)[:, None, None, None]
    mu = P['wall_mu'][:, None, None, None]
    vt = pts['vt']
    slope = mu * fn * vs2 / (vt**2 + vs2) ** 1.5
    A = Jn - (mu * vt / np.sqrt(vt * vt + vs2))[..., None] * Jt
    share = fade(deep, P['wall_eps'][:, None, None, None])
    k = P['wall_k'][:, None, None, None] * share
    cw = P['wall_c'][:, None, None, None] * share
    K = np.einsum('niewa,niew,niewb->nab', A, k, Jn)
    C = np.einsum('niewa,niew,niewb->nab', A, cw, Jn) + np.einsum(
        'niewa,niew,niewb->nab', Jt, slope, Jt
    )
    return K, C


def system(y, u, P):
    """The matrix H (N, n+2, n+2) and right-hand side r (N, n+2) of H q'' = r."""
    n = P['m'].shape[1]
    theta, _, dtheta, dp = split(y, n)
    s, c, dX, dY = kinematics(theta, dtheta, dp, P)
    Kt, G, mu = P['Kt'], P['G'], P['mu_n']
    V = P['current']
    cosd = c[:, :, None] * c[:, None, :] + s[:, :, None] * s[:, None, :]
    sind = s[:, :, None] * c[:, None, :] - c[:, :, None] * s[:, None, :]
    fx, fy = drag_forces(s, c, dX, dY, P)
    # the current's part of the added mass: f = -mu theta' (t . V) n, n = (-sin, cos)
    tV = c * V[:, :1] + s * V[:, 1:]
    fx = fx + mu * dtheta * tV * s
    fy = fy - mu * dtheta * tV * c
    wall_torque = None
    if np.any(near_walls(y, P)):
        pts = wall_points(y, P, s, c, dX, dY)
        wx, wy, wall_torque = wall_link_forces(pts, P)
        fx = fx + wx
        fy = fy + wy
    d2 = dtheta * dtheta
    bx = np.einsum('nij,nj->ni', Kt, c * d2)  # X'' = Ax q'' + bx
    by = np.einsum('nij,nj->ni', Kt, s * d2)
    cn = -s * bx + c * by  # a_n = N q'' + cn
    N_theta = -Kt * cosd
    N = np.concatenate([N_theta, -s[:, :, None], c[:, :, None]], axis=2)  # (N, n, n+2)

    H = np.einsum('nki,nk,nkj->nij', N, mu, N)
    H[:, :n, :n] += G * cosd
    idx = np.arange(n)
    H[:, idx, idx] += P['J1']
    H[:, n, n] += P['m_total']
    H[:, n + 1, n + 1] += P['m_total']

    r = -np.einsum('nki,nk->ni', N, mu * cn)
    r[:, :n] += (
        s * np.einsum('nji,nj->ni', Kt, fx)
        - c * np.einsum('nji,nj->ni', Kt, fy)
        - np.einsum('nij,nj->ni', G * sind, d2)
        + _dt_u(u)
        - P['lambda2'] * dtheta
        - P['lambda3'] * np.abs(dtheta) * dtheta
    )
    if wall_torque is not None:
        r[:, :n] += wall_torque
    r[:, n] += fx.sum(axis=1) - np.einsum('ni,ni->n', P['m'], bx)
    r[:, n + 1] += fy.sum(axis=1) - np.einsum('ni,ni->n', P['m'], by)
    return H, r


def accelerations(y, u, P):
    """q'' = [theta''; p''] of a batch of states under joint torques u (model order)."""
    H, r = system(y, u, P)
    return np.linalg.solve(H, r[..., None])[..., 0]


def derivative(y, targets, P):
    """y' of a batch under PD control towards ``targets`` (model-order joint angles)."""
    n = P['m'].shape[1]
    theta, _, dtheta, _ = split(y, n)
    u = joint_torques(theta, dtheta, targets, P)
    return np.concatenate([y[:, n + 2 :], accelerations(y, u, P)], axis=1)


def pd_matrices(P):
    """D^T K_p D and D^T K_d D (N, n, n): the stiff part the integrator treats implicitly."""
    out = []
    for key in ('K_p', 'K_d'):
        k = P[key]
        N, nj = k.shape
        M = np.zeros((N, nj + 1, nj + 1))
        i = np.arange(nj)
        M[:, i, i] += k
        M[:, i + 1, i + 1] += k
        M[:, i, i + 1] -= k
        M[:, i + 1, i] -= k
        out.append(M)
    return out


GAMMA = 1.0 + 1.0 / np.sqrt(2.0)


def ros2_step(y, targets0, targets1, P, dt, pd=None, info=None):
    """One step of Verwer's second-order L-stable Rosenbrock-W method (ROS2).

    y_(n+1) = y_n + 3/2 dt k1 + 1/2 dt k2, (I - g dt W) k1 = F(y_n),
    (I - g dt W) k2 = F(y_n + dt k1) - 2 k1, g = 1 + 1/sqrt(2). ROS2 keeps order 2 for any
    matrix W; here W is the Jacobian of the stiff parts: the PD torques (the fin's tiny
    inertia against K_p and K_d), the drag and fluid-torque damping
    (:func:`damping_matrix`, C) and the wall contacts (:func:`wall_jacobian`: Kw, Cw), so
    the linear solve for each stage is

        (H + g dt (C + Cw + Kd') + g^2 dt^2 (Kp' + Kw)) k_v = H F_v - g dt (Kp' + Kw) F_q,
        k_q = F_q + g dt k_v

    with Kp' = D^T K_p D on the theta block, an SPD system solved by Cholesky (by LU for a
    fish with a contact in W: friction makes Kw and Cw unsymmetric).
    ``targets0`` and ``targets1`` are the joint targets at the start and the end of the
    step. The targets move, so F depends on t: W gets the time column
    dF/dt = H^-1 D^T K_p alpha*' (t taken as a state with t' = 1), which adds +g dF/dt to
    the first stage and -g dF/dt to the second. Without it the method drops to first order
    on this stiff, forced system (20 % speed error at 2 ms instead of well under 1 %).

    W holds each contact at the deepest penetration the step finds: at y_n, and a step
    whose stage point or end goes deeper (a larger fade) is done again with that depth (up
    to MAX_CONTACT_REDOS times). ``info``, a dict, receives ``pen_end``: the penetrations
    (N, n, 2, 4) at the step's end (None when no fish is near a wall) and ``deep``: the
    deepest found (or None).
    """
    shape = P['tank'].shape[:1] + (P['m'].shape[1], 2, 4)
    eps = P['wall_eps'][:, None, None, None]
    deep = None
    near0 = near_walls(y, P)
    if np.any(near0):
        deep = np.where(near0[:, None, None, None], wall_points(y, P)['pen'], -1.0)
    active = pd_activity(y, targets0, P) if servo_pd(P) else None
    for _ in range(MAX_CONTACT_REDOS + 1):
        pd_step, gain = (pd, None) if active is None else _active_pd(P, active)
        y_new, y1 = _ros2_attempt(y, targets0, targets1, P, dt, pd_step, deep, gain)
        grew = False
        if active is not None:
            more = [
                a | b | c
                for a, b, c in zip(
                    active,
                    pd_activity(y1, targets1, P),
                    pd_activity(y_new, targets1, P),
                    strict=True,
                )
            ]
            grew = any(np.any(m != a) for m, a in zip(more, active, strict=True))
            active = more
        near1, near2 = near_walls(y1, P), near_walls(y_new, P)
        pen_end = wall_points(y_new, P)['pen'] if np.any(near2) else None
        if not (np.any(near1) or np.any(near2)):
            if grew:
                continue
            break
        found = np.full(shape, -1.0) if deep is None else deep
        if np.any(near1):
            found = np.maximum(
                found, np.where(near1[:, None, None, None], wall_points(y1, P)['pen'], -1.0)
            )
        if pen_end is not None:
            found = np.maximum(found, np.where(near2[:, None, None, None], pen_end, -1.0))
        old = np.zeros(shape) if deep is None else fade(deep, eps)
        deep = found
        if not (np.any(fade(found, eps) > old) or grew):
            break
    if info is not None:
        info['pen_end'] = pen_end
        info['deep'] = deep
    return y_new


def servo_pd(P):
    """True when a fish of the batch has a servo with a deadband or a torque limit."""
    return bool(np.any(P['servo_band'] > 0) or np.any(np.isfinite(P['servo_torque'])))


def pd_activity(y, targets, P):
    """Where the PD's stiffness K_p and its damping K_d act at state y ((N, n-1) each): the
    damping wherever the torque is inside its limit, the stiffness there and outside the
    deadband. The integrator's W takes them where they act somewhere in the step (a saturated
    or banded joint is not stiff: a W that held it stiff would slow it down by 1 + g dt
    K / J, twenty times for the fin at 1 ms)."""
    n = P['m'].shape[1]
    theta, _, dtheta, _ = split(y, n)
    error = targets - (theta[:, :-1] - theta[:, 1:])
    band, limit = P['servo_band'], P['servo_torque']
    shrunk = np.where(band > 0, error - np.clip(error, -band, band), error)
    u = P['K_p'] * shrunk - P['K_d'] * (dtheta[:, :-1] - dtheta[:, 1:])
    free = ~(np.abs(u) > limit)
    return free & ((band <= 0) | (np.abs(error) > band)), free


def _active_pd(P, active):
    """The PD matrices of W and the stiffness per joint with only the acting gains."""
    gain = P['K_p'] * active[0]
    return pd_matrices({'K_p': gain, 'K_d': P['K_d'] * active[1]}), gain


def _ros2_attempt(y, targets0, targets1, P, dt, pd, deep, gain=None):
    """One ROS2 step with the walls in W at the depths ``deep``; returns (y_(n+1),
    y_n + dt k1). ``gain``: the PD stiffness per joint that W holds (default K_p)."""
    n = P['m'].shape[1]
    Kp, Kd = pd if pd is not None else pd_matrices(P)
    theta, _, dtheta, _ = split(y, n)
    u0 = joint_torques(theta, dtheta, targets0, P)
    H0, r0 = system(y, u0, P)
    g = GAMMA * dt
    W = H0 + g * damping_matrix(y, P)
    W[:, :n, :n] += g * Kd + g * g * Kp
    Kw = None
    if deep is not None and np.any(deep > 0):
        Kw, Cw = wall_jacobian(y, P, deep)
        W += g * Cw + g * g * Kw
        touching = np.any(deep > 0, axis=(1, 2, 3))
        free = ~touching
        Wc = np.linalg.cholesky(W[free])
    else:
        Wc = np.linalg.cholesky(W)

    def solve(rhs):
        if Kw is None:
            return _cho_solve(Wc, rhs)
        out = np.empty_like(rhs)
        out[free] = _cho_solve(Wc, rhs[free])
        out[touching] = np.linalg.solve(W[touching], rhs[touching][..., None])[..., 0]
        return out

    # dF/dt: the targets move (linearly within the step); the time column of W (see doc)
    Ft = _dt_u((P['K_p'] if gain is None else gain) * (targets1 - targets0) / dt)

    def stage(Fq, HFv, sign):
        rhs = HFv.copy()
        rhs[:, :n] -= g * np.einsum('nij,nj->ni', Kp, Fq[:, :n])
        if Kw is not None:
            rhs -= g * np.einsum('nij,nj->ni', Kw, Fq)
        rhs[:, :n] += sign * g * Ft
        kv = solve(rhs)
        return np.concatenate([Fq + g * kv, kv], axis=1)

    F1q = y[:, n + 2 :]
    k1 = stage(F1q, r0, 1.0)
    y1 = y + dt * k1
    theta1, _, dtheta1, _ = split(y1, n)
    u1 = joint_torques(theta1, dtheta1, targets1, P)
    H1, r1 = system(y1, u1, P)
    a1 = np.linalg.solve(H1, r1[..., None])[..., 0]
    F2q = y1[:, n + 2 :] - 2.0 * k1[:, : n + 2]
    F2v = a1 - 2.0 * k1[:, n + 2 :]
    k2 = stage(F2q, np.einsum('nij,nj->ni', H0, F2v), -1.0)
    return y + dt * (1.5 * k1 + 0.5 * k2), y1


def _cho_solve(L, b):
    z = np.linalg.solve(L, b[..., None])
    return np.linalg.solve(np.swapaxes(L, -1, -2), z)[..., 0]


def rk4_step(y, targets0, targets1, P, dt):
    """Classic explicit RK4 (for comparison: it goes unstable on this stiff system)."""
    tm = 0.5 * (targets0 + targets1)
    k1 = derivative(y, targets0, P)
    k2 = derivative(y + 0.5 * dt * k1, tm, P)
    k3 = derivative(y + 0.5 * dt * k2, tm, P)
    k4 = derivative(y + dt * k3, targets1, P)
    return y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
