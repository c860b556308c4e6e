"""The generator: gait switches without jumps, outputs in the documented frame."""

import math

import numpy as np
import pytest

from fish_cpg.generator import GaitGenerator
from fish_msgs_py.gait import PRESETS, GaitCommand

DT = 0.02  # the cpg node's default control period, s


def run(gen, seconds, dt=DT):
    out = []
    for _ in range(int(round(seconds / dt))):
        gen.advance(dt)
        out.append(gen.joint_targets())
    return np.array(out)


def largest_step_across_switch(dt):
    """Largest tick-to-tick joint-target change in the second after the paper's switch
    from Cruising-straight to S-turn (B 0 -> 3 and R 1 -> 0.7 in one command at 4 s)."""
    gen = GaitGenerator(PRESETS['cruising_straight'], settled=True)
    before = run(gen, 4.0, dt)
    gen.set_gait(GaitCommand.parse('{B: 3, R: 0.7}').resolve(gen.gait))
    assert gen.motion_class == 's_turn'
    after = run(gen, 1.0, dt)
    return np.abs(np.diff(np.vstack([before[-1:], after]), axis=0)).max()


def test_cruising_straight_to_s_turn_has_no_jump_in_joint_targets():
    # A jump would not shrink with the tick; a continuous signal's steps shrink with it.
    coarse, fine = largest_step_across_switch(DT), largest_step_across_switch(DT / 4)
    assert fine <= 0.3 * coarse
    # and the steps at the control rate stay small against the motion itself (~1 rad)
    assert coarse < 0.3


def test_oscillator_output_moves_no_faster_than_its_rates_allow_across_the_switch():
    gen = GaitGenerator(PRESETS['cruising_straight'], settled=True)
    run(gen, 2.0)
    gait = gen.gait.replace(B=3.0, R=0.7)
    gen.set_gait(gait)
    # Analytic bounds from eqs. 2-4: a critically damped step of size dB from rest peaks in
    # rate at k_b dB / (2 e); the phase rate is at most omega (1 + R) / (2 min(R, 1)).
    max_db = gait.k_b * 3.0 / (2 * math.e)
    max_dphi = gait.omega * (1 + gait.R) / (2 * min(gait.R, 1.0))
    bound = DT * (max_db + gait.M * max_dphi)
    alpha = [gen.state.alpha]
    for _ in range(200):
        alpha.append(gen.advance(DT).alpha)
    steps = np.abs(np.diff(alpha))
    assert steps.max() <= bound
    assert steps.max() > 0.5 * DT * gait.M * gait.omega  # it does move


def test_a_command_never_changes_the_state():
    gen = GaitGenerator(PRESETS['cruising_straight'])
    run(gen, 1.3)
    state = gen.state
    gen.set_gait(PRESETS['c_turn'])
    assert gen.state == state


def test_midline_starts_at_the_head_front_and_bends_to_the_right_for_positive_offset():
    gait = PRESETS['c_turn_stationary'].replace(M=0.0)
    gen = GaitGenerator(gait, settled=True)
    points = gen.midline_fish_head(41)
    assert points[0] == pytest.approx([0.0575, 0.0])
    assert points[1] == pytest.approx([-0.0575, 0.0])
    assert points[-1, 0] < -0.0575 - 0.2  # the tail is behind the head
    assert np.all(points[2:, 1] < 0)  # positive B: the body bends to -y, the fish's right
    # the tail tip is where the chain fit put it: the midline and the links agree
    alpha = gen.joint_targets()
    assert np.all(alpha > 0)
    theta = np.cumsum(alpha)
    links = gen.link_lengths
    tip = np.array([-0.0575, 0.0]) + np.sum(
        links[:, None] * np.column_stack([-np.cos(theta), -np.sin(theta)]), axis=0
    )
    assert points[-1] == pytest.approx(tip, abs=1e-9)


def test_tail_displacement_is_eq_8_in_metres():
    gait = PRESETS['cruising_straight']
    gen = GaitGenerator(gait, settled=True)
    s = gen.state
    h_end = (gait.c0 + gait.c1 + gait.c2) * (s.b + s.m * math.cos(s.phi - gait.k))
    assert gen.tail_displacement_m() == pytest.approx(h_end * 0.43)


def test_driven_joints_beyond_the_robot_are_refused():
    gen = GaitGenerator(PRESETS['cruising_straight'])
    with pytest.raises(ValueError, match='driven_joints'):
        gen.set_gait(gen.gait.replace(driven_joints=6))
    assert gen.gait == PRESETS['cruising_straight']


def largest_step_across_shape_change(dt, transition):
    """Largest tick-to-tick joint-target change around a switch that changes k, c and the
    driven joints (cruising_straight -> c_turn), with the given blend time."""
    gen = GaitGenerator(PRESETS['cruising_straight'], settled=True, shape_transition_s=transition)
    before = run(gen, 2.0, dt)
    gen.set_gait(PRESETS['c_turn'])
    after = run(gen, 1.0, dt)
    return np.abs(np.diff(np.vstack([before[-1:], after]), axis=0)).max(), gen


def test_a_shape_change_is_blended_without_a_jump():
    coarse, _ = largest_step_across_shape_change(DT, 0.5)
    fine, _ = largest_step_across_shape_change(DT / 4, 0.5)
    assert fine <= 0.35 * coarse  # continuous: the steps shrink with the tick
    jump_coarse, _ = largest_step_across_shape_change(DT, 0.0)
    jump_fine, _ = largest_step_across_shape_change(DT / 4, 0.0)
    assert jump_fine > 0.7 * jump_coarse  # without the blend it is a jump (the test can fail)


def test_after_the_blend_the_targets_are_the_new_gaits_exactly():
    _, gen = largest_step_across_shape_change(DT, 0.5)
    assert not gen.in_transition
    plain = GaitGenerator(PRESETS['c_turn'], shape_transition_s=0.0)
    plain.oscillator.state = gen.state
    np.testing.assert_allclose(gen.joint_targets(), plain.joint_targets(), atol=1e-12)


def test_offline_targets_blend_the_same_way_as_live_ticks():
    from fish_dynamics_sim.targets import gait_targets

    times, table = gait_targets(
        [(0.0, PRESETS['cruising_straight']), (2.0, PRESETS['c_turn'])],
        3.0,
        rate_hz=50.0,
        settled=True,
    )
    gen = GaitGenerator(PRESETS['cruising_straight'], settled=True)
    live = [gen.joint_targets()]
    for i in range(1, times.size):
        if abs(times[i] - 2.0) < 1e-9:
            gen.advance(0.02)
            gen.set_gait(PRESETS['c_turn'])
            live.append(gen.joint_targets())
            continue
        gen.advance(0.02)
        live.append(gen.joint_targets())
    np.testing.assert_allclose(np.array(live), table, atol=1e-9)


def test_a_batch_gives_the_numbers_of_n_single_generators_to_the_last_digit():
    from fish_cpg.generator import GaitBatch
    from fish_pilot.pilot import AT_REST

    rng = np.random.default_rng(2)
    n, frame = 7, 0.033
    since = np.linspace(0.0, frame, 5)
    shapes = ['cruising_straight', 'c_turn', 's_turn', 'small_radius_turn']
    batch = GaitBatch(n, AT_REST)
    singles = [GaitGenerator(AT_REST) for _ in range(n)]
    blended = 0
    for step in range(120):
        for f in range(n):
            if rng.uniform() < 0.15:  # a new gait: B, M, frequency and R, or another shape
                gait = PRESETS[shapes[rng.integers(len(shapes))]].replace(
                    B=round(float(rng.uniform(-5, 5)), 3),
                    M=round(float(rng.uniform(1, 5)), 3),
                    frequency=round(float(rng.uniform(0.4, 2.0)), 3),
                )
                batch.set_gait(f, gait)
                singles[f].set_gait(gait)
            if step == 60 and f % 3 == 0:  # a new episode
                batch.reset(f, AT_REST)
                singles[f] = GaitGenerator(AT_REST)
        targets = batch.joint_targets(since)
        for f, gen in enumerate(singles):
            b, m, phi = gen.oscillator.sample(since)
            one = gen.joint_targets(b, m, phi, elapsed=gen.transition_elapsed + since)
            assert np.array_equal(targets[f], one), (step, f)
            blended += gen.in_transition
        batch.advance(frame)
        for f, gen in enumerate(singles):
            gen.advance(frame)
            assert batch.state(f) == gen.state, (step, f)
    assert blended > 20  # shape changes were blended along the way


def test_a_batch_refuses_what_a_generator_refuses():
    from fish_cpg.generator import GaitBatch
    from fish_msgs_py.errors import GaitCommandError

    batch = GaitBatch(2)
    with pytest.raises(GaitCommandError, match='driven_joints'):
        batch.set_gait(1, PRESETS['cruising_straight'].replace(driven_joints=9))
    with pytest.raises(TypeError, match='expected a Gait'):
        batch.set_gait(0, {'B': 1})
    assert batch.gaits[1] == PRESETS['cruising_straight'].replace()  # unchanged
