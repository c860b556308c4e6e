"""The equations of motion and the ROS2 integrator as numba kernels (the fast backend).

Same mathematics as :mod:`fish_dynamics_sim.dynamics_numpy` (read that module's doc for the
derivation), written as explicit loops so numba compiles one fish's step into a few
microseconds; :func:`integrate` runs a batch of fish in parallel over the machine's cores.
The tests run both backends against the same brute-force solve and against each other.
"""

import math

import numpy as np

try:
    import numba
    from numba import njit, prange
except ImportError:  # the numpy backend stands in
    numba = None

GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
#: Error codes of :func:`integrate` per fish.
OK, NON_FINITE = 0, 1
#: Largest link angular rate, rad/s, taken as a sign the integration has diverged.
RATE_LIMIT = 1.0e5


def _system(y, u, n, m, J1, c_t, c_n, mu, lam2, lam3, V, m_total, Kt, G,
            s, c, dX, dY, fx, fy, bx, by, cn, Nm, H, r, with_normal_map):
    """Fill H ((n+2) x (n+2), lower triangle) and r (n+2) of H q'' = r for one fish (see
    dynamics_numpy). ``Nm`` (the normal-velocity map) is filled when added mass needs it
    or ``with_normal_map`` is set."""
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


def _cholesky(A, size):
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


def _cho_solve(L, b, x, size):
    """Solve (L D L^T) x = b with the factor of :func:`_cholesky`."""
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


def _torques(y, target, n, K_p, K_d, u):
    for j in range(n - 1):
        phi = y[j] - y[j + 1]
        dphi = y[n + 2 + j] - y[n + 2 + j + 1]
        u[j] = K_p[j] * (target[j] - phi) - K_d[j] * dphi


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


def _integrate_one(y, times, table, n, m, J1, c_t, c_n, mu, lam2, lam3, K_p, K_d, V,
                   m_total, Kt, G, t0, dt, n_steps, record_every, rec_y, rec_u):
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
    Nm = np.empty((n, size))
    Tm = np.empty((n, size))
    H0 = np.empty((size, size))
    H1 = np.empty((size, size))
    W = np.empty((size, size))
    r0 = np.empty(size)
    r1 = np.empty(size)
    rhs = np.empty(size)
    kv = np.empty(size)
    a1 = np.empty(size)
    k1 = np.empty(dim)
    k2 = np.empty(dim)
    y1 = np.empty(dim)
    u0 = np.empty(n - 1)
    u1 = np.empty(n - 1)
    tg0 = np.empty(n - 1)
    tg1 = np.empty(n - 1)
    g = GAMMA * dt
    n_rec = 0
    _interp_targets(times, table, t0, tg0)
    _torques(y, tg0, n, K_p, K_d, u0)
    for d in range(dim):
        rec_y[0, d] = y[d]
    for j in range(n - 1):
        rec_u[0, j] = u0[j]
    n_rec = 1
    for step in range(n_steps):
        t = t0 + step * dt
        _interp_targets(times, table, t, tg0)
        _interp_targets(times, table, t + dt, tg1)
        _torques(y, tg0, n, K_p, K_d, u0)
        _system(y, u0, n, m, J1, c_t, c_n, mu, lam2, lam3, V, m_total, Kt, G,
                s, c, dX, dY, fx, fy, bx, by, cn, Nm, H0, r0, True)
        for a in range(size):
            for b in range(a + 1):
                W[a, b] = H0[a, b]
        _add_damping(y, n, Kt, c_t, c_n, lam2, lam3, V, s, c, dX, dY, Nm, Tm, W, g)
        for j in range(n - 1):  # W += g Kd' + g^2 Kp' on the theta block
            w = g * K_d[j] + g * g * K_p[j]
            W[j, j] += w
            W[j + 1, j + 1] += w
            W[j + 1, j] -= w
        if not _cholesky(W, size):
            return NON_FINITE, step, n_rec
        # stage 1: F = [v; H0^-1 r0]; H0 F_v = r0; + g dF/dt (the targets' motion)
        for a in range(size):
            rhs[a] = r0[a]
        _kp_times(K_p, y[n + 2:], n, rhs, g)
        _add_target_rate(K_p, tg0, tg1, dt, n, rhs, g)
        _cho_solve(W, rhs, kv, size)
        for a in range(size):
            k1[size + a] = kv[a]
            k1[a] = y[size + a] + g * kv[a]
        for d in range(dim):
            y1[d] = y[d] + dt * k1[d]
        _torques(y1, tg1, n, K_p, K_d, u1)
        _system(y1, u1, n, m, J1, c_t, c_n, mu, lam2, lam3, V, m_total, Kt, G,
                s, c, dX, dY, fx, fy, bx, by, cn, Nm, H1, r1, False)
        if not _cholesky(H1, size):
            return NON_FINITE, step, n_rec
        _cho_solve(H1, r1, a1, size)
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
        _kp_times(K_p, k2, n, rhs, g)
        _add_target_rate(K_p, tg0, tg1, dt, n, rhs, -g)
        _cho_solve(W, rhs, kv, size)
        for a in range(size):
            k2[size + a] = kv[a]
            k2[a] = k2[a] + g * kv[a]
        ok = True
        for d in range(dim):
            y[d] = y[d] + dt * (1.5 * k1[d] + 0.5 * k2[d])
            if not math.isfinite(y[d]):
                ok = False
        for i in range(n):
            if abs(y[size + i]) > RATE_LIMIT:
                ok = False
        if not ok:
            return NON_FINITE, step, n_rec
        if (step + 1) % record_every == 0:
            for d in range(dim):
                rec_y[n_rec, d] = y[d]
            _torques(y, tg1, n, K_p, K_d, u1)  # tg1 holds the targets at t + dt already
            for j in range(n - 1):
                rec_u[n_rec, j] = u1[j]
            n_rec += 1
    return OK, n_steps, n_rec


def _one_of_batch(f, y, times, tables, table_index, m, J1, c_t, c_n, mu, lam2, lam3, K_p,
                  K_d, V, m_total, Kt, G, t0, dt, n_steps, record_every, rec_y, rec_u, status,
                  fail_step):
    code, at, _ = _integrate_one(
        y[f], times, tables[table_index[f]], m.shape[1], m[f], J1[f], c_t[f], c_n[f], mu[f],
        lam2[f], lam3[f], K_p[f], K_d[f], V[f], m_total[f], Kt[f], G[f], t0, dt, n_steps,
        record_every, rec_y[f], rec_u[f])
    status[f] = code
    fail_step[f] = at


# Two loops with their own source, so numba's on-disk cache keeps the serial and the
# parallel compilation apart (one function compiled twice would share a cache entry).
def _integrate_batch_serial(y, *args):
    for f in range(y.shape[0]):
        _one_of_batch(f, y, *args)


def _integrate_batch_parallel(y, *args):
    for f in prange(y.shape[0]):
        _one_of_batch(f, y, *args)


if numba is not None:
    _opts = dict(cache=True, fastmath={'contract', 'reassoc', 'arcp', 'nsz'}, error_model='numpy')
    _system = njit(**_opts)(_system)
    _cholesky = njit(**_opts)(_cholesky)
    _add_damping = njit(**_opts)(_add_damping)
    _cho_solve = njit(**_opts)(_cho_solve)
    _torques = njit(**_opts)(_torques)
    _interp_targets = njit(**_opts)(_interp_targets)
    _kp_times = njit(**_opts)(_kp_times)
    _add_target_rate = njit(**_opts)(_add_target_rate)
    _integrate_one = njit(**_opts)(_integrate_one)
    _one_of_batch = njit(**_opts)(_one_of_batch)
    _integrate_batch_serial = njit(**_opts)(_integrate_batch_serial)
    _integrate_batch_parallel = njit(parallel=True, **_opts)(_integrate_batch_parallel)
    AVAILABLE = True
else:
    AVAILABLE = False


def accelerations(y, u, P):
    """q'' for a batch (the numba twin of dynamics_numpy.accelerations)."""
    if not AVAILABLE:
        raise RuntimeError('numba is not installed')
    N, n = P['m'].shape
    size = n + 2
    out = np.empty((N, size))
    for f in range(N):
        H = np.empty((size, size))
        r = np.empty(size)
        tmp = [np.empty(n) for _ in range(9)]
        _system(np.ascontiguousarray(y[f]), np.ascontiguousarray(u[f]), n, P['m'][f],
                P['J1'][f], P['c_t'][f], P['c_n'][f], P['mu_n'][f], P['lambda2'][f],
                P['lambda3'][f], P['current'][f], P['m_total'][f], P['Kt'][f], P['G'][f],
                *tmp, np.empty((n, size)), H, r, False)
        _cholesky(H, size)
        _cho_solve(H, r, out[f], size)
    return out


def integrate(y, times, tables, table_index, P, t0, dt, n_steps, record_every,
              parallel=True):
    """Integrate a batch in place; returns (records of y, records of u, status, fail_step).

    Args:
        y: (N, 2n+4) states, changed in place.
        times: (T,) target sample times, s. tables: (K, T, n-1) model-order targets;
        fish f follows tables[table_index[f]].
    """
    N, n = P['m'].shape
    n_rec = n_steps // record_every + 1
    rec_y = np.zeros((N, n_rec, 2 * n + 4))
    rec_u = np.zeros((N, n_rec, n - 1))
    status = np.zeros(N, dtype=np.int64)
    fail_step = np.zeros(N, dtype=np.int64)
    kernel = _integrate_batch_parallel if (parallel and N > 1) else _integrate_batch_serial
    kernel(y, times, tables, table_index, P['m'], P['J1'], P['c_t'], P['c_n'], P['mu_n'],
           P['lambda2'], P['lambda3'], P['K_p'], P['K_d'], P['current'], P['m_total'],
           P['Kt'], P['G'], float(t0), float(dt), int(n_steps), int(record_every), rec_y,
           rec_u, status, fail_step)
    return rec_y, rec_u, status, fail_step
