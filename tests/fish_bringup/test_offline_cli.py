"""`fish simulate` and `fish sweep` as a user runs them: the CLI's own ``main`` called in this
process with its output captured (a new Python per call cost about 1.5 s of imports), the
exit status and the printed text as a process gives them."""

import contextlib
import io
import json
import os
import subprocess

import numpy as np
import pytest

from fish_dynamics_sim.targets import gait_targets, write_csv
from fish_msgs_py.gait import PRESETS

DESIGN_KEYS = {
    'mean_speed_m_s',
    'mean_yaw_rate_deg_s',
    'turning_radius_m',
    'duration_s',
    'wall_time_s',
}


def fish(*args, cwd=None):
    """``fish ARGS`` in this process: a CompletedProcess of its status, stdout and stderr."""
    from fish_bringup.cli import main

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main([str(a) for a in args])
            except SystemExit as exc:  # argparse's refusals
                code = exc.code if isinstance(exc.code, int) else 1
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(['fish', *args], code or 0, out.getvalue(), err.getvalue())


def test_simulate_json_prints_the_design_keys_and_writes_its_files(tmp_path):
    # open water: from the tank's centre the fish would meet the wall after about 11 s
    out = fish(
        'simulate',
        '--gait',
        'cruising_straight',
        '--duration',
        '20',
        '--json',
        '--set',
        'walls=false',
        '--output',
        str(tmp_path / 'run'),
    )
    assert out.returncode == 0, out.stderr
    metrics = json.loads(out.stdout)
    assert DESIGN_KEYS <= set(metrics)
    assert metrics['turning_radius_m'] is None  # straight
    assert 0.05 < metrics['mean_speed_m_s'] < 0.5 and metrics['duration_s'] == 20
    for name in ('trajectory.csv', 'metrics.json'):  # no trajectory.png unless --plot
        assert (tmp_path / 'run' / name).stat().st_size > 500
    header = (tmp_path / 'run' / 'trajectory.csv').read_text().splitlines()[0]
    assert header.startswith('t_s,cm_x_m,cm_y_m,head_x_m') and 'joint_5_torque_N_m' in header


def test_the_tank_s_walls_stop_the_fish_and_are_counted_unless_turned_off(tmp_path):
    import csv

    heads = {}
    for setting in ('walls=true', 'walls=false'):
        out = fish(
            'simulate',
            '--gait',
            'cruising_straight',
            '--duration',
            '16',
            '--json',
            '--set',
            setting,
            '-o',
            str(tmp_path / setting),
        )
        assert out.returncode == 0, out.stderr
        metrics = json.loads(out.stdout)
        with open(tmp_path / setting / 'trajectory.csv') as f:
            heads[setting] = max(float(r['head_x_m']) for r in csv.DictReader(f))
        assert (metrics['wall_contacts'] >= 1) == (setting == 'walls=true')
    assert heads['walls=true'] < 3.0 - 0.05 < 3.0 < heads['walls=false']
    out = fish(
        'simulate',
        '--gait',
        'cruising_straight',
        '--set',
        'walls=maybe',
        '-o',
        str(tmp_path / 'bad'),
    )
    assert out.returncode == 2 and "expected NAME=VALUE, received 'walls=maybe'" in out.stderr
    out = fish(
        'simulate',
        '--gait',
        'cruising_straight',
        '--set',
        'tank_length=1.55',
        '-o',
        str(tmp_path / 'small'),
    )
    assert out.returncode == 2 and 'into a wall of its 1.55 x 2 m tank' in out.stderr


def test_replaying_the_gait_s_joint_targets_from_csv_gives_the_same_swim(tmp_path):
    times, table = gait_targets(PRESETS['s_turn'], 8.5)
    write_csv(tmp_path / 'targets.csv', times, table)
    by_gait = json.loads(
        fish(
            'simulate', '--gait', 's_turn', '--duration', '8', '--json', '-o', str(tmp_path / 'a')
        ).stdout
    )
    out = fish(
        'simulate',
        '--joint-targets',
        str(tmp_path / 'targets.csv'),
        '--duration',
        '8',
        '--json',
        '-o',
        str(tmp_path / 'b'),
    )
    assert out.returncode == 0, out.stderr
    by_csv = json.loads(out.stdout)
    assert by_csv['turning_radius_m'] is not None
    for key in ('mean_speed_m_s', 'mean_yaw_rate_deg_s', 'turning_radius_m'):
        assert by_csv[key] == pytest.approx(by_gait[key], rel=1e-6)


@pytest.mark.parametrize(
    'content, words',
    [
        ('time,a,b\n0,1,2\n', 'joint columns must be joint_1'),
        ('t,joint_1,joint_2,joint_3,joint_4,joint_5\n0,0,0,0,0,x\n', ':2: not a number'),
        ('t,joint_1,joint_2,joint_3,joint_4,joint_5\n1,0,0,0,0,0\n0,0,0,0,0,0\n', 'increase'),
        ('t,joint_1,joint_2\n0,0,0\n', 'has 2 joints; the fish has 5'),
    ],
)
def test_a_bad_joint_target_csv_is_refused_with_the_line(tmp_path, content, words):
    path = tmp_path / 'bad.csv'
    path.write_text(content)
    out = fish(
        'simulate', '--joint-targets', str(path), '--duration', '2', '-o', str(tmp_path / 'o')
    )
    assert out.returncode == 2 and words in out.stderr


@pytest.mark.parametrize(
    'args, words',
    [
        (['--gait', '{R: 0}'], "'R' must be > 0"),
        (['--gait', 'c_turn', '--set', 'C_D=-1'], 'C_D must be finite and >= 0'),
        (['--gait', 'c_turn', '--set', 'Q=1'], 'unknown model parameter'),
        (['--gait', 'c_turn', '--switch', 'x={B: 1}'], '--switch takes T=GAIT'),
        (['--gait', 'c_turn', '--duration', '0.5'], 'no whole cycle'),
        ([], 'give --gait'),
    ],
)
def test_bad_simulate_arguments_say_what_is_wrong(tmp_path, args, words):
    out = fish('simulate', *args, '-o', str(tmp_path / 'o'))
    assert out.returncode == 2 and words in out.stderr, out.stderr


def test_sweep_writes_one_row_per_point_and_a_plot(tmp_path):
    out = fish(
        'sweep',
        '--gait',
        'small_radius_turn',
        '--vary',
        'B=6:10:3',
        '--vary',
        'K_p=50:100:2',
        '--duration',
        '4',
        '-o',
        str(tmp_path / 's'),
    )
    assert out.returncode == 0, out.stderr
    assert 'fish-steps/s' in out.stdout
    lines = (tmp_path / 's' / 'sweep.csv').read_text().splitlines()
    assert lines[0].startswith('swept,B,K_p,mean_speed_m_s')
    rows = [line.split(',') for line in lines[1:]]
    assert [r[0] for r in rows] == ['B'] * 3 + ['K_p'] * 2
    assert [float(r[1]) for r in rows[:3]] == [6, 8, 10]
    assert all(float(r[2]) == 100 for r in rows[:3])  # the base K_p kept
    yaw = np.array([float(r[4]) for r in rows[:3]])
    assert np.all(yaw < 0)  # every positive-B turn is clockwise
    assert (tmp_path / 's' / 'sweep.png').stat().st_size > 10000
    bad = fish('sweep', '--gait', 'c_turn', '--vary', 'B=1:2', '-o', str(tmp_path / 'x'))
    assert bad.returncode == 2 and 'NAME=START:STOP:COUNT' in bad.stderr


def test_a_grid_sweep_covers_every_combination(tmp_path):
    out = fish(
        'sweep',
        '--gait',
        'cruising_turn',
        '--vary',
        'frequency=0.5:1.5:2',
        '--vary',
        'B=0.5:1:2',
        '--grid',
        '--duration',
        '4',
        '-o',
        str(tmp_path / 'g'),
    )
    assert out.returncode == 0, out.stderr
    lines = (tmp_path / 'g' / 'sweep.csv').read_text().splitlines()
    combos = {(float(r.split(',')[1]), float(r.split(',')[2])) for r in lines[1:]}
    assert combos == {(0.5, 0.5), (0.5, 1.0), (1.5, 0.5), (1.5, 1.0)}
    assert all(r.startswith('grid,') for r in lines[1:])
    assert (tmp_path / 'g' / 'sweep.png').stat().st_size > 10000


def test_the_eel_robot_swims_offline_with_its_eight_joints_in_its_own_tank(tmp_path):
    out = fish(
        'simulate',
        '--robot',
        'eel',
        '--gait',
        'cruising_straight',
        '--duration',
        '6',
        '--json',
        '--output',
        str(tmp_path / 'eel'),
    )
    assert out.returncode == 0, out.stderr
    metrics = json.loads(out.stdout)
    assert 0.05 < metrics['mean_speed_m_s'] < 0.5
    import csv

    with open(tmp_path / 'eel' / 'trajectory.csv') as f:
        rows = list(csv.DictReader(f))
    assert 'joint_8_rad' in rows[0] and 'joint_9_rad' not in rows[0]
    # from the centre of its 4 x 2 m tank (the prototype's is 3 x 2 m)
    assert float(rows[0]['head_x_m']) == pytest.approx(2.0, abs=1e-3)
    assert max(abs(float(r['joint_8_rad'])) for r in rows) > 0.05  # the tail beats
    out = fish('simulate', '--robot', str(tmp_path / 'missing.yaml'), '--gait', 'c_turn')
    assert out.returncode == 2 and 'robot file' in out.stderr and 'No such file' in out.stderr


@pytest.mark.parametrize(
    'flags, drawn',
    [([], True), (['--json'], False), (['--json', '--plot'], True), (['--no-plot'], False)],
)
def test_simulate_draws_its_plot_unless_json_asks_only_for_numbers(tmp_path, capsys, flags, drawn):
    import json as json_module

    from fish_bringup.cli import main

    out = tmp_path / 'run'
    assert (
        main(
            ['simulate', '--gait', 'cruising_straight', '--duration', '2', '-o', str(out), *flags]
        )
        == 0
    )
    assert (out / 'trajectory.csv').is_file() and (out / 'metrics.json').is_file()
    assert (out / 'trajectory.png').is_file() is drawn
    printed = capsys.readouterr().out
    if '--json' in flags:
        assert json_module.loads(printed)['duration_s'] == 2.0
