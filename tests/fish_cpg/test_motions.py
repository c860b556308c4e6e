"""Table I classification of the presets and of the table's boundaries."""

import math

import pytest

from fish_cpg.motions import MOTIONS, classify
from fish_msgs_py.gait import PRESETS

PI = math.pi


@pytest.mark.parametrize('name', sorted(PRESETS))
def test_every_preset_of_tables_ii_and_iii_classifies_as_its_own_row(name):
    assert classify(PRESETS[name]) == name.removesuffix('_stationary')


def test_the_presets_cover_each_motion_of_table_i_in_both_tables():
    assert {n.removesuffix('_stationary') for n in PRESETS} == set(MOTIONS)
    assert len(PRESETS) == 2 * len(MOTIONS)


@pytest.mark.parametrize(
    'B, M, R, k, expected',
    [
        # B = M: the C-turn row needs R > 1 and k <= pi/2; with R < 1 and k > pi/2 it is S-turn.
        (3, 3, 3, PI / 8, 'c_turn'),
        (3, 3, 3, PI / 2, 'c_turn'),  # k = pi/2 is inside (0, pi/2]
        (3, 3, 3, PI / 2 * (1 + 1e-6), 'unclassified'),
        (3, 3, 0.5, PI / 2, 'unclassified'),  # S-turn needs k > pi/2
        (3, 3, 0.5, PI / 2 * (1 + 1e-6), 's_turn'),
        (3, 3, 0.5, PI, 's_turn'),  # k = pi is inside (pi/2, pi]
        (3, 3, 0.5, PI * (1 + 1e-6), 'unclassified'),
        (3, 3, 1, PI / 8, 'unclassified'),  # R = 1 fits neither C- nor S-turn
        (3, 3, 1, PI, 'unclassified'),  # nor cruising-turn (needs |B| < |M|)
        (-3, 3, 3, PI / 8, 'c_turn'),  # the table compares magnitudes
        # |B| > |M|
        (3 * (1 + 1e-6), 3, 3, PI / 8, 'small_radius_turn'),
        (6, 3, 3, PI / 2, 'small_radius_turn'),
        (6, 3, 1, PI / 8, 'unclassified'),
        (6, 3, 0.5, PI, 's_turn'),  # S-turn allows |B| >= |M|
        # |B| < |M|
        (1, 3, 1, PI, 'cruising_turn'),
        (-1, 3, 1, 0.1, 'cruising_turn'),
        (1, 3, 3, PI / 8, 'unclassified'),
        (1, 3, 0.5, PI, 'unclassified'),
        (3 * (1 - 1e-6), 3, 1, PI, 'cruising_turn'),
        (3, 3 * (1 - 1e-6), 1, PI, 'unclassified'),
        # B = 0
        (0, 3, 1, PI, 'cruising_straight'),
        (0, 3, 1, 0.0, 'unclassified'),  # k > 0 is required
        (0, 3, 1 + 1e-6, PI, 'unclassified'),
        (1e-6, 3, 1, PI, 'cruising_turn'),
    ],
)
def test_the_boundaries_of_table_i_land_in_the_right_row(B, M, R, k, expected):
    assert classify(B=B, M=M, R=R, k=k) == expected
