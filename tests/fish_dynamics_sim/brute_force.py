"""An independent Newton-Euler solve of the N-link fish that keeps the joint constraint
forces as unknowns. Written from the geometry (link ends meet at the joints), not from the
simulator's matrices, so the two can check each other."""

import numpy as np


def link_kinematics(model, theta, dtheta, p, dp):
    """Link CM positions and velocities by walking the chain and fixing the CM."""
    n, half, m = model.n, model.l, model.m
    t = np.column_stack([np.cos(theta), np.sin(theta)])
    nrm = np.column_stack([-np.sin(theta), np.cos(theta)])
    r = np.zeros((n, 2))
    v = np.zeros((n, 2))
    for j in range(n - 1):  # link j+1 is ahead: its rear end is link j's front end
        r[j + 1] = r[j] + half[j] * t[j] + half[j + 1] * t[j + 1]
        v[j + 1] = v[j] + half[j] * dtheta[j] * nrm[j] + half[j + 1] * dtheta[j + 1] * nrm[j + 1]
    r += p - m @ r / m.sum()
    v += dp - m @ v / m.sum()
    return r, v, t, nrm


def newton_euler(model, theta, dtheta, p, dp, u, external=None):
    """theta'' (n) and p'' (2) from a (5n - 2) linear system with the joint forces unknown.

    ``external``: (forces (n, 2) at the link CMs, moments (n,) about them), such as a wall's.
    """
    n, half, m = model.n, model.l, model.m
    r, v, t, nrm = link_kinematics(model, theta, dtheta, p, dp)
    V = np.asarray(model.current)
    nv = 3 * n + 2 * (n - 1)  # a_x, a_y, theta'' per link, then F_x, F_y per joint
    A = np.zeros((nv, nv))
    b = np.zeros(nv)
    ax, ay, al = (lambda i: 3 * i), (lambda i: 3 * i + 1), (lambda i: 3 * i + 2)
    Fx, Fy = (lambda j: 3 * n + 2 * j), (lambda j: 3 * n + 2 * j + 1)
    row = 0
    for i in range(n):
        # fluid: drag (known) and added mass -mu (n.a + theta' t.V) n (linear in a)
        rel = v[i] - V
        vt, vn = rel @ t[i], rel @ nrm[i]
        f = (
            -model.c_t[i] * (vt + abs(vt) * vt) * t[i]
            - model.c_n[i] * (vn + abs(vn) * vn) * nrm[i]
        )
        mu = model.mu_n[i]
        f = f - mu * dtheta[i] * (t[i] @ V) * nrm[i]
        # Newton: m a + mu (n.a) n - F_(i-1) + F_i = f  (F_j acts on link j+1 at its rear end)
        for k, (acc, F) in enumerate(((ax, Fx), (ay, Fy))):
            A[row, acc(i)] += m[i]
            A[row, ax(i)] += mu * nrm[i][k] * nrm[i][0]
            A[row, ay(i)] += mu * nrm[i][k] * nrm[i][1]
            if i > 0:
                A[row, F(i - 1)] -= 1.0
            if i < n - 1:
                A[row, F(i)] += 1.0
            b[row] = f[k] + (external[0][i, k] if external is not None else 0.0)
            row += 1
        # Euler about the CM: (J + lambda1) theta'' = torques of the joint forces + D^T u + tau
        A[row, al(i)] = model.J[i] + model.lambda1[i]
        torque = -model.lambda2[i] * dtheta[i] - model.lambda3[i] * abs(dtheta[i]) * dtheta[i]
        if i > 0:  # +F_(i-1) at the rear end, arm -l t
            arm = -half[i] * t[i]
            A[row, Fx(i - 1)] = arm[1]  # -(arm x F) moved left; arm x F = arm_x F_y - arm_y F_x
            A[row, Fy(i - 1)] = -arm[0]
            torque += -u[i - 1]
        if i < n - 1:  # -F_i at the front end, arm +l t
            arm = half[i] * t[i]
            A[row, Fx(i)] = -arm[1]
            A[row, Fy(i)] = arm[0]
            torque += u[i]
        b[row] = torque + (external[1][i] if external is not None else 0.0)
        row += 1
    for j in range(n - 1):
        # second derivative of r_j + l_j t_j = r_(j+1) - l_(j+1) t_(j+1)
        for k, acc in enumerate((ax, ay)):
            A[row, acc(j)] = 1.0
            A[row, acc(j + 1)] = -1.0
            A[row, al(j)] = half[j] * nrm[j][k]
            A[row, al(j + 1)] = half[j + 1] * nrm[j + 1][k]
            b[row] = (
                half[j] * dtheta[j] ** 2 * t[j][k] + half[j + 1] * dtheta[j + 1] ** 2 * t[j + 1][k]
            )
            row += 1
    x = np.linalg.solve(A, b)
    ddtheta = x[[al(i) for i in range(n)]]
    acc = np.column_stack([x[[ax(i) for i in range(n)]], x[[ay(i) for i in range(n)]]])
    return ddtheta, m @ acc / m.sum()
