"""Batches spread over Dask give what the serial run gives, bit for bit (cluster.py)."""

import json
import os
import sys

import numpy as np
import pytest

from fish_dynamics_sim import cluster
from fish_dynamics_sim import fit as F
from fish_dynamics_sim import optimize as O
from fish_dynamics_sim.cluster import Runner, SchedulerError, parse_scheduler
from fish_dynamics_sim.model import build_model
from fish_msgs_py.gait import PRESETS

pytest.importorskip('distributed', reason='the Dask schedulers need dask[distributed]')


@pytest.fixture(scope='module')
def two_workers():
    """A local cluster of two processes, started and stopped here."""
    with Runner('processes', 2) as runner:
        yield runner


def test_the_workers_integrate_a_reference_swim_as_this_process_does(two_workers):
    assert two_workers.n_workers == 2
    assert two_workers.identical
    assert set(two_workers.client.run(cluster.fingerprint).values()) == {cluster.fingerprint()}


def test_a_batch_is_cut_into_consecutive_tasks_that_cover_it(two_workers):
    assert Runner().split(7) == [(0, 7)]
    parts = two_workers.split(7)
    assert len(parts) == 4 and parts[0][0] == 0 and parts[-1][1] == 7
    assert all(a[1] == b[0] for a, b in zip(parts, parts[1:], strict=False))
    assert two_workers.split(1) == [(0, 1)]


SWEEP = [
    'sweep',
    '--gait',
    'small_radius_turn',
    '--vary',
    'B=6:10:3',
    '--vary',
    'C_D=0.3:0.7:2',
    '--duration',
    '3',
]


@pytest.fixture(scope='module')
def serial_sweep(tmp_path_factory):
    from fish_bringup.cli import main

    out = tmp_path_factory.mktemp('serial')
    assert main(SWEEP + ['-o', str(out)]) == 0
    return (out / 'sweep.csv').read_bytes()


def _sweep_on(tmp_path, scheduler, capsys):
    from fish_bringup.cli import main

    assert main(SWEEP + ['-o', str(tmp_path)] + scheduler) == 0
    assert 'tasks on Dask' in capsys.readouterr().out
    return (tmp_path / 'sweep.csv').read_bytes()


def test_the_sweep_csv_with_two_local_processes_equals_the_serial_one(
    tmp_path, serial_sweep, capsys
):
    got = _sweep_on(tmp_path, ['--scheduler', 'processes', '--workers', '2'], capsys)
    assert got == serial_sweep and serial_sweep.count(b'\n') == 6


def test_the_sweep_csv_on_a_scheduler_s_address_equals_the_serial_one(
    tmp_path, serial_sweep, two_workers, capsys
):
    address = two_workers.cluster.scheduler_address
    assert address.startswith('tcp://')
    assert _sweep_on(tmp_path, ['--scheduler', address], capsys) == serial_sweep


def test_the_sweep_csv_on_threads_equals_the_serial_one(tmp_path, serial_sweep, capsys):
    got = _sweep_on(tmp_path, ['--scheduler', 'threads', '--workers', '2'], capsys)
    assert got == serial_sweep


def _cases():
    cases = []
    for name, f in (('cruising_turn', 1.0), ('c_turn', 1.2), ('cruising_straight', 1.5)):
        g = PRESETS[name].replace(frequency=f)
        cases.append(F.Case(f'{name} {f:g} Hz', {}, gait=g, duration=5.0, period=g.period))
    truth = F.Evaluator(cases, ['C_D', 'C_f']).metrics([[0.5, 0.05]])[0]
    for case, got in zip(cases, truth, strict=True):
        case.measured = {
            'mean_speed_m_s': got['mean_speed_m_s'] * 1.01,
            'mean_yaw_rate_deg_s': got['mean_yaw_rate_deg_s'] * 0.99,
        }
    return cases


def _same(report_a, report_b):
    a, b = dict(report_a), dict(report_b)
    for r in (a, b):
        r.pop('wall_time_s')
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_a_fit_on_two_workers_equals_the_serial_fit(two_workers):
    cases = _cases()
    base = build_model({})
    free = [F.parse_free(n, base) for n in ('C_D', 'C_f')]
    serial = F.fit(cases, free, max_evaluations=12)
    spread = F.fit(cases, free, max_evaluations=12, runner=two_workers)
    assert serial.evaluations == spread.evaluations > 3
    assert np.array_equal(serial.fitted, spread.fitted)
    assert _same(serial.as_dict(cases), spread.as_dict(cases))


def test_an_optimisation_on_two_workers_finds_the_same_best_gait(two_workers):
    limits = O.Limits(np.full(5, -1.2), np.full(5, 1.2), np.full(5, 20.0))
    bounds = [O.parse_bound(b) for b in ('M=1:6', 'k=1:6')]
    kw = dict(
        settings={'walls': 0.0}, limits=limits, duration=4.0, max_evaluations=12, seed=3, popsize=6
    )
    serial = O.optimize(PRESETS['cruising_straight'], bounds, O.parse_objective('speed'), **kw)
    spread = O.optimize(
        PRESETS['cruising_straight'], bounds, O.parse_objective('speed'), runner=two_workers, **kw
    )
    assert spread.best_gait == serial.best_gait
    assert spread.best_value == serial.best_value
    assert spread.history == serial.history


@pytest.mark.parametrize(
    'text, message',
    [
        ('tcp://fish-lab', 'tcp://HOST:PORT'),
        ('tcp://host:99999', 'outside 1..65535'),
        ('fast', 'choose serial, processes, threads'),
        ('http://host:8786', 'tcp://HOST:PORT'),
    ],
)
def test_a_bad_scheduler_is_refused_with_what_is_valid(text, message):
    with pytest.raises(SchedulerError, match=message):
        parse_scheduler(text)


def test_workers_with_an_address_or_below_one_are_refused():
    with pytest.raises(SchedulerError, match='dask worker tcp://10.0.0.5:8786'):
        parse_scheduler('tcp://10.0.0.5:8786', 2)
    with pytest.raises(SchedulerError, match='>= 1'):
        parse_scheduler(None, 0)
    with pytest.raises(SchedulerError, match='needs --scheduler processes'):
        parse_scheduler('serial', 3)
    assert parse_scheduler(None, 2) == ('processes', 2)
    assert parse_scheduler() == ('serial', None)


def test_an_unreachable_scheduler_is_refused_with_the_reason(monkeypatch):
    monkeypatch.setattr(cluster, 'CONNECT_TIMEOUT_S', 2.0)
    with pytest.raises(
        SchedulerError,
        match=r'cannot reach the Dask scheduler at '
        r'tcp://127\.0\.0\.1:9.*dask scheduler',
    ):
        Runner('tcp://127.0.0.1:9')


def test_the_cli_refuses_a_bad_address_before_any_work(tmp_path, capsys):
    from fish_bringup.cli import main

    code = main(
        [
            'optimize',
            '--gait',
            'cruising_straight',
            '--vary',
            'M=1:6',
            '--vary',
            'k=1:6',
            '--scheduler',
            'tcp://nowhere',
            '-o',
            str(tmp_path),
        ]
    )
    assert code == 2
    assert 'tcp://HOST:PORT' in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_without_dask_a_scheduler_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, 'distributed', None)
    with pytest.raises(SchedulerError, match=r"pip install 'dask\[distributed\]'"):
        Runner('processes', 2)
    assert Runner().serial  # the default needs no Dask


def _die(_):
    os._exit(3)


def test_a_worker_that_dies_ends_the_run_with_what_to_check():
    import dask

    with dask.config.set({'distributed.scheduler.allowed-failures': 0}):
        with Runner('processes', 1) as runner:
            with pytest.raises(SchedulerError, match='worker died'):
                runner.map(_die, [0])


def _outputs(out, report):
    """The report without its wall time, and the other file's bytes."""
    data = json.loads((out / report).read_text())
    data.pop('wall_time_s')
    other = 'model.yaml' if report == 'fit.json' else 'best_gait.yaml'
    return data, (out / other).read_bytes()


def test_fish_fit_with_two_workers_writes_the_serial_run_s_files(tmp_path):
    from fish_bringup.cli import main

    table = tmp_path / 'runs.csv'
    table.write_text(
        'gait,frequency,mean_speed_m_s,mean_yaw_rate_deg_s,duration_s\n'
        'c_turn,1.0,0.03,-20,4\ncruising_straight,1.2,0.08,,4\n'
    )
    fit = ['fit', str(table), '--free', 'C_D', '--free', 'C_f', '--evaluations', '6']
    assert main(fit + ['-o', str(tmp_path / 'serial')]) == 0
    assert main(fit + ['--workers', '2', '-o', str(tmp_path / 'dask')]) == 0
    serial, spread = (
        _outputs(tmp_path / 'serial', 'fit.json'),
        _outputs(tmp_path / 'dask', 'fit.json'),
    )
    assert serial[0]['evaluations'] > 3
    assert json.dumps(spread[0], sort_keys=True) == json.dumps(serial[0], sort_keys=True)
    assert spread[1] == serial[1]


def test_fish_optimize_with_two_workers_writes_the_serial_run_s_files(tmp_path):
    from fish_bringup.cli import main

    search = [
        'optimize',
        '--gait',
        'cruising_straight',
        '--vary',
        'M=1:6',
        '--vary',
        'k=1:6',
        '--objective',
        'speed',
        '--duration',
        '3',
        '--evaluations',
        '12',
        '--seed',
        '3',
    ]
    assert main(search + ['-o', str(tmp_path / 'serial')]) == 0
    assert main(search + ['--workers', '2', '-o', str(tmp_path / 'dask')]) == 0
    serial, spread = (
        _outputs(tmp_path / 'serial', 'optimize.json'),
        _outputs(tmp_path / 'dask', 'optimize.json'),
    )
    assert serial[0]['evaluations'] > 6  # more than one population
    assert json.dumps(spread[0], sort_keys=True) == json.dumps(serial[0], sort_keys=True)
    assert spread[1] == serial[1]
