"""Ctrl-C during `fish fit` and `fish optimize` keeps the best so far and still writes every
output file (issue 13: "Ctrl-C keeps the best so far").

The evaluator is wrapped to raise KeyboardInterrupt once, at its (N + 1)-th call, as a Ctrl-C
between two batches would (the CLI's handler turns SIGINT into KeyboardInterrupt); every
call before it is recorded, and the best of those is found here from the recorded metrics.
"""

import csv
import json
import math

import pytest
import yaml

from fish_bringup.cli import main
from fish_dynamics_sim import fit as F
from fish_dynamics_sim import optimize as O
from fish_msgs_py.gait import Gait

MEASURED = {'c_turn': 0.06, 'cruising_straight': 0.09}  # mean_speed_m_s, made up


def interrupt_after(monkeypatch, cls, name, calls_before):
    """Wrap ``cls.name`` to record its calls and raise KeyboardInterrupt once, instead of its
    (calls_before + 1)-th call; returns the list of (args, result) before the interrupt."""
    real = getattr(cls, name)
    recorded, state = [], {'raised': False}

    def wrapper(self, *args, **kwargs):
        if len(recorded) == calls_before and not state['raised']:
            state['raised'] = True
            raise KeyboardInterrupt
        result = real(self, *args, **kwargs)
        if not state['raised']:
            recorded.append((args, result))
        return result

    monkeypatch.setattr(cls, name, wrapper)
    return recorded, state


def test_ctrl_c_during_fish_fit_keeps_the_best_so_far_and_writes_the_files(
    tmp_path, capsys, monkeypatch
):
    table = tmp_path / 'runs.csv'
    with open(table, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['gait', 'frequency', 'mean_speed_m_s', 'duration_s'])
        for gait, speed in MEASURED.items():
            w.writerow([gait, 1.0, speed, 6.0])
    recorded, state = interrupt_after(monkeypatch, F.Evaluator, 'metrics', 4)
    out = tmp_path / 'fit'
    assert main(['fit', str(table), '--free', 'C_D', '-o', str(out)]) == 0
    assert state['raised'] and len(recorded) == 4
    # the best parameter set of the calls before the interrupt, by the README's relative
    # error (floor 1 cm/s), computed here
    costs = {}
    for (values,), results in recorded:
        for row, res in zip(values, results, strict=True):
            costs[float(row[0])] = sum(
                ((r['mean_speed_m_s'] - MEASURED[g]) / max(MEASURED[g], 0.01)) ** 2
                for g, r in zip(MEASURED, res, strict=True)
            )
    assert len(costs) >= 2  # the search had moved before it was stopped
    best = min(costs, key=costs.get)
    report = json.loads((out / 'fit.json').read_text())
    assert report['interrupted'] is True and 'interrupted' in report['message']
    (c_d,) = report['parameters']
    assert c_d['fitted'] == best
    after = math.sqrt(costs[best] / len(MEASURED))
    assert report['rms_relative_error_after'] == pytest.approx(after, rel=1e-12)
    assert F.read_model_file(out / 'model.yaml') == {'C_D': best}
    assert (out / 'fit.png').stat().st_size > 10_000
    assert '[interrupted]' in capsys.readouterr().out


def test_ctrl_c_during_fish_optimize_keeps_the_best_so_far_and_writes_the_files(
    tmp_path, capsys, monkeypatch
):
    recorded, state = interrupt_after(monkeypatch, O.GaitEvaluator, 'run', 2)
    out = tmp_path / 'opt'
    assert (
        main(
            [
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
                '4',
                '--evaluations',
                '60',
                '-o',
                str(out),
            ]
        )
        == 0
    )
    assert state['raised'] and len(recorded) == 2  # the base gait, one population
    (base,), base_rows = recorded[0]
    (population,), rows = recorded[1]
    candidates = [
        (g, m['mean_speed_m_s'])
        for g, (m, violation, _) in zip([*base, *population], [*base_rows, *rows], strict=True)
        if violation == 0 and m is not None
    ]
    assert len(candidates) >= 2
    best_gait, best_speed = max(candidates, key=lambda c: c[1])
    report = json.loads((out / 'optimize.json').read_text())
    assert report['interrupted'] is True and 'interrupted' in report['message']
    assert len(report['history']) == 1 + len(population)  # nothing after the interrupt
    assert report['best_value'] == best_speed
    assert report['best_gait'] == best_gait.as_dict()
    written = yaml.safe_load((out / 'best_gait.yaml').read_text())['/**']['ros__parameters']
    assert Gait.from_dict(written) == best_gait
    assert (out / 'optimize.png').stat().st_size > 10_000
    assert '[interrupted]' in capsys.readouterr().out
