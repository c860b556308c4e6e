"""fish fit's core: known coefficients recovered from swims simulated with them, honest
uncertainties, and bad measurements refused before any work."""

import math

import numpy as np
import pytest

from fish_dynamics_sim import cluster
from fish_dynamics_sim import fit as F
from fish_dynamics_sim.model import build_model
from fish_msgs_py.gait import PRESETS

TRUTH = {'C_D': 0.5, 'C_f': 0.05}  # the defaults are 0.2 and 0.03
DURATION = 10.0


def swims(
    truth,
    noise=0.01,
    seed=3,
    gaits=('cruising_straight', 'cruising_turn', 'small_radius_turn', 'c_turn'),
    frequencies=(0.6, 1.0, 1.4),
):
    """Cases "measured" on the simulator with ``truth`` and relative noise: straight swims
    give their speed only (a straight fish's yaw drift is no measurement); turns all three."""
    cases = []
    for name in gaits:
        for f in frequencies:
            g = PRESETS[name].replace(frequency=f)
            cases.append(
                F.Case(
                    f'{name}@{f}',
                    {m: 1.0 for m in F.METRICS},
                    gait=g,
                    duration=DURATION,
                    period=g.period,
                )
            )
    ev = F.Evaluator(cases, list(truth))
    rng = np.random.default_rng(seed)
    for case, got in zip(cases, ev.metrics([list(truth.values())])[0], strict=True):
        keep = {'mean_speed_m_s': got['mean_speed_m_s']}
        if not case.label.startswith('cruising_straight'):
            keep['mean_yaw_rate_deg_s'] = got['mean_yaw_rate_deg_s']
            keep['turning_radius_m'] = got['turning_radius_m']
        case.measured = {k: float(v * (1 + noise * rng.normal())) for k, v in keep.items()}
    return cases


@pytest.fixture(scope='module')
def recovery():
    cases = swims(TRUTH)
    base = build_model({})
    free = [F.parse_free(name, base) for name in TRUTH]
    return cases, F.fit(cases, free, max_evaluations=60)


def test_known_coefficients_are_recovered_from_the_defaults_within_10_percent(recovery):
    cases, result = recovery
    report = result.as_dict(cases)
    for p in report['parameters']:
        truth = TRUTH[p['name']]
        assert p['start'] != pytest.approx(truth, rel=0.2)  # it had somewhere to go
        assert p['fitted'] == pytest.approx(truth, rel=0.10), p
    # 1 % noise on every measured value: the fit ends near that, from tens of percent
    assert report['rms_relative_error_before'] > 0.2
    assert report['rms_relative_error_after'] < 0.02
    assert result.evaluations <= 60


def test_the_reported_uncertainty_covers_the_error(recovery):
    cases, result = recovery
    for p in result.as_dict(cases)['parameters']:
        error = abs(math.log(p['fitted'] / TRUTH[p['name']]))
        assert not p['poorly_determined']
        assert 0 < p['relative_uncertainty'] < 0.1
        assert error <= 3 * p['relative_uncertainty'], p


def test_every_measurement_is_reported_before_and_after(recovery):
    cases, result = recovery
    report = result.as_dict(cases)
    assert len(report['measurements']) == len(cases)
    for m, case in zip(report['measurements'], cases, strict=True):
        assert set(m['measured']) == set(m['simulated_before']) == set(m['simulated_after'])
        assert m['label'] == case.label
    corr = np.array(report['correlation']['matrix'], float)
    np.testing.assert_allclose(np.diag(corr), 1.0, atol=1e-9)
    assert np.all(np.abs(corr) <= 1 + 1e-9)


def test_a_parameter_the_data_cannot_see_is_reported_poorly_determined():
    # straight swims give C_M (the fluid's added inertia of the links' rotation) almost no
    # say: 0.2 -> 0.4 changes the speed in the sixth digit
    cases = swims({'C_f': 0.05}, gaits=('cruising_straight',))
    base = build_model({})
    free = [F.parse_free('C_f', base), F.parse_free('C_M', base)]
    report = F.fit(cases, free, max_evaluations=30).as_dict(cases)
    by = {p['name']: p for p in report['parameters']}
    assert by['C_M']['poorly_determined'], by['C_M']
    assert not by['C_f']['poorly_determined']
    assert by['C_f']['fitted'] == pytest.approx(0.05, rel=0.1)


@pytest.mark.long
def test_cma_es_recovers_them_too():
    """`make long`, not CI (20 s of both cores): the fit's CMA-ES path is in CI on one
    parameter (the next test, past runs that fail) and through `fish optimize`
    (tests/fish_bringup/test_optimize_cli.py); this recovers all four within 10 %."""
    cases = swims(TRUTH, gaits=('cruising_straight', 'c_turn'), frequencies=(0.8, 1.4))
    base = build_model({})
    free = [F.parse_free(name, base) for name in TRUTH]
    result = F.fit(cases, free, method='cmaes', max_evaluations=100, seed=2)
    for p, value in zip(free, result.fitted, strict=True):
        assert value == pytest.approx(TRUTH[p.name], rel=0.10), (p.name, value)
    assert result.evaluations <= 100 + 10  # a last population may overrun by its size


def test_a_run_that_goes_non_finite_is_infeasible_and_the_fit_goes_on(monkeypatch):
    cases = swims({'C_D': 0.5}, noise=0.0, gaits=('c_turn',), frequencies=(1.0,))
    real = cluster.Simulator  # every batch is simulated there, serial or on Dask

    class Failing(real):
        def run(self, *args, **kwargs):
            traj = super().run(*args, **kwargs)
            # any fish with C_D above 1 "diverges"
            traj.failed = traj.failed | np.array([m.fluid.C_D > 1.0 for m in self.models])
            return traj

    monkeypatch.setattr(cluster, 'Simulator', Failing)
    ev = F.Evaluator(cases, ['C_D'])
    good, bad = ev.metrics([[0.5], [2.0]])
    assert good[0] is not None and bad[0] is None
    assert np.all(F.residuals(cases, bad) == F.INFEASIBLE)
    # started next to where every run fails: CMA-ES's samples on that side are penalised,
    # the search goes on to the optimum, and every failed run is listed
    base = build_model({'C_D': 0.9})
    result = F.fit(cases, [F.parse_free('C_D=0.1:3', base)], method='cmaes', max_evaluations=60)
    assert result.fitted[0] == pytest.approx(0.5, rel=0.05)
    assert result.infeasible == []  # the end is feasible
    runs = result.as_dict(cases)['infeasible_runs']
    assert runs['count'] > 0
    assert all(r['parameters']['C_D'] > 1.0 for r in runs['first'])
    assert len(ev.infeasible) == 1  # the Evaluator above: the C_D 2 run only


def test_a_zero_start_gets_bounds_of_its_own():
    p = F.parse_free('C_A', build_model({}))  # 0 in the paper's model
    assert p.lo == F.ZERO_START_BOUNDS['C_A'][0] and p.hi == F.ZERO_START_BOUNDS['C_A'][1]
    assert p.lo < p.start < p.hi


@pytest.mark.parametrize(
    'text, message',
    [
        ('C_X', "'C_X' cannot be fitted"),
        ('C_D=1:0.5', 'LO must be below HI'),
        ('C_D=0.5:0.5', 'LO must be below HI'),
        ('C_D=0:1', 'must stay within'),
        ('C_D=1', 'NAME=LO:HI'),
        ('C_D=a:b', 'NAME=LO:HI'),
        ('K_p=1:1e9', 'must stay within'),
    ],
)
def test_bad_bounds_are_refused_with_what_is_valid(text, message):
    with pytest.raises(F.FitError, match=message):
        F.parse_free(text, build_model({}))


GOOD = 'gait,frequency,mean_speed_m_s,weight\ncruising_straight,1.0,0.13,2\n'


def test_a_metrics_table_reads_gaits_frequencies_metrics_and_weights():
    text = (
        'gait,frequency,mean_speed_m_s,mean_yaw_rate_deg_s,turning_radius_m,weight,label\n'
        'cruising_straight,1.0,0.13,,,2,straight\n'
        '"{motion: c_turn, B: 3}",1.5,0.05,-20,0.15,,\n'
    )
    cases = F.read_metrics_table('runs.csv', text)
    assert [c.label for c in cases] == ['straight', 'runs.csv:3']
    assert cases[0].measured == {'mean_speed_m_s': 0.13} and cases[0].weight == 2.0
    assert cases[1].gait.B == 3.0 and cases[1].gait.frequency == 1.5
    assert cases[1].measured == {
        'mean_speed_m_s': 0.05,
        'mean_yaw_rate_deg_s': -20.0,
        'turning_radius_m': 0.15,
    }
    assert cases[1].weight == 1.0 and cases[1].period == pytest.approx(1 / 1.5)


@pytest.mark.parametrize(
    'text, message',
    [
        ('', 'empty'),
        ('gait,frequency,speed\nc_turn,1,0.1\n', r"line 1: unknown column\(s\) \['speed'\]"),
        ('gait,mean_speed_m_s\nc_turn,0.1\n', "no 'frequency' column"),
        ('gait,frequency,weight\nc_turn,1,1\n', 'no metric column'),
        ('gait,frequency,mean_speed_m_s\nc_turn,1,nan\n', 'line 2, column mean_speed_m_s'),
        ('gait,frequency,mean_speed_m_s\nc_turn,inf,0.1\n', 'line 2: frequency must be > 0'),
        ('gait,frequency,mean_speed_m_s\nfast_swim,1,0.1\n', "line 2: bad gait 'fast_swim'"),
        ('gait,frequency,mean_speed_m_s\n{B: 3, R: 2},1,0.1\n', 'line 2: 3 columns expected'),
        ('gait,frequency,mean_speed_m_s\nc_turn,1,\n', 'line 2: no metric measured'),
        ('gait,frequency,turning_radius_m\nc_turn,1,-0.2\n', 'turning_radius_m must be > 0'),
        ('gait,frequency,mean_speed_m_s,weight\nc_turn,1,0.1,0\n', 'weight must be > 0'),
        ('gait,frequency,mean_speed_m_s,duration_s\nc_turn,1,0.1,2\n', 'under four periods'),
        ('gait,frequency,mean_speed_m_s\n', 'no measurements'),
    ],
)
def test_a_bad_metrics_table_is_refused_with_the_line_and_column(text, message):
    with pytest.raises(F.FitError, match=message):
        F.read_metrics_table('runs.csv', text)


def test_the_model_file_round_trips_the_fitted_and_fixed_values(recovery, tmp_path):
    _, result = recovery
    path = tmp_path / 'model.yaml'
    path.write_text(F.model_yaml(result, {'K_p': 80.0}))
    got = F.read_model_file(path)
    assert got == {'K_p': 80.0, 'C_D': float(result.fitted[0]), 'C_f': float(result.fitted[1])}


@pytest.mark.parametrize(
    'text, message',
    [
        ('- 1\n', 'maps a node name'),
        ('/**: {ros__parameters: {C_D: .nan}}\n', 'C_D must be a finite number'),
        ('/**: {other: 1}\n', 'no ros__parameters'),
        ('/**: {ros__parameters: {camera_rate: 30.0}}\n', 'no model parameter'),
    ],
)
def test_a_bad_model_file_is_refused(text, message, tmp_path):
    path = tmp_path / 'm.yaml'
    path.write_text(text)
    with pytest.raises(F.FitError, match=message):
        F.read_model_file(path)


def test_bad_fit_options_are_refused_before_any_work():
    cases = F.read_metrics_table('r.csv', GOOD)
    free = [F.parse_free('C_D', build_model({}))]
    with pytest.raises(F.FitError, match='unknown method'):
        F.fit(cases, free, method='newton')
    with pytest.raises(F.FitError, match='nothing to fit'):
        F.fit(cases, [])
    with pytest.raises(F.FitError, match='at least 1'):
        F.fit(cases, free, max_evaluations=0)


def test_a_servo_speed_limit_comes_back_from_where_the_speed_stops_growing():
    # a hobby servo's speed limit: cruising faster than the servo can follow gains nothing;
    # the speeds at 1 to 4 Hz say where, and so what the limit is
    truth = {'servo_max_speed_rad_s': 6.0}
    cases = swims(
        truth, noise=0.005, gaits=('cruising_straight',), frequencies=(1.0, 2.0, 3.0, 4.0)
    )
    p = F.parse_free('servo_max_speed_rad_s', build_model({}))  # off: 0
    assert (p.lo, p.hi) == F.ZERO_START_BOUNDS['servo_max_speed_rad_s']
    result = F.fit(cases, [p], max_evaluations=40)
    assert result.fitted[0] == pytest.approx(6.0, rel=0.10)
    assert result.rms_after < 0.01 < result.rms_before
