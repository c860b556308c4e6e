"""The metrics for biologists on simulated swims: the tail tip from an independent walk down
the chain, and the Strouhal number, slip ratio and cost of transport within what physics
allows."""

import math

import numpy as np
import pytest

from fish_dynamics_sim import offline
from fish_dynamics_sim.model import FishModel, Walls
from fish_msgs_py.gait import PRESETS

OPEN = FishModel(walls=Walls(walls=False))


@pytest.fixture(scope='module')
def cruise():
    gait = PRESETS['cruising_straight']
    return gait, offline.simulate(gait, 10.0, model=OPEN)


def test_the_tail_tip_is_the_end_of_the_chain_walked_from_the_head(cruise):
    _, result = cruise
    traj = result.trajectory
    head = traj.head_pose()[0]
    theta = traj.link_angles()[0]  # head first
    lengths = OPEN.body.lengths_m
    # from the head's centre back half the head, then each link's whole length
    x = head[:, 0] - lengths[0] / 2 * np.cos(theta[:, 0])
    y = head[:, 1] - lengths[0] / 2 * np.sin(theta[:, 0])
    for i in range(1, len(lengths)):
        x = x - lengths[i] * np.cos(theta[:, i])
        y = y - lengths[i] * np.sin(theta[:, i])
    np.testing.assert_allclose(offline.tail_tip(traj, 0), np.column_stack([x, y]), atol=1e-9)


def test_a_cruising_fish_has_a_strouhal_number_slip_ratio_and_cost_of_transport(cruise):
    gait, result = cruise
    m = result.metrics
    f, A, U = gait.frequency, m['tail_beat_amplitude_m'], m['mean_speed_m_s']
    assert 0.01 < A < sum(OPEN.body.lengths_m) / 2  # a tail beat, not the whole body
    assert m['strouhal_number'] == pytest.approx(f * A / U)
    # a fish in a resistive fluid is slower than its body wave: 0 < U / V < 1
    assert 0.0 < m['slip_ratio'] < 1.0
    wave = 2 * math.pi * f * sum(OPEN.body.lengths_m[1:]) / gait.k
    assert m['slip_ratio'] == pytest.approx(U / wave)
    assert m['mechanical_power_W'] > 0 and m['cost_of_transport'] > 0
    assert m['cost_of_transport'] == pytest.approx(
        m['mechanical_power_W'] / (sum(OPEN.body.masses_kg) * 9.80665 * U), rel=0.02
    )


def test_the_tail_beats_wider_when_the_body_wave_is_bigger():
    small, big = (
        offline.simulate(PRESETS['cruising_straight'].replace(M=M), 8.0, model=OPEN).metrics[
            'tail_beat_amplitude_m'
        ]
        for M in (1.0, 4.0)
    )
    assert big > 1.5 * small
