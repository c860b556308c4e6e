"""The equations of motion against a brute-force Newton-Euler solve and the invariants."""

import math

import numpy as np
import pytest
from brute_force import link_kinematics, newton_euler
from scipy.integrate import solve_ivp

from fish_dynamics_sim import dynamics_numba, dynamics_numpy
from fish_dynamics_sim.model import Body, FishModel, Fluid, JointControl, ModelError, Walls

NO_FLUID = Fluid(C_f=0.0, C_D=0.0, C_M=0.0, C_A=0.0)


def random_model(rng, fluid):
    # open water: these states are random points of the plane, most of them outside any tank
    # (the walls have their own tests in test_walls.py)
    n = int(rng.integers(3, 9))
    body = Body(
        lengths_m=rng.uniform(0.03, 0.2, n),
        masses_kg=rng.uniform(0.005, 0.4, n),
        height_m=rng.uniform(0.01, 0.06, n),
        width_m=rng.uniform(0.002, 0.05, n),
    )
    return FishModel(body, fluid, walls=Walls(walls=False))


def accelerations(backend, model, y, u):
    P = dynamics_numpy.pack([model])
    module = dynamics_numba if backend == 'numba' else dynamics_numpy
    return module.accelerations(y[None], u[None], P)[0]


@pytest.mark.parametrize(
    'fluid',
    [
        Fluid(),
        Fluid(C_A=1.0),
        Fluid(current_m_s=(0.2, -0.1)),
        Fluid(C_A=0.8, current_m_s=(-0.3, 0.15)),
    ],
    ids=['drag', 'added-mass', 'current', 'added-mass+current'],
)
def test_closed_form_accelerations_equal_a_brute_force_newton_euler_solve(backend, fluid):
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(25):
        model = random_model(rng, fluid)
        n = model.n
        theta = rng.normal(size=n) * 0.8
        dtheta = rng.normal(size=n) * 4.0
        p, dp = rng.normal(size=2), rng.normal(size=2) * 0.5
        u = rng.normal(size=n - 1) * 0.3
        y = np.concatenate([theta, p, dtheta, dp])
        got = accelerations(backend, model, y, u)
        ddtheta, ddp = newton_euler(model, theta, dtheta, p, dp, u)
        ref = np.concatenate([ddtheta, ddp])
        worst = max(worst, np.max(np.abs(got - ref)) / np.max(np.abs(ref)))
    assert worst < 1e-10


def test_the_system_matrix_is_symmetric_positive_definite():
    rng = np.random.default_rng(2)
    model = random_model(rng, Fluid(C_A=1.0))
    P = dynamics_numpy.pack([model])
    for _ in range(20):
        y = rng.normal(size=(1, 2 * model.n + 4))
        H, _ = dynamics_numpy.system(y, np.zeros((1, model.n - 1)), P)
        np.testing.assert_allclose(H[0], H[0].T, atol=1e-14)
        assert np.linalg.eigvalsh(H[0]).min() > 0


def momentum_and_energy(model, y):
    n = model.n
    theta, p, dtheta, dp = y[:n], y[n : n + 2], y[n + 2 : 2 * n + 2], y[2 * n + 2 :]
    r, v, _, _ = link_kinematics(model, theta, dtheta, p, dp)
    L = np.sum(model.m * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]) + model.J * dtheta)
    KE = 0.5 * np.sum(model.m * (v * v).sum(axis=1)) + 0.5 * np.sum(
        (model.J + model.lambda1) * dtheta**2
    )
    return L, KE, model.m @ r / model.m.sum()


def test_without_fluid_cm_and_angular_momentum_are_conserved_under_any_torques(backend):
    """Integrated with scipy's DOP853 at 1e-12 (independent of our integrator), prescribed
    arbitrary torques: the CM stays put and the angular momentum stays constant."""
    rng = np.random.default_rng(5)
    model = random_model(rng, NO_FLUID)
    n = model.n
    amp, freq, phase = (
        rng.normal(size=n - 1) * 0.02,
        rng.uniform(0.3, 2, n - 1),
        rng.normal(size=n - 1),
    )
    y0 = np.concatenate([rng.normal(size=n) * 0.3, [1.0, 0.5], np.full(n, 0.7), [0.0, 0.0]])

    def rhs(t, y):
        u = amp * np.sin(2 * np.pi * freq * t + phase)
        return np.concatenate([y[n + 2 :], accelerations(backend, model, y, u)])

    # 5 s on numba; 3 s on numpy (a minute for 10), whose accelerations equal numba's
    # (test_closed_form_accelerations_equal_a_brute_force_newton_euler_solve, both backends)
    end = 5.0 if backend == 'numba' else 3.0
    sol = solve_ivp(
        rhs, (0, end), y0, method='DOP853', rtol=1e-12, atol=1e-12, t_eval=np.linspace(0, end, 51)
    )
    assert sol.success
    L0, _, cm0 = momentum_and_energy(model, y0)
    for y in sol.y.T:
        L, _, cm = momentum_and_energy(model, y)
        assert np.linalg.norm(y[n : n + 2] - [1.0, 0.5]) < 1e-9  # the state's CM
        assert np.linalg.norm(cm - cm0) < 1e-9  # and the links' mass-weighted centre
        assert abs(L - L0) < 1e-9 * abs(L0)
    assert np.ptp(sol.y[:n], axis=1).max() > 0.1  # the body did move


def test_the_simulator_keeps_the_cm_without_fluid_under_pd_torques(backend):
    from fish_dynamics_sim.simulator import Simulator

    model = FishModel(fluid=NO_FLUID)
    sim = Simulator(model, backend=backend)
    times = np.linspace(0, 10, 1001)
    ramp = (1 - np.exp(-times / 0.5)) ** 2
    table = 0.4 * ramp[:, None] * np.sin(2 * np.pi * times[:, None] + np.arange(5)[None, :])
    cm0 = sim.y[0, model.n : model.n + 2].copy()
    duration = 10.0 if backend == 'numba' else 2.0
    traj = sim.run(times, table, duration, record_dt=0.1)
    # the CM's equation has no internal force in it: ROS2 keeps it exactly
    assert np.max(np.linalg.norm(traj.cm[0] - cm0, axis=1)) < 1e-9
    # started at rest, so internal torques cannot spin it; the integrator (second order, not
    # momentum-conserving) keeps the angular momentum within its truncation error, measured
    # here as 2.5e-4 of the links' own angular momenta at 1 ms (the equations themselves
    # conserve it to 1e-9: see the DOP853 test above)
    L = traj.angular_momentum()[0]
    scale = np.max(np.abs(traj.dtheta[0] * model.J).sum(axis=1))
    assert np.max(np.abs(L)) < 1e-3 * scale
    assert np.ptp(traj.joint_angles()[0], axis=0).min() > 0.3


def test_with_fluid_and_no_torque_kinetic_energy_never_rises(backend):
    from fish_dynamics_sim.simulator import Simulator

    rng = np.random.default_rng(8)
    # open water: the random states below lie anywhere in the plane (the walls' own energy
    # test is in test_walls.py)
    model = FishModel(control=JointControl(K_p=0.0, K_d=0.0), walls=Walls(walls=False))
    sim = Simulator(model, backend=backend, dt=0.0005)
    sim.y[0, model.n + 2 :] = np.concatenate([rng.normal(size=model.n) * 3, [0.4, -0.2]])
    traj = sim.run(np.array([0.0]), np.zeros((1, 5)), 2.0, record_dt=0.0005)
    ke = np.array([momentum_and_energy(model, y)[1] for y in traj.y[0]])
    assert ke[0] > 0.01 and ke[-1] < 0.5 * ke[0]
    assert np.all(np.diff(ke) <= 1e-12 * ke[0])
    # and instantaneously, at random states: the fluid's power is never positive
    for _ in range(200):
        y = np.concatenate(
            [rng.normal(size=6), rng.normal(size=2), rng.normal(size=6) * 5, rng.normal(size=2)]
        )
        a = accelerations(backend, model, y, np.zeros(5))
        eps = 1e-7
        e_plus = momentum_and_energy(model, y + eps * np.concatenate([y[8:], a]))[1]
        e_minus = momentum_and_energy(model, y - eps * np.concatenate([y[8:], a]))[1]
        assert (e_plus - e_minus) / (2 * eps) <= 1e-9


def test_explicit_rk4_diverges_at_1_ms_where_the_chosen_integrator_does_not():
    from fish_dynamics_sim.simulator import initial_state
    from fish_dynamics_sim.targets import gait_targets
    from fish_msgs_py.gait import PRESETS

    model = FishModel()
    P = dynamics_numpy.pack([model])
    times, table = gait_targets(PRESETS['cruising_straight'], 1.0)
    tm = table[:, ::-1]
    y_rk, y_ros = (initial_state(model)[None] for _ in range(2))
    diverged = False
    with np.errstate(all='ignore'):
        for k in range(500):
            t = k * 1e-3
            g0 = np.array([np.interp(t, times, tm[:, j]) for j in range(5)])[None]
            g1 = np.array([np.interp(t + 1e-3, times, tm[:, j]) for j in range(5)])[None]
            y_rk = dynamics_numpy.rk4_step(y_rk, g0, g1, P, 1e-3)
            y_ros = dynamics_numpy.ros2_step(y_ros, g0, g1, P, 1e-3)
            diverged = diverged or not np.all(np.abs(y_rk) < 1e6)
    assert diverged
    assert np.all(np.isfinite(y_ros)) and np.abs(y_ros[0, 8:14]).max() < 50


def test_bad_models_are_refused_with_the_field():
    with pytest.raises(ModelError, match='masses_kg has 2 values for 3 links'):
        Body(lengths_m=[0.1, 0.1, 0.1], masses_kg=[1, 1], height_m=[0.1] * 3, width_m=[0.1] * 3)
    with pytest.raises(ModelError, match='C_D must be finite and >= 0'):
        Fluid(C_D=-1)
    with pytest.raises(ModelError, match='K_p'):
        FishModel(control=JointControl(K_p=math.nan))
    with pytest.raises(ModelError, match="unknown model parameter 'Q'"):
        FishModel().with_changes(Q=1)
