"""`fish optimize`: a faster gait within the joint limits that fish simulate reproduces, a
target radius reached, and bad input refused before any work."""

import json

import numpy as np
import pytest
import yaml

from fish_bringup.cli import main
from fish_dynamics_sim import optimize as O
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py.gait import FIELDS, PRESETS, Gait

CRUISE = [
    '--gait',
    'cruising_straight',
    '--vary',
    'M=1:6',
    '--vary',
    'k=1:6',
    '--vary',
    'c1=0:0.2',
    '--vary',
    'c2=0:0.3',
    '--objective',
    'speed',
]


@pytest.fixture(scope='module')
def faster(tmp_path_factory):
    out = tmp_path_factory.mktemp('opt') / 'o'
    code = main(['optimize', *CRUISE, '--evaluations', '60', '--duration', '8', '-o', str(out)])
    return code, out


def best_gait(out):
    data = yaml.safe_load((out / 'best_gait.yaml').read_text())
    return Gait.from_dict(data['/**']['ros__parameters'])


def test_it_finds_a_faster_gait_than_the_preset(faster):
    code, out = faster
    assert code == 0
    report = json.loads((out / 'optimize.json').read_text())
    assert report['best_value'] > 1.2 * report['base_value'], report
    assert report['evaluations'] >= 60 and report['objective'] == 'speed'
    gait = best_gait(out)
    for name, (lo, hi) in report['bounds'].items():
        assert lo <= getattr(gait, name) <= hi
    unvaried = set(FIELDS) - set(report['bounds'])
    assert all(getattr(gait, n) == getattr(PRESETS['cruising_straight'], n) for n in unvaried)
    assert (out / 'optimize.png').stat().st_size > 10000


def test_the_best_gait_stays_within_the_servo_driver_s_limits(faster):
    _, out = faster
    gait = best_gait(out)
    # recomputed here from the gait: the driver's defaults, +-1.2 rad and 20 rad/s
    times, table = gait_targets(gait, 8.0)
    assert np.abs(table).max() <= 1.2
    assert (np.abs(np.diff(table, axis=0)) / np.diff(times)[:, None]).max() <= 20.0


def test_fish_simulate_of_best_gait_yaml_reproduces_the_reported_value(faster, capsys):
    _, out = faster
    report = json.loads((out / 'optimize.json').read_text())
    capsys.readouterr()
    assert (
        main(
            [
                'simulate',
                '--gait',
                str(out / 'best_gait.yaml'),
                '--duration',
                '8',
                '--set',
                'walls=0',
                '--json',
                '-o',
                str(out / 'sim'),
            ]
        )
        == 0
    )
    metrics = json.loads(capsys.readouterr().out)
    assert metrics['mean_speed_m_s'] == pytest.approx(report['best_value'], rel=1e-9)


def test_a_target_turning_radius_is_reached_within_5_percent(tmp_path):
    out = tmp_path / 't'
    assert (
        main(
            [
                'optimize',
                '--gait',
                'small_radius_turn',
                '--vary',
                'B=3:9',
                '--objective',
                'turning_radius_m=0.12',
                '--evaluations',
                '30',
                '--duration',
                '8',
                '-o',
                str(out),
            ]
        )
        == 0
    )
    report = json.loads((out / 'optimize.json').read_text())
    assert report['best_value'] == pytest.approx(0.12, rel=0.05), report['best_value']


def test_tight_calibration_limits_rule_candidates_out(tmp_path):
    cal = tmp_path / 'cal.yaml'
    cal.write_text(
        yaml.safe_dump(
            {
                'joints': {
                    f'joint_{i + 1}': {
                        'channel': i,
                        'min_rad': -0.5,
                        'max_rad': 0.5,
                        'max_speed_rad_s': 4.0,
                    }
                    for i in range(5)
                }
            }
        )
    )
    out = tmp_path / 'c'
    assert (
        main(
            [
                'optimize',
                *CRUISE,
                '--calibration',
                str(cal),
                '--evaluations',
                '24',
                '--duration',
                '6',
                '-o',
                str(out),
            ]
        )
        == 0
    )
    report = json.loads((out / 'optimize.json').read_text())
    assert report['infeasible'] > 0
    assert report['limits']['max_rad'] == [0.5] * 5
    # the preset itself bends further than 0.5 rad: no value; the best found is feasible
    assert report['base_value'] is None and report['best_value'] > 0
    gait = best_gait(out)
    times, table = gait_targets(gait, 6.0)
    assert np.abs(table).max() <= 0.5 + 1e-9
    assert (np.abs(np.diff(table, axis=0)) / np.diff(times)[:, None]).max() <= 4.0 + 1e-9


@pytest.mark.parametrize(
    'args, message',
    [
        (['--vary', 'M=1:6', '--objective', 'fastest'], "unknown objective 'fastest'"),
        (['--vary', 'M=6:1'], 'LO must be below HI'),
        (['--vary', 'k_b=1:6'], "'k_b' cannot be searched"),
        (['--vary', 'k=-1:2'], "field 'k'"),
        (['--vary', 'M=1'], 'NAME=LO:HI'),
        (['--vary', 'M=1:2', '--vary', 'M=2:3'], 'named twice'),
        (['--vary', 'M=1:2', '--objective', 'turning_radius_m=-1'], 'finite and > 0'),
        (['--vary', 'M=1:2', '--objective', 'wobble=1'], 'a target names one of'),
        (['--vary', 'M=1:2', '--calibration', '/nonexistent.yaml'], 'calibration file'),
        (['--vary', 'M=1:2', '--evaluations', '0'], 'at least 1'),
    ],
)
def test_bad_input_is_refused_before_any_work(tmp_path, capsys, args, message):
    out = tmp_path / 'o'
    assert main(['optimize', '--gait', 'cruising_straight', *args, '-o', str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_the_objective_scores_by_hand():
    speed = O.parse_objective('speed')
    assert speed.score({'mean_speed_m_s': 0.2}) == -0.2  # maximised: CMA-ES minimises
    yaw = O.parse_objective('abs_yaw_rate')
    assert yaw.value({'mean_yaw_rate_deg_s': -12.0}) == 12.0
    target = O.parse_objective('turning_radius_m=0.3')
    assert target.score({'turning_radius_m': 0.33}) == pytest.approx(0.1)
    assert target.score({'turning_radius_m': None}) is None  # a straight swim: no radius


def test_candidates_that_go_non_finite_are_listed_with_their_gait_and_reason(
    tmp_path, monkeypatch
):
    from fish_dynamics_sim import cluster
    from fish_msgs_py.robot import load_robot

    threshold = 0.95  # rad: a candidate whose joint targets bend further "diverges"
    real = cluster.Simulator  # every batch of the search is simulated there

    class Diverging(real):
        def run(self, times, tables, duration, **kwargs):
            traj = super().run(times, tables, duration, **kwargs)
            peaks = np.abs(np.asarray(tables)).max(axis=(1, 2))[kwargs['table_index']]
            traj.failed = traj.failed | (peaks > threshold)
            return traj

    monkeypatch.setattr(cluster, 'Simulator', Diverging)
    out = tmp_path / 'd'
    assert (
        main(['optimize', *CRUISE, '--evaluations', '40', '--duration', '4', '-o', str(out)]) == 0
    )
    report = json.loads((out / 'optimize.json').read_text())
    runs = report['failed_runs']
    assert runs['count'] == report['non_finite'] > 0
    assert 0 < len(runs['first']) <= 20
    lengths = load_robot(None).driven_link_lengths_m

    def peak(gait):
        return np.abs(gait_targets(gait, 4.0 + 1 / 100, 100.0, link_lengths=lengths)[1]).max()

    for run in runs['first']:
        assert run['reason'] == 'went non-finite'
        assert peak(Gait.from_dict(run['gait'])) > threshold
    assert peak(best_gait(out)) <= threshold


def test_the_help_says_where_the_candidates_are_simulated(capsys):
    with pytest.raises(SystemExit):
        main(['optimize', '--help'])
    text = ' '.join(capsys.readouterr().out.split())
    assert 'where the candidates of each CMA-ES population are simulated' in text
