"""The simulator: accuracy of the integrator, reproducibility, failure, and conventions."""

import math

import numpy as np
import pytest

from fish_dynamics_sim import dynamics_numba
from fish_dynamics_sim.model import FishModel, Walls
from fish_dynamics_sim.simulator import DEFAULT_DT, SimulationError, Simulator
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py import contract
from fish_msgs_py.gait import PRESETS
from fish_msgs_py.metrics import angular_impulse_per_cycle

needs_numba = pytest.mark.skipif(
    not dynamics_numba.AVAILABLE,
    reason='the 10x finer reference (20 s at 0.1 ms) takes minutes on the numpy backend; '
    'the backends are shown equal step for step in test_backends_agree_step_for_step',
)


def run(gait, duration, dt=DEFAULT_DT, backend='auto', model=None, record_dt=0.01):
    times, table = gait_targets(gait, duration + 0.5)
    sim = Simulator(model or FishModel(), dt=dt, backend=backend)
    return sim.run(times, table, duration, record_dt=record_dt)


@needs_numba
@pytest.mark.parametrize('name', ['cruising_straight', 'c_turn'])
def test_the_default_step_is_within_1_percent_of_a_ten_times_finer_run(name):
    # both on numba (the fine run takes minutes on numpy, the coarse one 45 s); the numpy
    # backend takes the same steps to 1e-11 (test_backends_agree_step_for_step).
    # Open water: cruising straight for 20 s from the tank's centre would meet its wall.
    model = FishModel(walls=Walls(walls=False))
    coarse = run(PRESETS[name], 20.0, backend='numba', model=model)
    fine = run(PRESETS[name], 20.0, dt=DEFAULT_DT / 10, backend='numba', model=model)
    speed_c, speed_f = coarse.forward_speed()[0].mean(), fine.forward_speed()[0].mean()
    assert abs(speed_c - speed_f) <= 0.01 * abs(speed_f)
    path = np.sum(np.linalg.norm(np.diff(fine.cm[0], axis=0), axis=1))
    assert path > 0.5  # the fish did swim
    assert np.linalg.norm(coarse.cm[0, -1] - fine.cm[0, -1]) <= 0.01 * path
    head_c, head_f = coarse.head_pose()[0, -1], fine.head_pose()[0, -1]
    assert np.linalg.norm(head_c[:2] - head_f[:2]) <= 0.01 * path


def test_backends_agree_step_for_step():
    if not dynamics_numba.AVAILABLE:
        pytest.skip('numba is not installed: only the numpy backend exists here')
    gait = PRESETS['c_turn'].replace(driven_joints=0)
    a = run(gait, 2.0, backend='numpy')
    b = run(gait, 2.0, backend='numba')
    np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-11)
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9)


def test_the_same_inputs_give_the_identical_trajectory_and_every_output_is_finite(backend):
    a = run(PRESETS['s_turn'], 2.0, backend=backend)
    b = run(PRESETS['s_turn'], 2.0, backend=backend)
    assert np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u)
    outputs = [
        a.head_pose(),
        a.joint_angles(),
        a.joint_rates(),
        a.joint_torques(),
        a.forward_speed(),
        a.yaw_rate(),
        a.hydrodynamic_moment(),
        a.angular_momentum(),
        a.head_velocity(),
        *a.link_positions(),
    ]
    for out in outputs:
        assert np.all(np.isfinite(out))
    # no buffer shared between runs or with the simulator's state
    a.y[:] = 0.0
    assert not np.array_equal(a.y, b.y)


def test_a_diverging_state_stops_the_run_with_a_clear_error(backend):
    # the implicit PD makes absurd gains stable; an absurd drag coefficient is not
    model = FishModel().with_changes(C_D=1e9)
    with pytest.raises(SimulationError, match=r'fish 0 went non-finite at t = .* Lower K_p'):
        run(PRESETS['cruising_straight'], 1.0, dt=0.01, backend=backend, model=model)


def test_a_positive_b_c_turn_turns_the_fish_to_the_documented_side():
    traj = run(PRESETS['c_turn'], 6.0)
    turned = traj.head_pose()[0, -1, 2] - traj.head_pose()[0, 0, 2]
    assert abs(turned) > math.radians(60)
    assert np.sign(turned) == contract.YAW_SIGN_OF_POSITIVE_B
    assert np.sign(traj.yaw_rate()[0, 300:].mean()) == contract.YAW_SIGN_OF_POSITIVE_B


def test_mirrored_joint_targets_give_the_mirrored_swim():
    times, table = gait_targets(PRESETS['c_turn'], 4.5)
    right = Simulator().run(times, table, 4.0)
    left = Simulator().run(times, -table, 4.0)
    hr, hl = right.head_pose()[0], left.head_pose()[0]
    np.testing.assert_allclose(hl[:, 2], -hr[:, 2], atol=1e-9)
    np.testing.assert_allclose(hl[:, 0], hr[:, 0], atol=1e-9)
    np.testing.assert_allclose(hl[:, 1] - 1.0, -(hr[:, 1] - 1.0), atol=1e-9)


def test_a_positive_joint_angle_puts_the_tail_on_the_fish_s_right():
    sim = Simulator(FishModel())
    sim.reset(joint_angles=[0, 0, 0, 0, 0.5])  # heading +x in tank
    traj = sim.run(np.array([0.0]), np.array([[0, 0, 0, 0, 0.5]]), 0.0)
    X, Y = traj.link_positions()
    assert Y[0, 0, -1] < Y[0, 0, 0] - 0.01  # tail link centre at -y: the right
    np.testing.assert_allclose(traj.joint_angles()[0, 0], [0, 0, 0, 0, 0.5], atol=1e-12)
    # the head starts where asked: the centre of the tank, heading +x
    np.testing.assert_allclose(traj.head_pose()[0, 0], [1.5, 1.0, 0.0], atol=1e-12)


def test_angular_impulse_per_cycle_equals_the_integrated_hydrodynamic_moment():
    traj = run(PRESETS['s_turn'], 6.0, dt=0.0005, record_dt=0.0005)
    starts, impulse = angular_impulse_per_cycle(traj.t, traj.angular_momentum()[0], 1.0)
    moment = traj.hydrodynamic_moment()[0]
    assert len(impulse) == 6 and np.abs(impulse).max() > 1e-3
    for start, value in zip(starts, impulse, strict=True):
        sel = (traj.t >= start - 1e-9) & (traj.t <= start + 1.0 + 1e-9)
        integral = np.trapezoid(moment[sel], traj.t[sel])
        assert abs(integral - value) <= 0.01 * np.abs(impulse).max()


def test_a_batch_of_different_fish_equals_each_fish_alone():
    models = [FishModel(), FishModel().with_changes(K_p=50.0), FishModel().with_changes(C_D=0.4)]
    times, table = gait_targets(PRESETS['cruising_turn'], 1.5)
    batch = Simulator(models).run(times, table, 1.0)
    for f, model in enumerate(models):
        alone = Simulator(model).run(times, table, 1.0)
        np.testing.assert_allclose(batch.y[f], alone.y[0], rtol=0, atol=1e-13)
    assert not np.allclose(batch.y[0], batch.y[1])
