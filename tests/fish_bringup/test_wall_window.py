"""Metrics that say when they are wrong (issue 27, item 2): a swim that touched a wall of the
tank is measured over the whole cycles before the contact, or not at all, and every command
says which window it used and why.

From the tank's centre the prototype's cruising_straight swim meets the far wall after about
11 s; in open water it swims on straight. The reference figures below come from independent
runs (open water) and from the written trajectories, never from the metrics under test.
"""

import csv
import json
import math
import warnings

import numpy as np
import pytest

from fish_bringup.cli import main
from fish_bringup.fit_cli import load_measurements
from fish_dynamics_sim import fit as F
from fish_dynamics_sim.model import build_model
from fish_msgs_py.gait import PRESETS
from fish_msgs_py.robot import load_robot

ROBOT = load_robot(None)
CRUISE = ['--gait', 'cruising_straight']


def simulate(out, *args):
    """fish simulate in this process; (exit code, metrics.json, trajectory.csv rows)."""
    code = main(['simulate', *CRUISE, *args, '-o', str(out)])
    metrics = json.loads((out / 'metrics.json').read_text())
    with open(out / 'trajectory.csv') as f:
        rows = {
            k: np.array([float(r[k]) for r in rows])
            for rows in [list(csv.DictReader(f))]
            for k in rows[0]
        }
    return code, metrics, rows


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """The 16 s swim in the tank and in open water."""
    base = tmp_path_factory.mktemp('runs')
    return {
        'tank': simulate(base / 'tank', '--duration', '16'),
        'open': simulate(base / 'open', '--duration', '16', '--set', 'walls=0'),
    }


def speed_over(rows, t0, t1):
    """The CM's path sampled at every whole second from t0 to t1, over the time (the paper's
    mean speed, by hand from trajectory.csv)."""
    at = np.arange(t0, t1 + 1e-9, 1.0)
    x, y = np.interp(at, rows['t_s'], rows['cm_x_m']), np.interp(at, rows['t_s'], rows['cm_y_m'])
    return float(np.sum(np.hypot(np.diff(x), np.diff(y))) / (t1 - t0))


def reached_wall_s(rows, margin=0.03):
    """When the head's centre came within the head's half length + margin of the far wall."""
    near = rows['head_x_m'] > ROBOT.tank.length_m - ROBOT.head_length_m / 2 - margin
    return float(rows['t_s'][np.flatnonzero(near)[0]])


def test_the_straight_swim_in_the_tank_is_measured_straight_before_the_wall(runs):
    code, m, rows = runs['tank']
    _, open_water, open_rows = runs['open']
    assert code == 0 and m['wall_contacts'] >= 1
    # a straight swim, at the open water's speed
    assert m['turning_radius_m'] is None
    assert abs(m['mean_yaw_rate_deg_s']) < 0.5
    assert m['mean_speed_m_s'] == pytest.approx(open_water['mean_speed_m_s'], rel=0.05)
    window = m['metrics_window']
    # the contact, where the trajectory shows the head at the far wall
    assert 8.0 < window['first_wall_contact_s'] <= reached_wall_s(rows)
    assert window['end_s'] <= window['first_wall_contact_s']
    assert window['start_s'] == 8.0 and window['cycles'] == window['end_s'] - 8.0 >= 2
    assert 'touched a wall' in window['reason']
    assert m['window_s'] == [window['start_s'], window['end_s']]
    # the open water's speed measured by hand over the same seconds
    assert m['mean_speed_m_s'] == pytest.approx(
        speed_over(open_rows, window['start_s'], window['end_s']), rel=0.02
    )


def test_an_open_water_run_keeps_the_last_half_and_its_numbers(runs):
    code, m, rows = runs['open']
    assert code == 0 and m['wall_contacts'] == 0
    assert m['metrics_window'] == {
        'start_s': 8.0,
        'end_s': 16.0,
        'cycles': 8,
        'first_wall_contact_s': None,
        'reason': 'no wall contact: metrics over 8.0-16.0 s (8 cycles), the whole cycles of '
        'the last half of the run',
    }
    assert m['window_s'] == [8.0, 16.0] and m['cycles'] == 8
    assert m['mean_speed_m_s'] == pytest.approx(speed_over(rows, 8.0, 16.0), rel=1e-6)


def test_the_text_line_says_which_window_and_why(tmp_path, capsys):
    assert main(['simulate', *CRUISE, '--duration', '16', '-o', str(tmp_path / 't')]) == 0
    text = capsys.readouterr().out
    assert 'turning radius straight, over 3 cycles' in text
    assert (
        'the fish touched a wall at 11.' in text and ': metrics over 8.0-11.0 s (3 cycles)' in text
    )


def test_a_run_with_no_cycle_before_the_wall_keeps_its_keys_null_with_the_reason(tmp_path, capsys):
    # 30 s: the last half starts at 15 s, after the contact
    assert (
        main(['simulate', *CRUISE, '--duration', '30', '--json', '-o', str(tmp_path / 'j')]) == 0
    )
    m = json.loads(capsys.readouterr().out)
    for key in (
        'mean_speed_m_s',
        'mean_yaw_rate_deg_s',
        'turning_radius_m',
        'mean_forward_speed_m_s',
        'tail_beat_amplitude_m',
        'cost_of_transport',
    ):
        assert key in m and m[key] is None, key
    assert m['duration_s'] == 30 and m['wall_time_s'] > 0 and m['cycles'] == 0
    window = m['metrics_window']
    assert window['start_s'] is None and window['end_s'] is None and window['cycles'] == 0
    assert (
        'before the metrics window of the last half of the run starts at 15.0 s'
        in window['reason']
        and 'no metrics' in window['reason']
    )
    assert main(['simulate', *CRUISE, '--duration', '30', '-o', str(tmp_path / 't')]) == 0
    text = capsys.readouterr().out
    assert 'no metrics' in text and 'mean speed' not in text
    assert (tmp_path / 't' / 'trajectory.png').stat().st_size > 10000


def test_every_sweep_row_says_its_window_and_contact(tmp_path, capsys):
    assert (
        main(
            [
                'sweep',
                *CRUISE,
                '--vary',
                'frequency=0.5:1.5:3',
                '--duration',
                '16',
                '-o',
                str(tmp_path / 's'),
            ]
        )
        == 0
    )
    assert '2 of 3 fish touched a wall' in capsys.readouterr().out
    with open(tmp_path / 's' / 'sweep.csv') as f:
        rows = list(csv.DictReader(f))
    assert [float(r['frequency']) for r in rows] == [0.5, 1.0, 1.5]
    slow, cruise, fast = rows
    assert (
        slow['first_wall_contact_s'] == ''
        and slow['metrics_window'].startswith('no wall contact')
        and float(slow['window_end_s']) == 16
    )
    assert 8 < float(cruise['first_wall_contact_s']) < 12
    assert float(cruise['window_end_s']) <= float(cruise['first_wall_contact_s'])
    assert cruise['turning_radius_m'] == '' and abs(float(cruise['mean_yaw_rate_deg_s'])) < 0.5
    # the fast fish hits the wall before the last half starts: no metrics, and why
    assert float(fast['first_wall_contact_s']) < 8 and fast['mean_speed_m_s'] == ''
    assert fast['window_start_s'] == '' and 'no metrics' in fast['metrics_window']
    assert (tmp_path / 's' / 'sweep.png').stat().st_size > 10000


OPTIMIZE = ['optimize', *CRUISE, '--vary', 'M=1:6', '--vary', 'k=1:6']


def test_optimize_without_a_candidate_giving_the_metric_fails_and_counts_them(tmp_path, capsys):
    out = tmp_path / 'x'
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # no empty-legend warning from the figure
        code = main(
            [
                *OPTIMIZE,
                '--objective',
                'turning_radius',
                '--evaluations',
                '8',
                '--duration',
                '2',
                '-o',
                str(out),
            ]
        )
    err = capsys.readouterr().err
    assert code == 1
    assert 'no candidate gave turning_radius_m' in err and 'no best_gait.yaml' in err
    assert not (out / 'best_gait.yaml').exists()
    report = json.loads((out / 'optimize.json').read_text())
    history = report['history']
    assert not any(h['feasible'] for h in history)
    assert report['evaluations'] == len(history) == report['infeasible'] > 1
    assert sum(report['infeasible_reasons'].values()) == len(history)
    assert all(h['reason'].startswith('no turning_radius_m') for h in history)
    assert report['best_gait'] is None and report['best_value'] is None
    assert (out / 'optimize.png').stat().st_size > 10000


def test_optimize_does_not_score_a_swim_that_touched_a_wall(tmp_path, capsys):
    # walls on, in a tank 2 m long: the fish starts 1 m from the far wall
    out = tmp_path / 'w'
    code = main(
        [
            *OPTIMIZE,
            '--objective',
            'speed',
            '--evaluations',
            '8',
            '--duration',
            '12',
            '--set',
            'walls=1',
            '--set',
            'tank_length=2.0',
            '-o',
            str(out),
        ]
    )
    report = json.loads((out / 'optimize.json').read_text())
    touched = [h for h in report['history'] if h.get('reason', '').startswith('touched a wall')]
    assert touched and not any(h['feasible'] for h in touched)
    assert all(h['value'] is None for h in touched)
    assert report['infeasible_reasons']['touched a wall'] == len(touched)
    assert report['infeasible'] == sum(not h['feasible'] for h in report['history'])
    # every candidate swims at least 0.06 m/s: 12 s reach the wall from 1 m away
    assert code == 1 and len(touched) == report['evaluations']
    assert 'touched a wall' in capsys.readouterr().err


def test_fit_does_not_score_a_simulated_swim_that_touched_a_wall():
    gait = PRESETS['cruising_straight']
    case = F.Case('tank', {'mean_speed_m_s': 0.13}, gait=gait, duration=16.0, period=gait.period)
    c_d = F.model_value(build_model({}), 'C_D')  # the model's own
    ev = F.Evaluator([case], ['C_D'], settings={'walls': 1.0})
    ((got,),) = ev.metrics([[c_d]])
    assert got is None
    assert np.all(F.residuals([case], [got]) == F.INFEASIBLE)
    ((_, label, why),) = ev.infeasible
    assert label == 'tank' and why.startswith('touched a wall at 11.')
    open_water = F.Evaluator([case], ['C_D'])  # the fit's default: open water
    ((free,),) = open_water.metrics([[c_d]])
    assert free['mean_speed_m_s'] == pytest.approx(0.135, rel=0.05) and not open_water.infeasible


@pytest.mark.parametrize('end_s, scored', [(11.0, True), (12.0, False)])
def test_fit_scores_a_swim_whose_wall_contact_comes_after_the_window_compared(end_s, scored):
    # a measured swim cut at its own contact (end_s) against its simulated twin in the tank:
    # the twin touches at about 11.4 s, after a window ending at 11 s but inside one to 12 s
    gait = PRESETS['cruising_straight']
    case = F.Case(
        'tank', {'mean_speed_m_s': 0.13}, gait=gait, duration=16.0, period=gait.period, end_s=end_s
    )
    c_d = F.model_value(build_model({}), 'C_D')
    ev = F.Evaluator([case], ['C_D'], settings={'walls': 1.0})
    ((got,),) = ev.metrics([[c_d]])
    if scored:
        assert got is not None and not ev.infeasible
        assert got['mean_speed_m_s'] == pytest.approx(0.135, rel=0.05)
    else:
        assert got is None and ev.infeasible[0][2].startswith('touched a wall at 11.')


def test_fit_fails_when_no_measured_swim_can_be_compared_at_the_end(tmp_path, capsys):
    table = tmp_path / 'runs.csv'
    table.write_text('gait,frequency,mean_speed_m_s,duration_s\ncruising_straight,1.0,0.13,16\n')
    out = tmp_path / 'f'
    assert (
        main(
            [
                'fit',
                str(table),
                '--free',
                'C_D',
                '--set',
                'walls=1',
                '--evaluations',
                '4',
                '-o',
                str(out),
            ]
        )
        == 1
    )
    err = capsys.readouterr().err
    assert 'no measured swim could be compared' in err and 'touched a wall at 11.' in err
    assert not (out / 'model.yaml').exists()
    report = json.loads((out / 'fit.json').read_text())
    assert report['infeasible'] == [f'{table}:2']
    assert report['infeasible_reasons'][f'{table}:2'].startswith('touched a wall at 11.')
    runs = report['infeasible_runs']
    assert runs['count'] == report['evaluations'] > 0  # every set of the search, counted
    assert all(r['reason'].startswith('touched a wall') for r in runs['first'])


def write_track(rows, path, every=4):
    """A track CSV (fish track's columns) of a simulated head."""
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['t', 'found', 'x', 'y', 'yaw', 'vx', 'vy', 'yaw_rate', 'confidence'])
        for i in range(0, rows['t_s'].size, every):
            w.writerow(
                [
                    rows['t_s'][i],
                    1,
                    rows['head_x_m'][i],
                    rows['head_y_m'][i],
                    rows['heading_rad'][i],
                    0,
                    0,
                    0,
                    1,
                ]
            )
    return path


def test_fit_measures_a_tracked_swim_before_it_touched_the_wall(runs, tmp_path):
    _, _, rows = runs['tank']
    _, _, open_rows = runs['open']
    track = write_track(rows, tmp_path / 'tank.csv')
    ((case,),) = [load_measurements([f'{track}=cruising_straight'], ROBOT)]
    assert 8.0 < case.end_s < reached_wall_s(rows)
    # the head's speed over the cycles before the wall: the open water's, by hand
    at = np.arange(8.0, case.end_s + 1e-9, 1.0)
    hx, hy = (np.interp(at, open_rows['t_s'], open_rows[k]) for k in ('head_x_m', 'head_y_m'))
    by_hand = float(np.sum(np.hypot(np.diff(hx), np.diff(hy))) / (at[-1] - at[0]))
    assert case.measured['mean_speed_m_s'] == pytest.approx(by_hand, rel=0.02)
    assert 'turning_radius_m' not in case.measured  # straight


def test_fit_refuses_a_tracked_swim_with_no_cycle_before_the_wall(runs, tmp_path):
    _, _, rows = runs['tank']
    keep = rows['t_s'] >= 6.0  # a track from 6 s to 16 s: its last half starts at 11 s
    track = write_track(
        {k: v[keep] - (6.0 if k == 't_s' else 0.0) for k, v in rows.items()}, tmp_path / 'late.csv'
    )
    with pytest.raises(F.FitError, match='touched a wall at 5.*cannot be fitted on'):
        load_measurements([f'{track}=cruising_straight'], ROBOT)


def test_analyze_of_a_tracked_run_says_it_touched_the_wall(runs, tmp_path, capsys):
    _, _, rows = runs['tank']
    track = write_track(rows, tmp_path / 'tank.csv')
    assert main(['analyze', str(track), '-o', str(tmp_path / 'a')]) == 0
    text = capsys.readouterr().out
    result = json.loads((tmp_path / 'a' / 'analysis.json').read_text())
    assert abs(result['overall']['mean_yaw_rate_deg_s']) < 2.0  # 3.2 with the wall's cycles
    assert 'the fish touched a wall at 11.' in text
    window = result['overall']['metrics_window']
    assert 8.0 < window['first_wall_contact_s'] <= reached_wall_s(rows)
    assert all(c['t1'] <= window['first_wall_contact_s'] for c in result['cycles'])
    assert window['end_s'] == result['cycles'][-1]['t1'] and window['start_s'] == 0.0


def test_analyze_of_a_free_track_is_unchanged_and_of_a_late_one_has_no_metrics(
    runs, tmp_path, capsys
):
    _, _, rows = runs['tank']
    early = {k: v[rows['t_s'] <= 8.0] for k, v in rows.items()}
    assert (
        main(
            [
                'analyze',
                str(write_track(early, tmp_path / 'e.csv')),
                '--json',
                '-o',
                str(tmp_path / 'e'),
            ]
        )
        == 0
    )
    overall = json.loads(capsys.readouterr().out)
    assert overall['metrics_window']['first_wall_contact_s'] is None
    assert overall['cycles'] == 8 and overall['window_s'] == [0.0, 8.0]
    by_hand = np.hypot(
        np.diff(np.interp(np.arange(9.0), early['t_s'], early['head_x_m'])),
        np.diff(np.interp(np.arange(9.0), early['t_s'], early['head_y_m'])),
    )
    assert overall['mean_speed_m_s'] == pytest.approx(float(by_hand.sum()) / 8.0, rel=1e-6)
    late = {k: v[rows['t_s'] >= 10.5] for k, v in rows.items()}
    assert (
        main(
            [
                'analyze',
                str(write_track(late, tmp_path / 'l.csv')),
                '--json',
                '-o',
                str(tmp_path / 'l'),
            ]
        )
        == 0
    )
    overall = json.loads(capsys.readouterr().out)
    assert overall['mean_speed_m_s'] is None and overall['turning_radius_m'] is None
    assert 'before a whole cycle' in overall['metrics_window']['reason']
    assert math.isclose(overall['metrics_window']['first_wall_contact_s'], 11.4, abs_tol=0.3)


def test_a_track_outside_the_robots_tank_is_refused_not_taken_for_a_contact():
    from fish_tracker.errors import TrackerError
    from fish_tracker.trajectory import wall_contact

    t = np.arange(0.0, 10.0, 0.1)
    x, y, yaw = 0.05 * t - 0.8, np.zeros_like(t), np.zeros_like(t)  # a centred origin
    with pytest.raises(TrackerError, match=r'not in the tank of the robot file.*--robot'):
        wall_contact(ROBOT, t, x, y, yaw)
    # the same swim in the tank's frame (origin at a corner) is free of the walls
    assert wall_contact(ROBOT, t, x + 1.5, y + 1.0, yaw) is None
