"""The tank's walls: a fish is stopped at them, never crosses them, gains no energy there, and
rubs along them with Coulomb friction; both backends agree; without walls nothing changes.

Every check reads the geometry from the trajectory itself (link centres, headings, lengths
and widths of the body), not from the simulator's contact code.
"""

import math

import numpy as np
import pytest
from brute_force import link_kinematics, newton_euler

from fish_dynamics_sim import dynamics_numba, dynamics_numpy
from fish_dynamics_sim.model import Body, FishModel, Fluid, JointControl, ModelError, Walls
from fish_dynamics_sim.simulator import SimulationError, Simulator, initial_state
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py.gait import PRESETS

NO_FLUID = Fluid(C_f=0.0, C_D=0.0, C_M=0.0, C_A=0.0)
#: The node accepts dt up to 10 ms; the default is 1 ms.
STEPS = [0.001, 0.01]
BACKENDS = ['auto'] + (['numpy'] if dynamics_numba.AVAILABLE else [])


def surface_points(traj, f=0):
    """Both end points of every link (R, n, 2) x and y, head first, and each link's
    half-width b (n,): the body's surface reaches b beyond its midline's end points."""
    X, Y = traj.link_positions()
    heading = traj.link_angles()[f]
    body = traj.models[f].body
    half = np.asarray(body.lengths_m) / 2
    side = np.array([-1.0, 1.0])
    ex = X[f][..., None] + side * (half * np.cos(heading))[..., None]
    ey = Y[f][..., None] + side * (half * np.sin(heading))[..., None]
    return ex, ey, np.asarray(body.width_m)[:, None]


def gaps(traj, f=0):
    """Gaps (R, n, 2) of the midline end points and of the surface to each wall, m."""
    ex, ey, b = surface_points(traj, f)
    walls = traj.models[f].walls
    midline = {
        'x=0': ex,
        'x=L': walls.tank_length_m - ex,
        'y=0': ey,
        'y=W': walls.tank_width_m - ey,
    }
    return midline, {k: v - b for k, v in midline.items()}


def assert_never_crossed(traj, f=0, depth_m=3e-3):
    """No link end point is ever beyond a wall line, and the surface sinks at most
    ``depth_m`` into a wall, at every recorded step."""
    midline, surface = gaps(traj, f)
    for wall in midline:
        assert midline[wall].min() > 0, f'a link end point crossed the wall {wall}'
        assert surface[wall].min() > -depth_m, (
            f'the body sank {-surface[wall].min() * 1e3:.2f} mm into the wall {wall}'
        )


def coast(model, pose, velocity, duration, dt, backend='auto'):
    """A fish at rest in shape at ``pose`` given a velocity (m/s, in tank) and left to coast
    with its joints held straight by the PD (targets zero)."""
    sim = Simulator(model, dt=dt, backend=backend, poses=pose)
    n = model.n
    sim.y[0, 2 * n + 2 :] = velocity
    traj = sim.run(np.array([0.0]), np.zeros((1, model.n_joints)), duration, record_dt=dt)
    return sim, traj


def cruise(model, pose, duration, dt, backend='auto'):
    times, table = gait_targets(PRESETS['cruising_straight'], duration + 0.5)
    sim = Simulator(model, dt=dt, backend=backend, poses=pose)
    return sim, sim.run(times, table, duration, record_dt=dt)


def nose_pose(model, gap_m, tank_length_m=3.0):
    """The fish_head pose (heading +x, on the tank's centre line) that puts the nose's surface
    ``gap_m`` before the wall x = L."""
    head_half = model.body.lengths_m[0] / 2
    return (tank_length_m - gap_m - head_half - model.body.width_m[0], 1.0, 0.0)


def energy(traj, f=0):
    """Kinetic energy of the links (translation and rotation, with the fluid's added
    inertia lambda1) plus the PD springs' energy (targets zero), J, per recorded step."""
    model = traj.models[f]
    th, w, dp = traj.theta[f], traj.dtheta[f], traj.cm_velocity[f]
    dX, dY = model.link_velocities(th, w, dp)
    kinetic = 0.5 * (model.m * (dX**2 + dY**2)).sum(axis=1) + 0.5 * (
        (model.J + model.lambda1) * w**2
    ).sum(axis=1)
    phi = th[:, :-1] - th[:, 1:]
    return kinetic + 0.5 * (model.K_p * phi**2).sum(axis=1)


def wall_energy(traj, f=0):
    """The walls' spring energy of the documented law (Walls): the integral of
    k delta^2 / (2 eps) below eps and k (delta - eps / 2) beyond, per recorded step."""
    walls = traj.models[f].walls
    k, eps = walls.wall_stiffness_N_m, walls.wall_eps_m
    _, surface = gaps(traj, f)
    total = 0.0
    for gap in surface.values():
        d = np.maximum(-gap, 0.0)
        total = total + np.where(
            d < eps, k * d**3 / (6 * eps), k * (d * d / 2 - eps * d / 2 + eps * eps / 6)
        ).sum(axis=(1, 2))
    return total


@pytest.mark.parametrize('backend, dt', [('auto', 0.001), ('auto', 0.01), ('numpy', 0.01)])
def test_a_fish_cruising_at_a_wall_stops_at_it_and_never_crosses_it(backend, dt):
    model = FishModel()
    L = model.walls.tank_length_m
    sim, traj = cruise(model, nose_pose(model, 0.5), 12.0, dt, backend)
    assert_never_crossed(traj)
    midline, surface = gaps(traj)
    nose = surface['x=L'][:, 0, 1]  # the head's front end
    reached = np.nonzero(nose < 1e-3)[0]
    assert reached.size, f'the nose stayed {nose.min() * 1e3:.1f} mm short of the wall'
    # swimming free it covers 0.5 m in 5 to 6 s (0.126 m/s) and goes on (see the next test);
    # here it stays at the wall, its nose pushing and sliding along it (measured: never
    # more than 8 cm off it once there)
    assert traj.t[reached[0]] < 7.0
    assert nose[reached[0] :].max() < 0.1
    assert traj.head_pose()[0, reached[0] :, 0].min() > L - 0.25
    assert traj.wall_contacts[0] >= 1 and sim.wall_contacts[0] == traj.wall_contacts[0]


def test_without_walls_the_same_fish_swims_through_the_wall_line():
    model = FishModel(walls=Walls(walls=False))
    L = model.walls.tank_length_m
    sim, traj = cruise(model, nose_pose(model, 0.5), 12.0, 0.01)
    ex, _, _ = surface_points(traj)
    assert ex.max() > L + 0.3
    assert traj.wall_contacts[0] == 0 and sim.links_touching[0] == 0


@pytest.mark.parametrize('dt', STEPS)
@pytest.mark.parametrize('yaw', [0.0, 0.6], ids=['head-on', 'oblique'])
def test_a_fish_coasting_into_a_wall_gains_no_energy_there(dt, yaw):
    # no fluid: the only things that change the energy are the joints' damping K_d and the
    # wall, so a contact that made energy would show
    model = FishModel(fluid=NO_FLUID)
    pose = nose_pose(model, 0.03)
    v = 0.3
    sim, traj = coast(
        model, (pose[0], pose[1], yaw), (v * math.cos(yaw), v * math.sin(yaw)), 1.5, dt
    )
    e = energy(traj)
    e0 = 0.5 * model.m_total * v * v
    assert e[0] == pytest.approx(e0, rel=1e-12)
    _, surface = gaps(traj)
    touched = min(gap.min() for gap in surface.values()) < 0
    assert touched and traj.wall_contacts[0] >= 1
    # never above the energy it came with, and less once it is off the wall again
    total = e + wall_energy(traj)
    assert total.max() <= e0 * (1 + 1e-9)
    assert e[-1] < 0.9 * e0 and wall_energy(traj)[-1] == 0
    if dt == 0.001:  # at 1 ms, at every step: the contact only takes energy
        assert np.all(np.diff(total) <= 1e-9 * e0)
    # it bounces back slower than it came (or stays)
    vx_after = traj.cm_velocity[0, -1, 0]
    assert vx_after < v * math.cos(yaw) and abs(vx_after) < v


@pytest.mark.parametrize('dt', STEPS)
@pytest.mark.parametrize('yaw', [0.0, 0.5])
def test_at_half_a_metre_per_second_the_body_sinks_a_few_millimetres_at_most(dt, yaw):
    # the whole fish (0.85 kg) on its nose against k = 5e4 N/m: 0.5 sqrt(0.85 / k) = 2 mm
    model = FishModel()
    pose = nose_pose(model, 0.02)
    _, traj = coast(
        model, (pose[0], pose[1], yaw), (0.5 * math.cos(yaw), 0.5 * math.sin(yaw)), 1.0, dt
    )
    assert_never_crossed(traj, depth_m=3e-3)
    _, surface = gaps(traj)
    assert surface['x=L'].min() < 0  # it did meet the wall


@pytest.mark.parametrize('dt', STEPS)
def test_friction_along_a_wall_takes_at_most_mu_times_the_normal_impulse(dt):
    # no fluid: the wall is the only external force, so the change of the fish's momentum
    # is the wall's impulse: along it (x) the friction, across it (y) the normal push
    pose, velocity = (1.5, 0.05, 0.0), (0.3, -0.1)  # flat along the wall y = 0, 1 cm off
    change = {}
    for mu in (0.0, 0.2, 1.0):
        model = FishModel(fluid=NO_FLUID, walls=Walls(wall_friction=mu))
        _, traj = coast(model, pose, velocity, 1.0, dt)
        assert_never_crossed(traj)
        change[mu] = model.m_total * (traj.cm_velocity[0, -1] - traj.cm_velocity[0, 0])
    for mu, (px, py) in change.items():
        assert py > 0.5 * 0.85 * 0.1  # pushed back (restitution and all)
        assert abs(px) <= mu * py * (1 + 1e-3)
    assert abs(change[0.0][0]) < 1e-12  # no friction: nothing along the wall
    assert change[0.2][0] < 0 and change[1.0][0] < change[0.2][0]  # against the sliding
    assert abs(change[0.2][0]) > 0.9 * 0.2 * change[0.2][1]  # sliding all along: = mu N


@pytest.mark.parametrize('dt', STEPS)
def test_a_fish_swimming_along_a_wall_is_slowed_by_friction(dt):
    progress = []
    for mu in (0.0, 0.2, 0.6):
        model = FishModel(walls=Walls(wall_friction=mu))
        _, traj = cruise(model, (0.8, 0.12, -0.12), 12.0, dt)  # 7 degrees into y = 0
        assert_never_crossed(traj)
        _, surface = gaps(traj)
        assert surface['y=0'].min() < 0  # it rubs along the wall
        progress.append(traj.cm[0, -1, 0] - traj.cm[0, 0, 0])
    assert progress[0] > progress[1] + 0.01 > progress[2] + 0.02


def test_a_fish_driven_into_a_corner_stays_inside_both_walls():
    for dt in STEPS:
        for setup in ('coast', 'cruise'):
            model = FishModel()
            if setup == 'coast':
                v = 0.4 / math.sqrt(2)
                _, traj = coast(model, (2.8, 1.8, math.pi / 4), (v, v), 3.0, dt)
            else:
                _, traj = cruise(model, (2.4, 1.4, math.pi / 4), 12.0, dt)
            assert_never_crossed(traj)
            _, surface = gaps(traj)
            # it met both walls of the corner
            assert surface['x=L'].min() < 1e-3 and surface['y=W'].min() < 1e-3, (dt, setup)
            assert traj.wall_contacts[0] >= 1


def test_the_backends_agree_on_a_contact_run():
    if not dynamics_numba.AVAILABLE:
        pytest.skip('numba is not installed: only the numpy backend exists here')
    model = FishModel()
    # Round-off grows in a contact: its stiffness fades in over eps = 0.1 mm, and at 10 ms it
    # is stiff. Measured: the numba run itself, its start perturbed by 1e-15 (relative),
    # moves by up to 1.7e-8 m and 1.8e-6 rad/s over these 6 s at 10 ms, 3e-14 m and 4e-12
    # rad/s over 1.5 s at 1 ms; the tolerances are a hundred times that.
    n = model.n
    for dt, duration, atol_q, atol_v in ((0.01, 6.0, 2e-6, 2e-4), (0.001, 1.5, 3e-12, 4e-10)):
        runs = [
            cruise(model, nose_pose(model, 0.05), duration, dt, backend)
            for backend in ('numpy', 'numba')
        ]
        (sim_a, a), (sim_b, b) = runs
        assert a.wall_contacts[0] >= 1 and gaps(a)[1]['x=L'].min() < 1e-4  # with contacts
        np.testing.assert_allclose(a.y[..., : n + 2], b.y[..., : n + 2], rtol=0, atol=atol_q)
        np.testing.assert_allclose(a.y[..., n + 2 :], b.y[..., n + 2 :], rtol=0, atol=atol_v)
        assert np.array_equal(a.wall_contacts, b.wall_contacts)
        assert np.array_equal(sim_a.touching, sim_b.touching)


@pytest.mark.parametrize('backend', BACKENDS)
def test_far_from_the_walls_the_walls_change_nothing_bit_for_bit(backend):
    duration = 1.0 if backend == 'numpy' else 3.0
    times, table = gait_targets(PRESETS['c_turn'], duration + 0.5)
    open_water = FishModel(walls=Walls(walls=False))
    alone = Simulator(open_water, backend=backend).run(times, table, duration)
    walled = Simulator(FishModel(), backend=backend).run(times, table, duration)
    assert np.array_equal(alone.y, walled.y) and np.array_equal(alone.u, walled.u)
    # and in a batch with a fish that swims into a wall meanwhile
    far, near = (1.5, 1.0, 0.0), nose_pose(FishModel(), 0.005)
    _, straight = gait_targets(PRESETS['cruising_straight'], duration + 0.5)
    batch = Simulator([FishModel(), FishModel()], backend=backend, poses=[far, near])
    both = batch.run(times, np.stack([table, straight]), duration)
    assert np.array_equal(both.y[0], alone.y[0])
    assert both.wall_contacts.tolist()[0] == 0 and both.wall_contacts[1] >= 1


@pytest.mark.parametrize('backend', BACKENDS)
def test_a_wall_contact_counts_once_per_touch_and_across_runs(backend):
    model = FishModel()
    pose = nose_pose(model, 0.03)
    sim, traj = coast(model, pose, (0.3, 0.0), 1.0, 0.001, backend)
    # head on: the head touches, bounces off and the water stops it: one contact
    assert traj.wall_contacts[0] == 1 and sim.links_touching[0] == 0
    assert gaps(traj)[1]['x=L'][:, 0].min() < 0
    chunked = Simulator(model, dt=0.001, backend=backend, poses=pose)
    chunked.y[0, 2 * model.n + 2 :] = (0.3, 0.0)
    counts = [
        int(chunked.run(np.array([0.0]), np.zeros((1, 5)), 0.1).wall_contacts[0])
        for _ in range(10)
    ]
    assert sum(counts) == 1 and chunked.wall_contacts[0] == 1


def independent_wall_forces(model, theta, dtheta, p, dp):
    """The walls' forces at the link CMs and their moments, from the law written in
    model.Walls' doc, with the brute-force solve's own link kinematics."""
    r, v, t, _ = link_kinematics(model, theta, dtheta, p, dp)
    w = model.walls
    k, c, mu = w.wall_stiffness_N_m, w.wall_damping_N_s_m, w.wall_friction
    vs, eps = w.wall_slip_m_s, w.wall_eps_m
    walls = [
        ((1.0, 0.0), 0.0),
        ((-1.0, 0.0), w.tank_length_m),
        ((0.0, 1.0), 0.0),
        ((0.0, -1.0), w.tank_width_m),
    ]  # inward normal N, offset o: gap = N . P + o

    def perp(a):
        return np.array([-a[1], a[0]])

    force = np.zeros((model.n, 2))
    moment = np.zeros(model.n)
    for i in range(model.n):
        b = model.skin[i]
        for end in (-1.0, 1.0):
            P = r[i] + end * model.l[i] * t[i]
            for normal, offset in walls:
                N = np.array(normal)
                delta = b - (N @ P + offset)
                if delta <= 0:
                    continue
                C = P - b * N  # the surface point
                vC = v[i] + dtheta[i] * perp(C - r[i])
                T = perp(N)
                spring = k * (delta - eps / 2) if delta >= eps else k * delta**2 / (2 * eps)
                fn = max(0.0, spring + c * min(delta / eps, 1.0) * -(N @ vC))
                vt = T @ vC
                ft = -mu * fn * vt / math.sqrt(vt * vt + vs * vs)
                F = fn * N + ft * T
                force[i] += F
                arm = C - r[i]
                moment[i] += arm[0] * F[1] - arm[1] * F[0]
    return force, moment


def test_contact_forces_enter_the_equations_like_a_brute_force_newton_euler_solve(backend):
    rng = np.random.default_rng(21)
    worst = 0.0
    contacts = 0
    for trial in range(30):
        n = int(rng.integers(3, 8))
        body = Body(
            lengths_m=rng.uniform(0.04, 0.15, n),
            masses_kg=rng.uniform(0.01, 0.3, n),
            height_m=rng.uniform(0.01, 0.05, n),
            width_m=rng.uniform(0.003, 0.04, n),
        )
        walls = Walls(
            tank_length_m=rng.uniform(1.0, 4.0),
            tank_width_m=rng.uniform(1.0, 3.0),
            wall_friction=rng.uniform(0.0, 1.0),
        )
        model = FishModel(body, Fluid(C_A=rng.uniform(0, 1)), walls=walls)
        # a curved body pushed a little into one wall (or two, in a corner)
        joints = rng.normal(size=n - 1) * 0.5
        side = trial % 4
        L, W = walls.tank_length_m, walls.tank_width_m
        pose = [(0.1, W / 2), (L - 0.1, W / 2), (L / 2, 0.1), (L / 2, W - 0.1)][side]
        y = initial_state(model, (*pose, rng.uniform(-np.pi, np.pi)), joints)
        theta, p = y[:n], y[n : n + 2]
        clearance = model.wall_clearance(theta, p).min()
        shift = clearance + rng.uniform(1e-5, 4e-3)  # into the nearest wall by up to 4 mm
        normal = [(-1, 0), (1, 0), (0, -1), (0, 1)][side]
        p = p + shift * np.array(normal)
        dtheta, dp = rng.normal(size=n) * 2.0, rng.normal(size=2) * 0.3
        u = rng.normal(size=n - 1) * 0.2
        state = np.concatenate([theta, p, dtheta, dp])
        external = independent_wall_forces(model, theta, dtheta, p, dp)
        contacts += int(np.any(external[0] != 0))
        P = dynamics_numpy.pack([model])
        module = dynamics_numba if backend == 'numba' else dynamics_numpy
        got = module.accelerations(state[None], u[None], P)[0]
        ref = np.concatenate(newton_euler(model, theta, dtheta, p, dp, u, external))
        worst = max(worst, np.max(np.abs(got - ref)) / np.max(np.abs(ref)))
    assert contacts >= 25  # the states do touch the walls
    assert worst < 1e-10


def test_a_start_in_a_wall_is_refused_and_bad_walls_name_the_field():
    with pytest.raises(SimulationError, match=r'reaches .* mm into a wall of its 3 x 2 m tank'):
        Simulator(FishModel(), poses=(2.95, 1.0, 0.0))
    Simulator(FishModel(walls=Walls(walls=False)), poses=(2.95, 1.0, 0.0))  # open water
    with pytest.raises(ModelError, match='tank_length_m must be finite and > 0'):
        Walls(tank_length_m=0.0)
    with pytest.raises(ModelError, match='wall_friction must be <= 1'):
        Walls(wall_friction=1.5)
    with pytest.raises(ModelError, match='walls must be true or false'):
        Walls(walls=0.5)
    assert FishModel().with_changes(walls=False).walls.walls is False
    with pytest.raises(ModelError, match='K_p'):  # the rest of the model still checks itself
        FishModel(control=JointControl(K_p=-1.0))
