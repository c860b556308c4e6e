"""The equations of motion and the ROS2 integrator as numba kernels (the fast backend).

Same mathematics as :mod:`fish_dynamics_sim.dynamics_numpy` (read that module's doc for the
derivation), written as explicit loops so numba compiles one fish's step into a few
microseconds; :func:`integrate` runs a batch of fish in parallel over the machine's cores.
The tests run both backends against the same brute-force solve and against each other.
The walls are the same penalty contact as there (see dynamics_numpy's doc); a contact point
is indexed (link * 2 + end) * 4 + wall, ends rear then front, walls x = 0, x = L, y = 0,
y = W. The servos too (dynamics_numpy.joint_torques and slew): a limit that is off is
skipped, so with every servo off each step is the PD's alone.
"""

import math
import os
import subprocess
import sys

import numpy as np

from fish_dynamics_sim.dynamics_numpy import CONTACT_RELEASE_M, MAX_CONTACT_REDOS
from fish_dynamics_sim.errors import ModelError, SimulationError

try:
    import numba
    from numba import njit, prange
except ImportError:  # the numpy backend stands in
    numba = None

GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
#: Error codes of :func:`integrate` per fish.
OK, NON_FINITE = 0, 1
#: The compiled batch loops :func:`integrate` can run.
KERNELS = ('serial', 'parallel')
#: Largest link angular rate, rad/s, taken as a sign the integration has diverged.
RATE_LIMIT = 1.0e5


def _system(
    y,
    u,
    n,
    m,
    J1,
    c_t,
    c_n,
    mu,
    lam2,
    lam3,
    V,
    m_total,
    Kt,
    G,
    wall,
    s,
    c,
    dX,
    dY,
    fx,
    fy,
    bx,
    by,
    cn,
    Nm,
    H,
    r,
    with_normal_map,
    pen,
    rate,
    vtan,
    tq,
):
    """Fill H ((n+2) x (n+2), lower triangle) and r (n+2) of H q'' = r for one fish (see
    dynamics_numpy). ``Nm`` (the normal-velocity map) is filled when added mass needs it
    or ``with_normal_map`` is set. ``wall`` holds the walls (see :func:`_near_walls`); when
    the fish is near one, ``pen``, ``rate`` and ``vtan`` are left with its contact points
    (see :func:`_wall_points`)."""
    size = n + 2
    sw = fx  # scratch: fx, fy are written only after their last use below
    cw = fy
    for i in range(n):
        s[i] = math.sin(y[i])
        c[i] = math.cos(y[i])
        w = y[size + i]
        sw[i] = s[i] * w
        cw[i] = c[i] * w
    for i in range(n):
        ax = 0.0
        ay = 0.0
        gx = 0.0
        gy = 0.0
        for j in range(n):
            k = Kt[i, j]
            w = y[size + j]
            ax += k * sw[j]
            ay += k * cw[j]
            gx += k * cw[j] * w
            gy += k * sw[j] * w
        dX[i] = ax + y[2 * n + 2]
        dY[i] = -ay + y[2 * n + 3]
        bx[i] = gx
        by[i] = gy
    any_mu = False
    for i in range(n):
        ux = dX[i] - V[0]
        uy = dY[i] - V[1]
        vt = c[i] * ux + s[i] * uy
        vn = -s[i] * ux + c[i] * uy
        ft = c_t[i] * (vt + abs(vt) * vt)
        fn = c_n[i] * (vn + abs(vn) * vn)
        w = mu[i] * y[size + i] * (c[i] * V[0] + s[i] * V[1])
        fx[i] = -ft * c[i] + fn * s[i] + w * s[i]
        fy[i] = -ft * s[i] - fn * c[i] - w * c[i]
        cn[i] = -s[i] * bx[i] + c[i] * by[i]
        if mu[i] != 0.0:
            any_mu = True
    near = _near_walls(y, n, wall)
    if near:
        _wall_points(y, n, Kt, wall, s, c, dX, dY, pen, rate, vtan)
        _wall_forces(n, wall, s, c, pen, rate, vtan, fx, fy, tq)
    for a in range(size):
        r[a] = 0.0
        for b in range(a + 1):
            H[a, b] = 0.0
    if any_mu or with_normal_map:
        for i in range(n):
            for j in range(n):
                Nm[i, j] = -Kt[i, j] * (c[i] * c[j] + s[i] * s[j])
            Nm[i, n] = -s[i]
            Nm[i, n + 1] = c[i]
    if any_mu:
        for k in range(n):
            if mu[k] != 0.0:
                for a in range(size):
                    va = mu[k] * Nm[k, a]
                    r[a] -= va * cn[k]
                    for b in range(a + 1):
                        H[a, b] += va * Nm[k, b]
    sx = 0.0
    sy = 0.0
    for i in range(n):
        # theta rows: s_i (Kt^T f_x)_i - c_i (Kt^T f_y)_i + D^T u - fluid torque
        kfx = 0.0
        kfy = 0.0
        for j in range(n):
            kfx += Kt[j, i] * fx[j]
            kfy += Kt[j, i] * fy[j]
        wi = y[size + i]
        torque = 0.0
        if i < n - 1:
            torque += u[i]
        if i > 0:
            torque -= u[i - 1]
        r[i] += s[i] * kfx - c[i] * kfy + torque - lam2[i] * wi - lam3[i] * abs(wi) * wi
        if near:
            r[i] += tq[i]
        # inertia G_ij cos(theta_i - theta_j) and Coriolis -G_ij sin(theta_i - theta_j) w_j^2,
        # from the lower triangle (G symmetric, the sine antisymmetric)
        for j in range(i):
            cd = c[i] * c[j] + s[i] * s[j]
            sd = G[i, j] * (s[i] * c[j] - c[i] * s[j])
            H[i, j] += G[i, j] * cd
            wj = y[size + j]
            r[i] -= sd * wj * wj
            r[j] += sd * wi * wi
        H[i, i] += G[i, i] + J1[i]
        sx += fx[i] - m[i] * bx[i]
        sy += fy[i] - m[i] * by[i]
    r[n] += sx
    r[n + 1] += sy
    H[n, n] += m_total
    H[n + 1, n + 1] += m_total


# The walls of one fish as one array (dynamics_numpy.wall_table): walls_on, L, W, reach,
# k, c, mu, v_s, eps, then the half lengths l (n) and the half-widths b (n), model order.
def _near_walls(y, n, wall):
    """True when the fish has walls and its CM is within its reach of one (a fish without
    walls has them at infinity, see dynamics_numpy.wall_table: one code path for both)."""
    reach = wall[3]
    px = y[n]
    py = y[n + 1]
    return px < reach or px > wall[1] - reach or py < reach or py > wall[2] - reach


def _kinematics(y, n, Kt, s, c, dX, dY):
    """Sines, cosines and link CM velocities of one state (as _system computes them)."""
    size = n + 2
    for i in range(n):
        s[i] = math.sin(y[i])
        c[i] = math.cos(y[i])
    for i in range(n):
        ax = 0.0
        ay = 0.0
        for j in range(n):
            w = y[size + j]
            ax += Kt[i, j] * (s[j] * w)
            ay += Kt[i, j] * (c[j] * w)
        dX[i] = ax + y[2 * n + 2]
        dY[i] = -ay + y[2 * n + 3]


def _wall_points(y, n, Kt, wall, s, c, dX, dY, pen, rate, vt):
    """Penetration delta, its rate and the tangential speed of the surface point of every
    link end against every wall (see dynamics_numpy.wall_points)."""
    length = wall[1]
    width = wall[2]
    for i in range(n):
        X = y[n]
        Y = y[n + 1]
        for j in range(n):
            X -= Kt[i, j] * c[j]
            Y -= Kt[i, j] * s[j]
        w = y[n + 2 + i]
        half = wall[9 + i]
        b = wall[9 + n + i]
        for e in range(2):
            sg = 2.0 * e - 1.0
            lc = sg * half * c[i]
            ls = sg * half * s[i]
            px = X + lc
            py = Y + ls
            vx = dX[i] - ls * w
            vy = dY[i] + lc * w
            k = (i * 2 + e) * 4
            pen[k] = b - px  # x = 0: N = (1, 0), T = (0, 1)
            rate[k] = -vx
            vt[k] = vy - b * w
            pen[k + 1] = b - (length - px)  # x = L: N = (-1, 0), T = (0, -1)
            rate[k + 1] = vx
            vt[k + 1] = -vy - b * w
            pen[k + 2] = b - py  # y = 0: N = (0, 1), T = (-1, 0)
            rate[k + 2] = -vy
            vt[k + 2] = -vx - b * w
            pen[k + 3] = b - (width - py)  # y = W: N = (0, -1), T = (1, 0)
            rate[k + 3] = vy
            vt[k + 3] = vx - b * w


def _wall_normal(k):
    """The inward normal (x, y) of the wall of contact point k."""
    side = k % 4
    if side == 0:
        return 1.0, 0.0
    if side == 1:
        return -1.0, 0.0
    if side == 2:
        return 0.0, 1.0
    return 0.0, -1.0


def _fade(pen, eps):
    """The share of a contact's stiffness and damping at penetration pen (0 to 1 over eps)."""
    if pen <= 0.0:
        return 0.0
    return min(pen / eps, 1.0)


def _normal_force(pen, rate, stiff, damp, eps):
    """f_n of a point in contact (see dynamics_numpy.wall_normal_force)."""
    if pen >= eps:
        spring = stiff * (pen - 0.5 * eps)
    else:
        spring = stiff * pen * pen / (2.0 * eps)
    return max(0.0, spring + damp * _fade(pen, eps) * rate)


def _wall_forces(n, wall, s, c, pen, rate, vt, fx, fy, tq):
    """Add the contact forces to the link forces fx, fy; their moments into tq."""
    stiff = wall[4]
    damp = wall[5]
    mu = wall[6]
    vs = wall[7]
    eps = wall[8]
    for i in range(n):
        tq[i] = 0.0
        for k in range(i * 8, i * 8 + 8):
            if pen[k] > 0.0:
                fn = _normal_force(pen[k], rate[k], stiff, damp, eps)
                ft = -mu * fn * vt[k] / math.sqrt(vt[k] * vt[k] + vs * vs)
                nx, ny = _wall_normal(k)
                Fx = fn * nx - ft * ny
                Fy = fn * ny + ft * nx
                fx[i] += Fx
                fy[i] += Fy
                arm = (2.0 * ((k // 4) % 2) - 1.0) * wall[9 + i]
                tq[i] += arm * (c[i] * Fy - s[i] * Fx) - wall[9 + n + i] * ft


def _deepen(n, pen, deep, eps):
    """deep = max(deep, pen) per point; return how many points' fade grew."""
    grew = 0
    for k in range(8 * n):
        if pen[k] > deep[k]:
            if _fade(pen[k], eps) > _fade(deep[k], eps):
                grew += 1
            deep[k] = pen[k]
    return grew


def _add_wall_jacobian(n, Kt, wall, s, c, pen, rate, vt, deep, W, Kw, g, jn, jt, av):
    """W += g Cw + g^2 Kw and Kw = sum k A J_n^T, both full (unsymmetric) matrices, over the
    points the step found in a wall, each faded by its deepest penetration ``deep`` (see
    dynamics_numpy.wall_jacobian); s, c, pen, rate, vt of the step's start. W comes in as a
    lower triangle and leaves full."""
    size = n + 2
    stiff = wall[4]
    damp = wall[5]
    mu = wall[6]
    vs = wall[7]
    eps = wall[8]
    for a in range(size):
        for b in range(a):
            W[b, a] = W[a, b]
        for b in range(size):
            Kw[a, b] = 0.0
    for k in range(8 * n):
        share = _fade(deep[k], eps)
        if share == 0.0:
            continue
        i = k // 8
        sg = 2.0 * ((k // 4) % 2) - 1.0
        nx, ny = _wall_normal(k)
        for j in range(n):
            dpx = Kt[i, j] * s[j]
            dpy = -Kt[i, j] * c[j]
            if j == i:
                dpx -= sg * wall[9 + i] * s[i]
                dpy += sg * wall[9 + i] * c[i]
            jn[j] = nx * dpx + ny * dpy
            jt[j] = -ny * dpx + nx * dpy
        jt[i] -= wall[9 + n + i]
        jn[n] = nx
        jn[n + 1] = ny
        jt[n] = -ny
        jt[n + 1] = nx
        slope = 0.0
        if pen[k] > 0.0:
            fn = _normal_force(pen[k], rate[k], stiff, damp, eps)
            slope = mu * fn * vs * vs / (vt[k] * vt[k] + vs * vs) ** 1.5
        sigma = mu * vt[k] / math.sqrt(vt[k] * vt[k] + vs * vs)
        for a in range(size):
            av[a] = jn[a] - sigma * jt[a]
        wn = share * (g * damp + g * g * stiff)
        wt = g * slope
        ks = share * stiff
        for a in range(size):
            for b in range(size):
                W[a, b] += wn * av[a] * jn[b] + wt * jt[a] * jt[b]
                Kw[a, b] += ks * av[a] * jn[b]


def _mat_times(A, x, size, out, scale):
    """out -= scale * A x, A a full matrix."""
    for a in range(size):
        v = 0.0
        for b in range(size):
            v += A[a, b] * x[b]
        out[a] -= scale * v


def _lu(A, piv, size):
    """In-place LU factorisation with partial pivoting; False if A is singular."""
    for j in range(size):
        p = j
        big = abs(A[j, j])
        for i in range(j + 1, size):
            if abs(A[i, j]) > big:
                big = abs(A[i, j])
                p = i
        if not big > 0.0:
            return False
        piv[j] = p
        if p != j:
            for b in range(size):
                tmp = A[j, b]
                A[j, b] = A[p, b]
                A[p, b] = tmp
        inv = 1.0 / A[j, j]
        for i in range(j + 1, size):
            A[i, j] *= inv
            f = A[i, j]
            for b in range(j + 1, size):
                A[i, b] -= f * A[j, b]
    return True


def _lu_solve(A, piv, b, x, size):
    """Solve A x = b with the factor of :func:`_lu`."""
    for i in range(size):
        x[i] = b[i]
    for j in range(size):
        p = piv[j]
        if p != j:
            tmp = x[j]
            x[j] = x[p]
            x[p] = tmp
    for i in range(size):
        v = x[i]
        for k in range(i):
            v -= A[i, k] * x[k]
        x[i] = v
    for i in range(size - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, size):
            v -= A[i, k] * x[k]
        x[i] = v / A[i, i]


def _add_damping(y, n, Kt, c_t, c_n, lam2, lam3, V, s, c, dX, dY, Nm, Tm, W, g):
    """W += g C, C = T^T diag(c_t') T + N^T diag(c_n') N + diag(lambda2 + 2 lambda3 |w|)
    (see dynamics_numpy.damping_matrix); uses s, c, dX, dY, Nm left by _system."""
    size = n + 2
    for i in range(n):
        for j in range(n):
            Tm[i, j] = -Kt[i, j] * (s[i] * c[j] - c[i] * s[j])
        Tm[i, n] = c[i]
        Tm[i, n + 1] = s[i]
    for k in range(n):
        ux = dX[k] - V[0]
        uy = dY[k] - V[1]
        ct = g * c_t[k] * (1.0 + 2.0 * abs(c[k] * ux + s[k] * uy))
        cn = g * c_n[k] * (1.0 + 2.0 * abs(-s[k] * ux + c[k] * uy))
        for a in range(size):  # lower triangle only: the factorisation reads no more
            ta = ct * Tm[k, a]
            na = cn * Nm[k, a]
            for b in range(a + 1):
                W[a, b] += ta * Tm[k, b] + na * Nm[k, b]
    for i in range(n):
        W[i, i] += g * (lam2[i] + 2.0 * lam3[i] * abs(y[n + 2 + i]))


def _ldlt(A, size):
    """In-place LDL^T factorisation of a symmetric positive definite matrix (no square
    roots): unit lower L below the diagonal, D on it. False if a pivot is not > 0."""
    for j in range(size):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k] * A[k, k]
        if not d > 0.0:
            return False
        A[j, j] = d
        inv = 1.0 / d
        for i in range(j + 1, size):
            v = A[i, j]
            for k in range(j):
                v -= A[i, k] * A[j, k] * A[k, k]
            A[i, j] = v * inv
    return True


def _ldlt_solve(L, b, x, size):
    """Solve (L D L^T) x = b with the factor of :func:`_ldlt`."""
    for i in range(size):
        v = b[i]
        for k in range(i):
            v -= L[i, k] * x[k]
        x[i] = v
    for i in range(size):
        x[i] /= L[i, i]
    for i in range(size - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, size):
            v -= L[k, i] * x[k]
        x[i] = v


def _solve(W, piv, b, x, size, lu):
    """Solve W x = b with W factorised by _lu (``lu``) or _ldlt."""
    if lu:
        _lu_solve(W, piv, b, x, size)
    else:
        _ldlt_solve(W, b, x, size)


def _torques(y, target, n, K_p, K_d, band, limit, u):
    """The PD torques with the servos' deadband and torque limit where they are on (see
    dynamics_numpy.joint_torques)."""
    for j in range(n - 1):
        phi = y[j] - y[j + 1]
        dphi = y[n + 2 + j] - y[n + 2 + j + 1]
        error = target[j] - phi
        if band[j] > 0.0:
            if error > band[j]:
                error -= band[j]
            elif error < -band[j]:
                error += band[j]
            else:
                error = 0.0
        torque = K_p[j] * error - K_d[j] * dphi
        if torque > limit[j]:
            torque = limit[j]
        elif torque < -limit[j]:
            torque = -limit[j]
        u[j] = torque


def _pd_activate(y, target, n, K_p, K_d, band, limit, act_p, act_d):
    """Mark where the PD's stiffness and damping act at y (see dynamics_numpy.pd_activity);
    return how many were newly marked."""
    grew = 0
    for j in range(n - 1):
        error = target[j] - (y[j] - y[j + 1])
        shrunk = error
        if band[j] > 0.0:
            if error > band[j]:
                shrunk = error - band[j]
            elif error < -band[j]:
                shrunk = error + band[j]
            else:
                shrunk = 0.0
        torque = K_p[j] * shrunk - K_d[j] * (y[n + 2 + j] - y[n + 3 + j])
        if abs(torque) > limit[j]:
            continue
        if act_d[j] == 0:
            act_d[j] = 1
            grew += 1
        if act_p[j] == 0 and (band[j] <= 0.0 or abs(error) > band[j]):
            act_p[j] = 1
            grew += 1
    return grew


def _add_pd(Wn, Wb, kp_w, kd_w, g, n, size):
    """Wb = Wn + g Kd' + g^2 Kp' on the theta block (lower triangles), gains kp_w, kd_w."""
    for a in range(size):
        for b in range(a + 1):
            Wb[a, b] = Wn[a, b]
    for j in range(n - 1):
        w = g * kd_w[j] + g * g * kp_w[j]
        Wb[j, j] += w
        Wb[j + 1, j + 1] += w
        Wb[j + 1, j] -= w


def _slew(ref, target0, target1, speed, dt):
    """A servo's reference at the end of a step (see dynamics_numpy.slew), speed finite."""
    s = (target1 - target0) / dt
    gap = target0 - ref
    d = 0.0
    if gap > 0.0:
        d = 1.0
    elif gap < 0.0:
        d = -1.0
    tau = 0.0
    if d != 0.0:
        closing = speed - d * s
        if closing <= 0.0 or abs(gap) >= closing * dt:
            return ref + d * speed * dt
        tau = abs(gap) / closing
    if abs(s) <= speed:
        return target1
    sign = 1.0 if s > 0.0 else -1.0
    return ref + d * speed * tau + sign * speed * (dt - tau)


def _interp_targets(times, table, t, out):
    """Linear interpolation of a (T, n-1) target table at t (held beyond its ends)."""
    T = times.shape[0]
    if t <= times[0] or T == 1:
        for j in range(table.shape[1]):
            out[j] = table[0, j]
        return
    if t >= times[T - 1]:
        for j in range(table.shape[1]):
            out[j] = table[T - 1, j]
        return
    lo, hi = 0, T - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if times[mid] <= t:
            lo = mid
        else:
            hi = mid
    w = (t - times[lo]) / (times[hi] - times[lo])
    for j in range(table.shape[1]):
        out[j] = (1.0 - w) * table[lo, j] + w * table[hi, j]


def _kp_times(K_p, x, n, out, scale):
    """out[:n] -= scale * (D^T K_p D) x[:n]."""
    for j in range(n - 1):
        d = K_p[j] * (x[j] - x[j + 1]) * scale
        out[j] -= d
        out[j + 1] += d


def _add_target_rate(K_p, tg0, tg1, dt, n, out, scale):
    """out[:n] += scale * D^T (K_p (tg1 - tg0) / dt): the time column of W."""
    for j in range(n - 1):
        d = K_p[j] * (tg1[j] - tg0[j]) / dt * scale
        out[j] += d
        out[j + 1] -= d


def _integrate_one(
    y,
    times,
    table,
    n,
    m,
    J1,
    c_t,
    c_n,
    mu,
    lam2,
    lam3,
    K_p,
    K_d,
    V,
    m_total,
    Kt,
    G,
    wall,
    speed,
    limit,
    band,
    t0,
    dt,
    n_steps,
    record_every,
    rec_y,
    rec_u,
    touching,
    ref,
    rec_r,
    limited,
):
    """Integrate one fish; returns (status, steps done, records, wall contacts counted).

    ``touching`` (n, int8) holds which links touch a wall, kept between runs for the count;
    ``ref`` (n-1) the servos' references (changed in place), ``limited`` (n-1) counts the
    steps each was held back by its speed limit.
    """
    size = n + 2
    dim = 2 * n + 4
    s = np.empty(n)
    c = np.empty(n)
    dX = np.empty(n)
    dY = np.empty(n)
    fx = np.empty(n)
    fy = np.empty(n)
    bx = np.empty(n)
    by = np.empty(n)
    cn = np.empty(n)
    tq = np.empty(n)
    Nm = np.empty((n, size))
    Tm = np.empty((n, size))
    H0 = np.empty((size, size))
    H1 = np.empty((size, size))
    W = np.empty((size, size))
    Wb = np.empty((size, size))
    Wn = np.empty((size, size))
    Kw = np.empty((size, size))
    r0 = np.empty(size)
    r1 = np.empty(size)
    rhs = np.empty(size)
    kv = np.empty(size)
    a1 = np.empty(size)
    jn = np.empty(size)
    jt = np.empty(size)
    av = np.empty(size)
    piv = np.empty(size, dtype=np.int64)
    k1 = np.empty(dim)
    k2 = np.empty(dim)
    y1 = np.empty(dim)
    y2 = np.empty(dim)
    u0 = np.empty(n - 1)
    u1 = np.empty(n - 1)
    tg0 = np.empty(n - 1)
    tg1 = np.empty(n - 1)
    pen = np.empty(8 * n)
    rate = np.empty(8 * n)
    vt = np.empty(8 * n)
    deep = np.empty(8 * n)  # the deepest penetration of each point found in the step
    g = GAMMA * dt
    # _system's with_normal_map as values known at run time only: the constants True and
    # False would have numba compile _system twice, once for each literal
    map_on = n > 0
    map_off = n < 0
    n_rec = 0
    contacts = 0
    slewed = False  # any servo with a speed limit
    servo_pd = False  # any servo with a deadband or a torque limit: W takes the acting gains
    for j in range(n - 1):
        if speed[j] < math.inf:
            slewed = True
        if band[j] > 0.0 or limit[j] < math.inf:
            servo_pd = True
    act_p = np.zeros(n - 1, dtype=np.int8)
    act_d = np.zeros(n - 1, dtype=np.int8)
    kp_w = K_p.copy()
    kd_w = K_d.copy()
    _interp_targets(times, table, t0, tg0)
    if slewed:
        for j in range(n - 1):
            if speed[j] < math.inf:
                tg0[j] = ref[j]
    _torques(y, tg0, n, K_p, K_d, band, limit, u0)
    for d in range(dim):
        rec_y[0, d] = y[d]
    for j in range(n - 1):
        rec_u[0, j] = u0[j]
        rec_r[0, j] = tg0[j]
    n_rec = 1
    for step in range(n_steps):
        t = t0 + step * dt
        _interp_targets(times, table, t, tg0)
        _interp_targets(times, table, t + dt, tg1)
        if slewed:  # the servos' references instead of their targets
            for j in range(n - 1):
                if speed[j] < math.inf:
                    ref1 = _slew(ref[j], tg0[j], tg1[j], speed[j], dt)
                    if ref1 != tg1[j]:
                        limited[j] += 1
                    tg0[j] = ref[j]
                    tg1[j] = ref1
        near0 = _near_walls(y, n, wall)
        n_found = 0
        _torques(y, tg0, n, K_p, K_d, band, limit, u0)
        _system(
            y,
            u0,
            n,
            m,
            J1,
            c_t,
            c_n,
            mu,
            lam2,
            lam3,
            V,
            m_total,
            Kt,
            G,
            wall,
            s,
            c,
            dX,
            dY,
            fx,
            fy,
            bx,
            by,
            cn,
            Nm,
            H0,
            r0,
            map_on,
            pen,
            rate,
            vt,
            tq,
        )
        for k in range(8 * n):
            deep[k] = -1.0
        if near0:
            n_found = _deepen(n, pen, deep, wall[8])
        for a in range(size):
            for b in range(a + 1):
                Wn[a, b] = H0[a, b]
        _add_damping(y, n, Kt, c_t, c_n, lam2, lam3, V, s, c, dX, dY, Nm, Tm, Wn, g)
        if servo_pd:
            for j in range(n - 1):
                act_p[j] = 0
                act_d[j] = 0
            _pd_activate(y, tg0, n, K_p, K_d, band, limit, act_p, act_d)
            for j in range(n - 1):
                kp_w[j] = K_p[j] * act_p[j]
                kd_w[j] = K_d[j] * act_d[j]
        _add_pd(Wn, Wb, kp_w, kd_w, g, n, size)
        # a step that finds a contact deeper than W holds, or a PD gain acting that W left
        # out, is done again (H0, r0, u0 and the rest of W do not change)
        for attempt in range(MAX_CONTACT_REDOS + 1):
            for a in range(size):
                for b in range(a + 1):
                    W[a, b] = Wb[a, b]
            if n_found > 0:  # the walls' stiffness and damping (s, c and the points: of y)
                if attempt > 0:
                    _kinematics(y, n, Kt, s, c, dX, dY)
                if attempt > 0 or not near0:
                    _wall_points(y, n, Kt, wall, s, c, dX, dY, pen, rate, vt)
                _add_wall_jacobian(n, Kt, wall, s, c, pen, rate, vt, deep, W, Kw, g, jn, jt, av)
                if not _lu(W, piv, size):
                    return NON_FINITE, step, n_rec, contacts
            elif not _ldlt(W, size):
                return NON_FINITE, step, n_rec, contacts
            # stage 1: F = [v; H0^-1 r0]; H0 F_v = r0; + g dF/dt (the targets' motion)
            for a in range(size):
                rhs[a] = r0[a]
            _kp_times(kp_w, y[n + 2 :], n, rhs, g)
            if n_found > 0:
                _mat_times(Kw, y[n + 2 :], size, rhs, g)
            _add_target_rate(kp_w, tg0, tg1, dt, n, rhs, g)
            _solve(W, piv, rhs, kv, size, n_found > 0)
            for a in range(size):
                k1[size + a] = kv[a]
                k1[a] = y[size + a] + g * kv[a]
            for d in range(dim):
                y1[d] = y[d] + dt * k1[d]
            _torques(y1, tg1, n, K_p, K_d, band, limit, u1)
            _system(
                y1,
                u1,
                n,
                m,
                J1,
                c_t,
                c_n,
                mu,
                lam2,
                lam3,
                V,
                m_total,
                Kt,
                G,
                wall,
                s,
                c,
                dX,
                dY,
                fx,
                fy,
                bx,
                by,
                cn,
                Nm,
                H1,
                r1,
                map_off,
                pen,
                rate,
                vt,
                tq,
            )
            added = 0
            grew = 0
            if servo_pd:
                grew += _pd_activate(y1, tg1, n, K_p, K_d, band, limit, act_p, act_d)
            if _near_walls(y1, n, wall):
                added += _deepen(n, pen, deep, wall[8])
            if not _ldlt(H1, size):
                return NON_FINITE, step, n_rec, contacts
            _ldlt_solve(H1, r1, a1, size)
            # stage 2: F = F(y1) - 2 k1; the H0-weighted velocity part
            for a in range(size):
                a1[a] -= 2.0 * k1[size + a]
                k2[a] = y1[size + a] - 2.0 * k1[a]  # F_q, kept in k2[:size] for now
            for a in range(size):  # rhs = H0 a1 from the lower triangle of H0
                v = 0.0
                for b in range(a + 1):
                    v += H0[a, b] * a1[b]
                for b in range(a + 1, size):
                    v += H0[b, a] * a1[b]
                rhs[a] = v
            _kp_times(kp_w, k2, n, rhs, g)
            if n_found > 0:
                _mat_times(Kw, k2, size, rhs, g)
            _add_target_rate(kp_w, tg0, tg1, dt, n, rhs, -g)
            _solve(W, piv, rhs, kv, size, n_found > 0)
            for a in range(size):
                k2[size + a] = kv[a]
                k2[a] = k2[a] + g * kv[a]
            ok = True
            for d in range(dim):
                y2[d] = y[d] + dt * (1.5 * k1[d] + 0.5 * k2[d])
                if not math.isfinite(y2[d]):
                    ok = False
            for i in range(n):
                if abs(y2[size + i]) > RATE_LIMIT:
                    ok = False
            if not ok:
                return NON_FINITE, step, n_rec, contacts
            near2 = _near_walls(y2, n, wall)
            if near2:
                _kinematics(y2, n, Kt, s, c, dX, dY)
                _wall_points(y2, n, Kt, wall, s, c, dX, dY, pen, rate, vt)
                added += _deepen(n, pen, deep, wall[8])
            if servo_pd:
                grew += _pd_activate(y2, tg1, n, K_p, K_d, band, limit, act_p, act_d)
            if added == 0 and grew == 0:
                break
            n_found += added
            if grew > 0:  # the next attempt's W with the gains found acting
                for j in range(n - 1):
                    kp_w[j] = K_p[j] * act_p[j]
                    kd_w[j] = K_d[j] * act_d[j]
                _add_pd(Wn, Wb, kp_w, kd_w, g, n, size)
        for d in range(dim):
            y[d] = y2[d]
        for j in range(n - 1):
            ref[j] = tg1[j]
        # the contact count: a link touches when the step found any of its points in a wall;
        # it is free again once all its surface is CONTACT_RELEASE_M clear
        for i in range(n):
            hit = False
            for k in range(i * 8, i * 8 + 8):
                if deep[k] > 0.0:
                    hit = True
            if hit:
                if touching[i] == 0:
                    contacts += 1
                touching[i] = 1
                continue
            if not near2:
                touching[i] = 0
                continue
            deepest = pen[i * 8]
            for k in range(i * 8 + 1, i * 8 + 8):
                deepest = max(deepest, pen[k])
            if deepest < -CONTACT_RELEASE_M:
                touching[i] = 0
        if (step + 1) % record_every == 0:
            for d in range(dim):
                rec_y[n_rec, d] = y[d]
            _torques(y, tg1, n, K_p, K_d, band, limit, u1)  # tg1: the references at t + dt
            for j in range(n - 1):
                rec_u[n_rec, j] = u1[j]
                rec_r[n_rec, j] = tg1[j]
            n_rec += 1
    return OK, n_steps, n_rec, contacts


# Two loops with their own source, so numba's on-disk cache keeps the serial and the
# parallel compilation apart (one function compiled twice would share a cache entry). Each
# calls _integrate_one itself, with no wrapper between: every layer of jitted calls has its
# callees' code linked in and optimised again, and a wrapper of 30 arguments cost seconds of
# compile for nothing.
def _integrate_batch_serial(
    y,
    times,
    tables,
    table_index,
    m,
    J1,
    c_t,
    c_n,
    mu,
    lam2,
    lam3,
    K_p,
    K_d,
    V,
    m_total,
    Kt,
    G,
    wall,
    speed,
    limit,
    band,
    t0,
    dt,
    n_steps,
    record_every,
    rec_y,
    rec_u,
    touching,
    ref,
    rec_r,
    limited,
    contacts,
    status,
    fail_step,
):
    n = m.shape[1]
    for f in range(y.shape[0]):
        code, at, _, count = _integrate_one(
            y[f],
            times,
            tables[table_index[f]],
            n,
            m[f],
            J1[f],
            c_t[f],
            c_n[f],
            mu[f],
            lam2[f],
            lam3[f],
            K_p[f],
            K_d[f],
            V[f],
            m_total[f],
            Kt[f],
            G[f],
            wall[f],
            speed[f],
            limit[f],
            band[f],
            t0,
            dt,
            n_steps,
            record_every,
            rec_y[f],
            rec_u[f],
            touching[f],
            ref[f],
            rec_r[f],
            limited[f],
        )
        status[f] = code
        fail_step[f] = at
        contacts[f] = count


def _integrate_batch_parallel(
    y,
    times,
    tables,
    table_index,
    m,
    J1,
    c_t,
    c_n,
    mu,
    lam2,
    lam3,
    K_p,
    K_d,
    V,
    m_total,
    Kt,
    G,
    wall,
    speed,
    limit,
    band,
    t0,
    dt,
    n_steps,
    record_every,
    rec_y,
    rec_u,
    touching,
    ref,
    rec_r,
    limited,
    contacts,
    status,
    fail_step,
):
    n = m.shape[1]
    for f in prange(y.shape[0]):
        code, at, _, count = _integrate_one(
            y[f],
            times,
            tables[table_index[f]],
            n,
            m[f],
            J1[f],
            c_t[f],
            c_n[f],
            mu[f],
            lam2[f],
            lam3[f],
            K_p[f],
            K_d[f],
            V[f],
            m_total[f],
            Kt[f],
            G[f],
            wall[f],
            speed[f],
            limit[f],
            band[f],
            t0,
            dt,
            n_steps,
            record_every,
            rec_y[f],
            rec_u[f],
            touching[f],
            ref[f],
            rec_r[f],
            limited[f],
        )
        status[f] = code
        fail_step[f] = at
        contacts[f] = count


if numba is not None:
    _opts = dict(cache=True, fastmath={'contract', 'reassoc', 'arcp', 'nsz'}, error_model='numpy')
    _system = njit(**_opts)(_system)
    _near_walls = njit(**_opts)(_near_walls)
    _kinematics = njit(**_opts)(_kinematics)
    _wall_points = njit(**_opts)(_wall_points)
    _wall_normal = njit(**_opts)(_wall_normal)
    _wall_forces = njit(**_opts)(_wall_forces)
    _deepen = njit(**_opts)(_deepen)
    _fade = njit(**_opts)(_fade)
    _normal_force = njit(**_opts)(_normal_force)
    _add_wall_jacobian = njit(**_opts)(_add_wall_jacobian)
    _mat_times = njit(**_opts)(_mat_times)
    _lu = njit(**_opts)(_lu)
    _lu_solve = njit(**_opts)(_lu_solve)
    _ldlt = njit(**_opts)(_ldlt)
    _add_damping = njit(**_opts)(_add_damping)
    _ldlt_solve = njit(**_opts)(_ldlt_solve)
    _solve = njit(**_opts)(_solve)
    _torques = njit(**_opts)(_torques)
    _slew = njit(**_opts)(_slew)
    _pd_activate = njit(**_opts)(_pd_activate)
    _add_pd = njit(**_opts)(_add_pd)
    _interp_targets = njit(**_opts)(_interp_targets)
    _kp_times = njit(**_opts)(_kp_times)
    _add_target_rate = njit(**_opts)(_add_target_rate)
    _integrate_one = njit(**_opts)(_integrate_one)
    _integrate_batch_serial = njit(**_opts)(_integrate_batch_serial)
    _integrate_batch_parallel = njit(parallel=True, **_opts)(_integrate_batch_parallel)
    AVAILABLE = True
else:
    AVAILABLE = False


def accelerations(y, u, P):
    """q'' for a batch (the numba twin of dynamics_numpy.accelerations)."""
    if not AVAILABLE:
        raise SimulationError('numba is not installed')
    N, n = P['m'].shape
    size = n + 2
    out = np.empty((N, size))
    for f in range(N):
        H = np.empty((size, size))
        r = np.empty(size)
        tmp = [np.empty(n) for _ in range(9)]
        _system(
            np.ascontiguousarray(y[f]),
            np.ascontiguousarray(u[f]),
            n,
            P['m'][f],
            P['J1'][f],
            P['c_t'][f],
            P['c_n'][f],
            P['mu_n'][f],
            P['lambda2'][f],
            P['lambda3'][f],
            P['current'][f],
            P['m_total'][f],
            P['Kt'][f],
            P['G'][f],
            P['wall'][f],
            *tmp,
            np.empty((n, size)),
            H,
            r,
            False,
            np.empty(8 * n),
            np.empty(8 * n),
            np.empty(8 * n),
            np.empty(n),
        )
        _ldlt(H, size)
        _ldlt_solve(H, r, out[f], size)
    return out


def integrate(
    y,
    times,
    tables,
    table_index,
    P,
    t0,
    dt,
    n_steps,
    record_every,
    parallel=True,
    touching=None,
    reference=None,
    kernel=None,
):
    """Integrate a batch in place; returns (records of y, records of u, status, fail_step,
    wall contacts, records of the servos' references, steps at the speed limit (N, n-1)).

    Args:
        y: (N, 2n+4) states, changed in place.
        times: (T,) target sample times, s. tables: (K, T, n-1) model-order targets;
        fish f follows tables[table_index[f]].
        touching: (N, n) int8, the links touching a wall (changed in place), for the count
            of wall contacts (N,): how often a link went from free to touching.
        reference: (N, n-1) the servos' references, model order (changed in place; default
            the joint angles of y).
        kernel: ``'serial'`` or ``'parallel'`` to choose the compiled loop whatever N (a
            batch split over workers runs the variant the whole batch would have run: the two
            are compiled apart and differ in the last digits); default: parallel when
            ``parallel`` and N > 1.
    """
    N, n = P['m'].shape
    if touching is None:
        touching = np.zeros((N, n), dtype=np.int8)
    if reference is None:
        reference = np.ascontiguousarray(y[:, : n - 1] - y[:, 1:n])
    limited = np.zeros((N, n - 1), dtype=np.int64)
    contacts = np.zeros(N, dtype=np.int64)
    n_rec = n_steps // record_every + 1
    rec_y = np.zeros((N, n_rec, 2 * n + 4))
    rec_u = np.zeros((N, n_rec, n - 1))
    rec_r = np.zeros((N, n_rec, n - 1))
    status = np.zeros(N, dtype=np.int64)
    fail_step = np.zeros(N, dtype=np.int64)
    kernel = kernel_for(N, parallel, kernel)
    fixed = (
        times,
        tables,
        table_index,
        P['m'],
        P['J1'],
        P['c_t'],
        P['c_n'],
        P['mu_n'],
        P['lambda2'],
        P['lambda3'],
        P['K_p'],
        P['K_d'],
        P['current'],
        P['m_total'],
        P['Kt'],
        P['G'],
        P['wall'],
        P['servo_speed'],
        P['servo_torque'],
        P['servo_band'],
        float(t0),
        float(dt),
    )
    state = (y, rec_y, rec_u, touching, reference, rec_r, limited, contacts, status, fail_step)
    loop = _loaded(kernel, fixed, state)
    loop(
        y,
        *fixed,
        int(n_steps),
        int(record_every),
        rec_y,
        rec_u,
        touching,
        reference,
        rec_r,
        limited,
        contacts,
        status,
        fail_step,
    )
    return rec_y, rec_u, status, fail_step, contacts, rec_r, limited


#: Seconds each kernel's compile takes on a first start (an empty cache), about, on the
#: 2-core machine of the README (``python benchmarks/bench_sim.py --compile 2``: 12 and
#: 18 s, 16 and 34 s before the batch loops lost their wrapper): what the sim says when it
#: compiles, and what ``fish up`` says it expects.
COMPILE_S = {'serial': 15, 'parallel': 20}
#: The start of the line the sim logs before it compiles, and after (``fish up`` waits for
#: the second while it sees the first; see fish_bringup.orchestrator).
COMPILING_NOTICE = 'compiling the numba kernels'
COMPILED_NOTICE = 'numba kernels compiled'


def compiling_notice(kernel):
    """The line to show before ``kernel``'s compile (see :data:`COMPILING_NOTICE`)."""
    return (
        f"{COMPILING_NOTICE} ({kernel} loop): numba's cache does not hold them yet (a "
        f'first start after an install or an edit); about {COMPILE_S[kernel]} s on a '
        'quiet 2-core machine, longer on a busy one. Later starts load them in a second'
    )


def kernel_for(n_fish, parallel=True, kernel=None):
    """The kernel :func:`integrate` runs for a batch of ``n_fish`` (see its ``kernel``)."""
    if kernel is None:
        kernel = 'parallel' if (parallel and n_fish > 1) else 'serial'
    if kernel not in KERNELS:
        raise ModelError(f'kernel must be one of {", ".join(KERNELS)}, not {kernel!r}')
    return kernel


def in_cache(kernel):
    """Whether numba's on-disk cache holds ``kernel`` compiled from this source, read from
    the cache's index file alone (nothing compiled, loaded or started: a few milliseconds).

    Returns True when the index lists a compile of this source for this machine, False when
    the kernel's first use will compile it (a fresh install, an edited source, an emptied
    ``NUMBA_CACHE_DIR``), None without numba or when numba's internals are not the ones
    this reads.
    """
    if numba is None:
        return None
    disp = (
        _integrate_batch_parallel
        if kernel_for(1, kernel=kernel) == 'parallel'
        else (_integrate_batch_serial)
    )
    try:
        cache = disp._cache
        index = cache._cache_file._load_index()
        _, magic, code = cache._index_key(None, disp.targetctx.codegen())
    except (AttributeError, TypeError, ValueError, OSError, EOFError):
        return None
    except Exception:  # noqa: BLE001 - an unpickling error of another numba's index
        return None
    return any(key[1:] == (magic, code) for key in index)


#: kernel -> the dispatcher this process runs (see :func:`_loaded`).
_LOADED = {}
#: kernel -> True when this process runs the kernel's code as loaded from numba's on-disk
#: cache, False when the cache could not be used (results may then differ from another
#: process's in the last digits).
FROM_CACHE = {}
#: Set in the child process that fills the cache (it compiles; it must not spawn another).
_PRIMING_ENV = 'FISH_SIM_PRIMING_CACHE'


def _loaded(kernel, fixed, state):
    """The ``kernel``'s dispatcher with its code loaded from numba's on-disk cache.

    Code numba has just compiled in a process and the same code loaded from its cache by
    another differ in the last digits (1e-13 in the state after seconds of swimming), so a
    batch split over processes would not match one run in one. Every process therefore runs
    the cached code: on the first use, the kernel is loaded from the cache; when the cache
    is stale (a fresh install, an edited source), a child process compiles it into the cache
    first, and this process then loads it from there, as every Dask worker will.
    """
    disp = _LOADED.get(kernel)
    if disp is not None:
        return disp
    disp = _integrate_batch_parallel if kernel == 'parallel' else _integrate_batch_serial
    args = (state[0], *fixed, 0, 1, *state[1:])
    try:
        sig = tuple(disp.typeof_pyval(a) for a in args)
        if sig not in disp.overloads and not os.environ.get(_PRIMING_ENV):
            cres = disp._cache.load_overload(sig, disp.targetctx)
            if cres is None:
                _fill_cache(kernel, lambda: disp._cache.load_overload(sig, disp.targetctx))
                cres = disp._cache.load_overload(sig, disp.targetctx)
            if cres is not None:
                disp._cache_hits[sig] += 1
                disp.targetctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
                disp.add_overload(cres)
    except (AttributeError, TypeError):  # another numba's internals: compile as usual
        pass
    y, *rest = (np.array(a, copy=True) for a in state)
    disp(y, *fixed, 0, 1, *rest)
    FROM_CACHE[kernel] = not sum(disp.stats.cache_misses.values())
    _LOADED[kernel] = disp
    return disp


def _fill_cache(kernel, cached=None):
    """Compile ``kernel`` in a child process, which writes it into numba's cache.

    One process at a time per kernel (a lock file): processes that start together (pytest's
    workers, a Dask cluster's) would each compile the same kernel for a minute or more; the
    ones that waited find it in the cache (``cached()`` is not None) and compile nothing.
    """
    import fcntl
    import tempfile
    import zlib

    tag = zlib.crc32(os.path.abspath(__file__).encode())
    lock_path = os.path.join(tempfile.gettempdir(), f'fish-sim-numba-{kernel}-{tag:08x}.lock')
    with open(lock_path, 'a') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if cached is not None and cached() is not None:
                return
            _compile_in_child(kernel).wait()
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _compile_in_child(kernel):
    """A child process that compiles ``kernel`` into numba's cache (a Popen)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, **{_PRIMING_ENV: '1'})
    env['PYTHONPATH'] = os.pathsep.join([root, *filter(None, [env.get('PYTHONPATH')])])
    code = (
        'from fish_dynamics_sim.simulator import Simulator; from fish_dynamics_sim.model '
        f'import FishModel; Simulator([FishModel()] * 2, kernel={kernel!r}).warm_up()'
    )
    return subprocess.Popen(
        [sys.executable, '-c', code], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


def fill_cache(kernels=KERNELS):
    """Have numba's cache hold the ``kernels``, each compiled in its own process, all at
    once (a fresh install or an edited source: a minute or more each, on a core of its own;
    seconds when the cache holds them already). Returns {kernel: the child's exit code}."""
    children = {k: _compile_in_child(k) for k in kernels}
    return {k: child.wait() for k, child in children.items()}


def main(argv=None):
    """``python -m fish_dynamics_sim.dynamics_numba``: fill numba's cache (``make test`` runs
    it before the tests, so that parallel test processes do not each compile)."""
    import argparse
    import time

    parser = argparse.ArgumentParser(
        prog='python -m fish_dynamics_sim.dynamics_numba',
        description="Compile the simulator's numba kernels into numba's on-disk cache, "
        'each in its own process at once.',
    )
    parser.add_argument(
        'kernels',
        nargs='*',
        metavar='KERNEL',
        help=f'which kernels: {", ".join(KERNELS)} (default: all)',
    )
    args = parser.parse_args(argv)
    unknown = [k for k in args.kernels if k not in KERNELS]
    if unknown:
        parser.error(f'unknown kernel {", ".join(unknown)}; the kernels are {", ".join(KERNELS)}')
    args.kernels = args.kernels or list(KERNELS)
    if numba is None:
        print('numba is not installed: nothing to compile (the numpy backend stands in)')
        return 0
    start = time.monotonic()
    codes = fill_cache(args.kernels)
    print(f'numba kernels {", ".join(codes)} in the cache ({time.monotonic() - start:.0f} s)')
    failed = [k for k, c in codes.items() if c]
    if failed:
        print(
            f'could not compile {", ".join(failed)}: they compile on first use instead',
            file=sys.stderr,
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
