"""The joints' servos: a speed limit (a slewed reference), a deadband and a torque limit.

Expected values come from outside the simulator's servo code: a brute-force rate limiter
stepped at 10 us, the triangle's closed form, the work-energy balance of the joints, the
stored trajectories of the simulator from before the servo model (reference_runs.py).
"""

import math

import numpy as np
import pytest
import reference_runs

from fish_dynamics_sim import offline
from fish_dynamics_sim.model import (
    FishModel,
    Fluid,
    JointControl,
    ModelError,
    Servos,
    Walls,
    build_model,
)
from fish_dynamics_sim.simulator import Simulator, drop_first, join
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py.gait import PRESETS

OPEN_WATER = Walls(walls=False)
NO_FLUID = Fluid(C_f=0.0, C_D=0.0, C_M=0.0, C_A=0.0)
DT = 0.001
#: The sine targets of the speed-limit tests: amplitude, rad, and the servo's limit, rad/s
#: (the servo keeps up with A sin(2 pi f t) up to f = v / (2 pi A) = 0.8 Hz).
AMPLITUDE = 0.4
SPEED = 2.0


def sine_targets(frequency, duration, rate_hz=1000.0, n_joints=5):
    """(times, table) of A sin(2 pi f t + phase_j) on every joint (a wave down the body)."""
    t = np.arange(int(duration * rate_hz) + 2) / rate_hz
    phase = -np.arange(n_joints) * np.pi / 4
    return t, AMPLITUDE * np.sin(2 * np.pi * frequency * t[:, None] + phase)


def slewed_amplitude(frequencies, speed, duration, h=1e-5):
    """The steady amplitude of A sin(omega t) through a rate limiter of ``speed``, by brute
    force: r moves towards the target by at most speed * h every h, over the last two
    periods of ``duration``."""
    frequencies = np.asarray(frequencies, dtype=float)
    r = np.zeros_like(frequencies)
    low = np.full_like(frequencies, np.inf)
    high = np.full_like(frequencies, -np.inf)
    start = duration - 2.0 / frequencies
    step = speed * h
    for i in range(int(duration / h)):
        t = i * h
        target = AMPLITUDE * np.sin(2 * np.pi * frequencies * t)
        r += np.clip(target - r, -step, step)
        late = t >= start
        low = np.where(late, np.minimum(low, r), low)
        high = np.where(late, np.maximum(high, r), high)
    return (high - low) / 2


def amplitude(series, t, since):
    """Half the peak-to-peak of each column of ``series`` (R, k) over t >= since."""
    late = series[t >= since - 1e-12]
    return (late.max(axis=0) - late.min(axis=0)) / 2


def kinetic_energy(traj, f=0):
    """The links' kinetic energy (translation and rotation, with the fluid's added inertia
    lambda1), J, per recorded step."""
    model = traj.models[f]
    th, w, dp = traj.theta[f], traj.dtheta[f], traj.cm_velocity[f]
    dX, dY = model.link_velocities(th, w, dp)
    return 0.5 * (model.m * (dX**2 + dY**2)).sum(axis=1) + 0.5 * (
        (model.J + model.lambda1) * w**2
    ).sum(axis=1)


# --- the servo model off: today's simulator, bit for bit ---------------------------------

STORED = np.load(reference_runs.PATH)
SAME_MACHINE = str(STORED['fingerprint']) == reference_runs.fingerprint()
INF = math.inf
OFF = {
    'default': Servos(),
    'zeros': Servos(0.0, 0.0, 0.0),
    'inf': Servos(INF, INF, 0.0),
    'per joint': Servos((0.0, INF, 0.0, INF, 0.0), (INF, 0.0, INF, 0.0, INF), (0.0,) * 5),
}


def off_models(servos):
    models = {name: FishModel(servos=servos) for name in (*reference_runs.GAITS, 'wall')}
    models['batch'] = [FishModel(servos=servos), FishModel(servos=servos).with_changes(K_p=50.0)]
    return models


@pytest.mark.parametrize('variant', list(OFF))
def test_with_every_servo_off_the_trajectories_are_the_stored_ones_bit_for_bit(variant, backend):
    # the numpy backend is slow: its most telling runs (a turn, a wall contact, a batch)
    names = None if backend == 'numba' else ('c_turn', 'batch')
    if backend == 'numpy' and variant in ('zeros', 'inf'):
        names = ('c_turn',)
    got = reference_runs.runs(backend, off_models(OFF[variant]), names)
    label = reference_runs.numba_variant() if backend == 'numba' else backend
    for name, (y, u) in got.items():
        y0, u0 = STORED[f'{label}/{name}/y'], STORED[f'{label}/{name}/u']
        if SAME_MACHINE:
            assert np.array_equal(y, y0) and np.array_equal(u, u0), (
                f'{name} ({label}) differs from the stored run by '
                f'{np.abs(y - y0).max():.3g} in the state'
            )
        else:  # another machine or library: no bitwise claim (see reference_runs.py)
            np.testing.assert_allclose(y, y0, rtol=0, atol=1e-9)
    assert np.any(np.abs(got['c_turn'][0][0, -1] - got['c_turn'][0][0, 0]) > 0.05)


def test_a_fish_with_servos_leaves_a_fish_without_them_in_the_same_batch_unchanged(backend):
    times, table = gait_targets(PRESETS['c_turn'], 1.5)
    alone = Simulator(FishModel(), backend=backend).run(times, table, 1.0)
    limited = FishModel(servos=Servos(SPEED, 0.05, 0.01))
    batch = Simulator([limited, FishModel()], backend=backend).run(times, table, 1.0)
    assert np.array_equal(batch.y[1], alone.y[0]) and np.array_equal(batch.u[1], alone.u[0])
    assert not np.allclose(batch.y[0], alone.y[0], atol=1e-3)


# --- the speed limit ----------------------------------------------------------------------


def test_a_rate_limited_servo_s_reference_never_moves_faster_than_its_limit(backend):
    duration = 1.5
    times, table = sine_targets(3.0, duration + 0.1)
    model = FishModel(walls=OPEN_WATER, servos=Servos(max_speed_rad_s=SPEED))
    traj = Simulator(model, backend=backend).run(times, table, duration, record_dt=DT)
    ref = traj.joint_references()[0]
    step = np.abs(np.diff(ref, axis=0))
    # exactly, up to the round-off of r + v dt (a few ulp of the angles)
    assert step.max() <= SPEED * DT + 4 * np.spacing(np.abs(ref).max())
    assert step.max() >= SPEED * DT * (1 - 1e-9)  # and it does slew at the limit
    target = np.array([np.interp(traj.t, times, table[:, j]) for j in range(5)]).T
    assert np.abs(np.diff(target, axis=0)).max() > 3 * SPEED * DT  # the targets are faster
    assert np.all(traj.speed_limited_share()[0] > 0.5)


def test_a_rate_limited_joint_travels_no_faster_than_its_servo(backend):
    duration, frequency = 1.5, 3.0
    period = 1.0 / frequency
    times, table = sine_targets(frequency, duration + 0.1)
    travel = {}
    for speed in (0.0, SPEED):
        model = FishModel(walls=OPEN_WATER, servos=Servos(max_speed_rad_s=speed))
        traj = Simulator(model, backend=backend).run(times, table, duration, record_dt=DT)
        angles, rates = traj.joint_angles()[0], traj.joint_rates()[0]
        late = traj.t >= period
        travel[speed] = []
        for start in np.arange(period, duration - period + 1e-9, period):
            cycle = (traj.t >= start - 1e-9) & (traj.t <= start + period + 1e-9)
            travel[speed].append(np.abs(np.diff(angles[cycle], axis=0)).sum(axis=0))
        travel[speed] = np.array(travel[speed])
        peak = np.abs(rates[late]).max()
    # the joint's path over each cycle: at most the servo's (v T), within 1 %; its peak rate
    # overshoots v by up to 1.6 (measured 1.52): the PD catching up after each reversal of
    # its reference
    assert travel[SPEED].max() <= 1.01 * SPEED * period
    assert peak < 1.6 * SPEED
    assert travel[0.0].min() > 1.5 * SPEED * period  # without the limit: far more


def test_raising_the_frequency_past_the_servo_s_limit_makes_the_amplitude_fall_as_a_slewed_sine():
    frequencies = np.array([0.5, 1.0, 1.5, 2.0, 3.0, 4.0])
    duration = 4.0
    expected = slewed_amplitude(frequencies, SPEED, duration)
    # the brute force against the closed form: a triangle of amplitude pi v / (2 omega) once
    # v < 0.537 A omega; the target's own amplitude while the servo keeps up (0.8 Hz)
    omega = 2 * np.pi * frequencies
    triangle = SPEED / (AMPLITUDE * omega) < 0.53
    np.testing.assert_allclose(
        expected[triangle], np.pi * SPEED / (2 * omega[triangle]), rtol=1e-3
    )
    np.testing.assert_allclose(expected[frequencies <= 0.5], AMPLITUDE, rtol=1e-4)
    tables, times = [], None
    for f in frequencies:
        times, table = sine_targets(f, duration + 0.1)
        tables.append(table)
    model = FishModel(walls=OPEN_WATER, servos=Servos(max_speed_rad_s=SPEED))
    sim = Simulator([model] * len(frequencies))
    traj = sim.run(times, np.stack(tables), duration, record_dt=DT)
    for f, freq in enumerate(frequencies):
        since = duration - 2.0 / freq
        ref = amplitude(traj.joint_references()[f], traj.t, since)
        joint = amplitude(traj.joint_angles()[f], traj.t, since)
        # sampled every step, a sharp peak of the triangle may fall between two samples:
        # up to v dt lower
        np.testing.assert_allclose(
            ref, expected[f], rtol=1e-3, atol=SPEED * DT, err_msg=f'{freq} Hz'
        )
        # the joints follow their servos within 1.5 % (measured 1.1 % at 4 Hz)
        np.testing.assert_allclose(joint, expected[f], rtol=0.015, err_msg=f'{freq} Hz')
    assert np.all(np.diff(expected[frequencies >= 1.0]) < 0)  # it does fall


# --- the torque limit and the deadband ---------------------------------------------------


def test_a_torque_limited_joint_never_exceeds_its_torque(backend):
    limit = 0.05
    times, table = gait_targets(PRESETS['cruising_straight'].replace(frequency=2.0), 1.5)
    model = FishModel(walls=OPEN_WATER, servos=Servos(max_torque_N_m=limit))
    traj = Simulator(model, backend=backend).run(times, table, 1.0, record_dt=DT)
    u = np.abs(traj.joint_torques()[0])
    assert u.max() <= limit and u.max() == limit  # at its limit, never past it
    free = Simulator(FishModel(walls=OPEN_WATER), backend=backend).run(times, table, 1.0)
    assert np.abs(free.joint_torques()[0]).max() > 2 * limit


def test_a_torque_limited_servo_gives_the_body_no_more_energy_than_its_torque_can(backend):
    # no fluid: the joints' work is the body's kinetic energy, and a torque of at most u_max
    # does at most u_max times the joint's path of work
    limit = 0.02
    step = np.full((1, 5), 0.5)
    energy_ratio = {}
    for torque in (limit, 0.0):
        model = FishModel(fluid=NO_FLUID, walls=OPEN_WATER, servos=Servos(max_torque_N_m=torque))
        traj = Simulator(model, backend=backend).run(np.array([0.0]), step, 0.3, record_dt=DT)
        path = np.concatenate(
            [[0.0], np.cumsum(np.abs(np.diff(traj.joint_angles()[0], axis=0)).sum(axis=1))]
        )
        ke = kinetic_energy(traj)
        assert ke.max() > 1e-5
        energy_ratio[torque] = (ke[1:] / (limit * path[1:])).max()
    assert energy_ratio[limit] <= 1.01
    assert energy_ratio[0.0] > 2  # the PD alone puts in far more


def test_a_target_step_inside_the_deadband_moves_nothing(backend):
    band = 0.05
    model = FishModel(walls=OPEN_WATER, servos=Servos(deadband_rad=band))
    sim = Simulator(model, backend=backend)
    y0 = sim.y.copy()
    traj = sim.run(np.array([0.0]), np.full((1, 5), 0.6 * band), 0.5)
    assert np.all(traj.y[0] == y0[0]) and np.all(traj.u == 0.0)
    # a step past the band: the joints move and stop inside it, short of the target
    target = 3 * band
    end = {}
    for d in (band, 0.0):
        model = FishModel(walls=OPEN_WATER, servos=Servos(deadband_rad=d))
        traj = Simulator(model, backend=backend).run(np.array([0.0]), np.full((1, 5), target), 1.0)
        end[d] = traj.joint_angles()[0, -1]
    # (past its edge too: the fast step carries some joints through the band, measured
    # 0.05000023 from the target after 1 s, still settling onto the far edge)
    assert np.all(np.abs(target - end[band]) <= band + 1e-5)
    assert np.all(np.abs(end[band]) > target - band - 1e-5)  # they did move
    assert np.any(np.abs(target - end[band]) > 0.25 * band)
    assert np.all(np.abs(target - end[0.0]) < 1e-3)


# --- the servos and the integrator --------------------------------------------------------

ALL_ON = Servos(max_speed_rad_s=10.5, max_torque_N_m=0.08, deadband_rad=0.01)


def test_backends_agree_with_every_servo_limit_on():
    if 'numba' not in reference_runs.backends():
        pytest.skip('numba is not installed: only the numpy backend exists here')
    gait = PRESETS['c_turn'].replace(driven_joints=0, frequency=2.0)
    times, table = gait_targets(gait, 1.5)
    model = FishModel(servos=ALL_ON)
    a = Simulator(model, backend='numpy').run(times, table, 1.0)
    b = Simulator(model, backend='numba').run(times, table, 1.0)
    assert a.speed_limited_steps.sum() > 50 and np.abs(a.u).max() == 0.08
    np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-8)
    np.testing.assert_allclose(a.references, b.references, rtol=0, atol=1e-12)
    assert np.abs(a.speed_limited_steps - b.speed_limited_steps).max() <= 2


def test_the_servos_references_carry_over_from_one_run_to_the_next(backend):
    times, table = sine_targets(3.0, 1.2)
    model = FishModel(walls=OPEN_WATER, servos=ALL_ON)
    whole = Simulator(model, backend=backend).run(times, table, 1.0)
    sim = Simulator(model, backend=backend)
    parts = [sim.run(times, table, 0.5), sim.run(times, table, 0.5)]
    joined = join([parts[0], drop_first(parts[1])])
    np.testing.assert_allclose(joined.y, whole.y, rtol=0, atol=1e-9)
    np.testing.assert_allclose(joined.references, whole.references, rtol=0, atol=1e-9)
    assert joined.steps == whole.steps == 1000
    assert abs(int(joined.speed_limited_steps.sum()) - int(whole.speed_limited_steps.sum())) <= 2
    # a reset puts the servos back at their joints
    sim.reset()
    np.testing.assert_array_equal(sim.servo_reference, 0.0)


def test_with_servos_the_default_step_is_within_3_percent_in_speed_of_a_ten_times_finer_run():
    if 'numba' not in reference_runs.backends():
        pytest.skip('the 0.1 ms reference takes minutes on the numpy backend')
    gait = PRESETS['cruising_straight'].replace(frequency=3.0)
    times, table = gait_targets(gait, 6.5)
    # the speed limit alone keeps the PD's 1 % (measured 0.15 %); the torque limit switches
    # the joints' stiffness on and off within steps: measured 1.7 % in speed with all three
    # on (2.2 % with the torque limit of 0.2 N m alone), the end point 3.6 % of the path off
    # (the straight swim's heading drifts)
    servos = Servos(max_speed_rad_s=10.5, max_torque_N_m=0.2, deadband_rad=0.01)
    for servo, bar, end_bar in ((Servos(max_speed_rad_s=10.5), 0.01, 0.01), (servos, 0.03, 0.05)):
        model = FishModel(walls=OPEN_WATER, servos=servo)
        coarse = Simulator(model, dt=DT).run(times, table, 6.0)
        fine = Simulator(model, dt=DT / 10).run(times, table, 6.0)
        assert coarse.speed_limited_share().max() > 0.3
        speed_c, speed_f = coarse.forward_speed()[0].mean(), fine.forward_speed()[0].mean()
        assert speed_f > 0.1 and abs(speed_c - speed_f) <= bar * speed_f
        path = np.sum(np.linalg.norm(np.diff(fine.cm[0], axis=0), axis=1))
        assert np.linalg.norm(coarse.cm[0, -1] - fine.cm[0, -1]) <= end_bar * path


# --- parameters ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    'changes, message',
    [
        ({'max_speed_rad_s': -1.0}, r'max_speed_rad_s must be >= 0 \(0 or inf: off\).*-1\.0'),
        ({'max_torque_N_m': math.nan}, r'max_torque_N_m must be >= 0 .*nan'),
        ({'deadband_rad': math.inf}, r'deadband_rad must be finite and >= 0.*inf'),
        (
            {'deadband_rad': 'wide'},
            r"deadband_rad must be a number or one number per joint.*'wide'",
        ),
        ({'max_speed_rad_s': ()}, r'max_speed_rad_s must be >= 0'),
    ],
)
def test_bad_servo_values_are_refused_with_the_field_and_the_value(changes, message):
    with pytest.raises(ModelError, match=message):
        Servos(**changes)


def test_servo_values_per_joint_must_number_the_joints():
    with pytest.raises(
        ModelError,
        match=r'max_speed_rad_s has 3 values for 5 joints: give one '
        'for all joints or one per joint, head to tail',
    ):
        FishModel(servos=Servos(max_speed_rad_s=(1.0, 2.0, 3.0)))
    model = FishModel(servos=Servos(max_speed_rad_s=(1.0, 2.0, 3.0, 4.0, 0.0)))
    # head to tail given, tail first in the model; 0 is off (inf)
    np.testing.assert_array_equal(model.servo_speed, [INF, 4.0, 3.0, 2.0, 1.0])
    np.testing.assert_array_equal(model.servo_torque, [INF] * 5)
    assert FishModel().with_changes(deadband_rad=0.02).servos.describe() == 'deadband_rad 0.02 rad'
    assert not Servos().on and Servos(deadband_rad=0.01).on and Servos().describe() == 'off'


def test_the_offline_tools_take_the_servo_settings_and_name_them_in_errors():
    model = build_model(
        {'servo_max_speed_rad_s': 10.5, 'servo_max_torque_N_m': 0.2, 'servo_deadband_rad': 0.01}
    )
    assert model.servos == Servos(10.5, 0.2, 0.01)
    assert build_model({}).servos == Servos()
    with pytest.raises(offline.OfflineError, match=r'servo_deadband_rad must be finite and >= 0'):
        build_model({'servo_deadband_rad': -0.1})
    name, values = offline.parse_vary('servo_max_speed_rad_s=0:10:3')
    assert name == 'servo_max_speed_rad_s' and list(values) == [0, 5, 10]


def test_the_sim_node_declares_the_servo_parameters_with_ranges_and_units():
    node = pytest.importorskip('fish_dynamics_sim.node', reason='needs rclpy (the [ros] extra)')
    for name, unit, high in (
        ('servo_max_speed_rad_s', '[rad/s]', 1e4),
        ('servo_max_torque_N_m', '[N m]', 1e4),
        ('servo_deadband_rad', '[rad]', 0.5),
    ):
        default, text, extras = node.PARAMETERS[name]
        assert default == 0.0 and unit in text and '(0: off' in text
        (limits,) = extras['floating_point_range']
        assert (limits.from_value, limits.to_value) == (0.0, high)
    # the node builds its model from its parameters of these names (model.build_model)
    from fish_dynamics_sim.model import MODEL_PARAMETERS, build_model

    assert set(MODEL_PARAMETERS) <= set(node.PARAMETERS)
    p = {'servo_max_speed_rad_s': 10.5, 'servo_max_torque_N_m': 0.0, 'servo_deadband_rad': 0.01}
    assert build_model(p).servos == Servos(10.5, 0.0, 0.01)
    assert build_model(dict.fromkeys(p, 0.0)).servos == Servos()


def test_the_docs_document_the_servo_parameters():
    from pathlib import Path

    guide = (Path(__file__).resolve().parents[2] / 'docs' / 'guides' / 'simulate.md').read_text()
    servos = guide[guide.index("## The joints' servos") :]
    for name in ('servo_max_speed_rad_s', 'servo_max_torque_N_m', 'servo_deadband_rad'):
        assert f'`{name}`' in servos, name


def test_stiffer_gains_do_not_change_the_reference():
    # the reference is the servo's command: it does not depend on the joint it drives
    times, table = sine_targets(3.0, 1.2)
    refs = []
    for K_p in (100.0, 30.0):
        model = FishModel(
            control=JointControl(K_p=K_p), walls=OPEN_WATER, servos=Servos(max_speed_rad_s=SPEED)
        )
        refs.append(Simulator(model).run(times, table, 1.0).references)
    np.testing.assert_array_equal(refs[0], refs[1])
