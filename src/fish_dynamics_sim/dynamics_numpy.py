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

where the added mass f_A = -mu (a_n + theta' t.V) n (normal only, model.md) enters H through
N^T mu N. Because m^T Kt = 0, the inertia part is block diagonal: H_theta,theta has entries
G_ij cos(theta_i - theta_j) and H_pp = m_total I; only added mass couples them.

Every function takes arrays with a leading batch axis (N fish) and a parameter dict ``P``
from :func:`pack` whose arrays also lead with N, so each fish may have its own parameters.
"""

import numpy as np

#: Per-fish parameter arrays the kernels use (all in model order).
PARAM_KEYS = ('m', 'J1', 'c_t', 'c_n', 'mu_n', 'lambda2', 'lambda3', 'K_p', 'K_d',
              'current', 'm_total', 'Kt', 'G')


def pack(models):
    """Stack the constants of one or more :class:`FishModel` (same link count) for kernels."""
    models = list(models)
    n = {mdl.n for mdl in models}
    if len(n) != 1:
        raise ValueError(f'every fish of a batch needs the same number of links, got {n}')
    out = {}
    for key in PARAM_KEYS:
        if key == 'J1':
            values = [mdl.J + mdl.lambda1 for mdl in models]
        else:
            values = [getattr(mdl, key) for mdl in models]
        out[key] = np.ascontiguousarray(np.stack([np.asarray(v, dtype=float) for v in values]))
    return out


def split(y, n):
    """Views theta, p, theta', p' of a batch of states (N, 2n + 4)."""
    return y[:, :n], y[:, n:n + 2], y[:, n + 2:2 * n + 2], y[:, 2 * n + 2:]


def joint_torques(theta, dtheta, targets, P):
    """PD torques u = K_p (alpha* - D theta) - K_d D theta' (eq. 47), model order."""
    phi = theta[:, :-1] - theta[:, 1:]
    dphi = dtheta[:, :-1] - dtheta[:, 1:]
    return P['K_p'] * (targets - phi) - P['K_d'] * dphi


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
    r[:, :n] += (s * np.einsum('nji,nj->ni', Kt, fx) - c * np.einsum('nji,nj->ni', Kt, fy)
                 - np.einsum('nij,nj->ni', G * sind, d2)
                 + _dt_u(u) - P['lambda2'] * dtheta - P['lambda3'] * np.abs(dtheta) * dtheta)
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
    return np.concatenate([y[:, n + 2:], accelerations(y, u, P)], axis=1)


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


def ros2_step(y, targets0, targets1, P, dt, pd=None):
    """One step of Verwer's second-order L-stable Rosenbrock-W method (ROS2).

    y_(n+1) = y_n + 3/2 dt k1 + 1/2 dt k2, (I - g dt W) k1 = F(y_n),
    (I - g dt W) k2 = F(y_n + dt k1) - 2 k1, g = 1 + 1/sqrt(2). ROS2 keeps order 2 for any
    matrix W; here W is the Jacobian of the stiff parts: the PD torques (the fin's tiny
    inertia against K_p and K_d) and the drag and fluid-torque damping
    (:func:`damping_matrix`, C), so the linear solve for each stage is

        (H + g dt (C + Kd') + g^2 dt^2 Kp') k_v = H F_v - g dt Kp' F_q,  k_q = F_q + g dt k_v

    with Kp' = D^T K_p D on the theta block, an SPD system solved by Cholesky.
    ``targets0`` and ``targets1`` are the joint targets at the start and the end of the
    step. The targets move, so F depends on t: W gets the time column
    dF/dt = H^-1 D^T K_p alpha*' (t taken as a state with t' = 1), which adds +g dF/dt to
    the first stage and -g dF/dt to the second. Without it the method drops to first order
    on this stiff, forced system (20 % speed error at 2 ms instead of well under 1 %).
    """
    n = P['m'].shape[1]
    Kp, Kd = pd if pd is not None else pd_matrices(P)
    theta, _, dtheta, _ = split(y, n)
    u0 = joint_torques(theta, dtheta, targets0, P)
    H0, r0 = system(y, u0, P)
    g = GAMMA * dt
    W = H0 + g * damping_matrix(y, P)
    W[:, :n, :n] += g * Kd + g * g * Kp
    Wc = np.linalg.cholesky(W)

    # dF/dt: the targets move (linearly within the step); the time column of W (see doc)
    Ft = _dt_u(P['K_p'] * (targets1 - targets0) / dt)

    def stage(Fq, HFv, sign):
        rhs = HFv.copy()
        rhs[:, :n] -= g * np.einsum('nij,nj->ni', Kp, Fq[:, :n])
        rhs[:, :n] += sign * g * Ft
        kv = _cho_solve(Wc, rhs)
        return np.concatenate([Fq + g * kv, kv], axis=1)

    F1q = y[:, n + 2:]
    k1 = stage(F1q, r0, 1.0)
    y1 = y + dt * k1
    theta1, _, dtheta1, _ = split(y1, n)
    u1 = joint_torques(theta1, dtheta1, targets1, P)
    H1, r1 = system(y1, u1, P)
    a1 = np.linalg.solve(H1, r1[..., None])[..., 0]
    F2q = y1[:, n + 2:] - 2.0 * k1[:, :n + 2]
    F2v = a1 - 2.0 * k1[:, n + 2:]
    k2 = stage(F2q, np.einsum('nij,nj->ni', H0, F2v), -1.0)
    return y + dt * (1.5 * k1 + 0.5 * k2)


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
