"""`fish kinematics` from the command line: identical files from two runs, the header, the CSV
and .npz holding the same numbers, and bad requests refused with the reason."""

import csv
import json

import numpy as np
import pytest

from fish_bringup.cli import main


def test_two_runs_write_identical_files_and_csv_equals_npz(tmp_path, capsys):
    a, b = tmp_path / 'a', tmp_path / 'b'
    args = [
        'kinematics',
        '{motion: s_turn, frequency: 1.25}',
        '--points',
        '21',
        '--steps-per-cycle',
        '16',
    ]
    assert main([*args, '-o', str(a)]) == 0
    assert main([*args, '-o', str(b)]) == 0
    for name in ('kinematics.json', 'midline.csv', 'outline.csv', 'kinematics.npz'):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    head = json.loads((a / 'kinematics.json').read_text())
    assert head['period_s'] == pytest.approx(0.8)
    assert head['sample_rate_hz'] == pytest.approx(20.0)
    assert head['steps'] == 17 and head['points'] == 21 and head['periodic'] is True
    assert head['gait']['R'] == 0.5 and head['motion'] == 's_turn'
    assert 'fish_head' in head['frames']['body'] and 'right' in head['sign_convention']
    data = np.load(a / 'kinematics.npz')
    assert json.loads(str(data['header'])) == head
    with open(a / 'midline.csv') as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 17 * 21
    got = np.array([[float(r[k]) for k in ('x', 'y', 'vx', 'vy')] for r in rows])
    want = np.concatenate([data['position'], data['velocity']], axis=-1).reshape(-1, 4)
    assert np.array_equal(got, want)  # repr round-trips every digit
    assert [float(r['t']) for r in rows[::21]] == list(data['t'])


@pytest.mark.parametrize(
    'extra, reason',
    [
        (['--points', '0'], 'from 2 .* to 10000'),
        (['--points', '50000'], 'from 2 .* to 10000'),
        (['--points', '10000', '--steps-per-cycle', '2000'], 'more than the 50,000,000'),
        (['--steps-per-cycle', '1'], 'steps per cycle'),
        (['--cycles', '0'], 'cycles must be > 0'),
    ],
)
def test_bad_requests_are_refused_with_the_reason(tmp_path, capsys, extra, reason):
    assert main(['kinematics', 'c_turn', *extra, '-o', str(tmp_path / 'k')]) == 2
    import re

    assert re.search(reason, capsys.readouterr().err)
    assert not (tmp_path / 'k').exists()


def test_a_bad_gait_is_refused(tmp_path, capsys):
    assert main(['kinematics', '{B: nan}', '-o', str(tmp_path / 'k')]) == 2
    assert 'bad gait' in capsys.readouterr().err


def test_a_simulated_free_swim_is_written_in_both_frames(tmp_path, capsys):
    out = tmp_path / 'swim'
    assert (
        main(
            [
                'kinematics',
                'cruising_straight',
                '--simulate',
                '3',
                '--points',
                '11',
                '--steps-per-cycle',
                '20',
                '-o',
                str(out),
            ]
        )
        == 0
    )
    head = json.loads((out / 'kinematics.json').read_text())
    assert head['periodic'] is False and 'tank' in head['frames']['tank']
    assert head['steps'] == 21 and head['simulation']['walls'] is False
    data = np.load(out / 'kinematics.npz')
    assert data['t'][0] == pytest.approx(2.0) and data['t'][-1] == pytest.approx(3.0)
    assert data['tank_position'].shape == (21, 11, 2)
    # the fish starts at the tank centre heading +x and swims forward: its nose moves to +x
    assert data['tank_position'][-1, 0, 0] > 1.5 + ROBOT_HEAD / 2
    with open(out / 'midline.csv') as f:
        assert next(csv.reader(f))[-4:] == ['x_tank', 'y_tank', 'vx_tank', 'vy_tank']


ROBOT_HEAD = 0.115
