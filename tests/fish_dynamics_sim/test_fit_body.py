"""Per-link body values (``FIELD.LINK``, e.g. ``width_m.tail``): in the model in place of the
robot file's, fitted by fish fit, and written to a robot file every tool takes."""

import dataclasses

import numpy as np
import pytest
import yaml

from fish_dynamics_sim import fit as F
from fish_dynamics_sim.errors import OfflineError
from fish_dynamics_sim.model import build_model
from fish_msgs_py.gait import PRESETS
from fish_msgs_py.robot import PROTOTYPE, load_robot, robot_from_mapping


def _robot_with(field, link, value):
    """The prototype with one link value changed, built from its file's content (not
    through the code under test)."""
    data = yaml.safe_load(open(PROTOTYPE.source).read())
    for item in data['links']:
        if item['name'] == link:
            item[field] = value
    return robot_from_mapping(data, 'edited prototype')


def test_a_link_value_replaces_the_robot_files_and_only_that_one():
    model = build_model({'mass_kg.tail': 0.02, 'width_m.link_2': 0.03, 'C_D': 0.3})
    assert model.body.masses_kg[-1] == 0.02
    assert model.body.width_m[2] == 0.03
    assert model.fluid.C_D == 0.3
    base = build_model({})
    assert model.body.masses_kg[:-1] == base.body.masses_kg[:-1]
    assert model.body.width_m[:2] + model.body.width_m[3:] == (
        base.body.width_m[:2] + base.body.width_m[3:]
    )
    assert model.body.height_m == base.body.height_m
    assert model.body.lengths_m == base.body.lengths_m
    # the same model as a robot file edited by hand
    edited = build_model({}, _robot_with('mass_kg', 'tail', 0.02))
    assert edited.body.masses_kg == build_model({'mass_kg.tail': 0.02}).body.masses_kg


def test_link_values_on_another_robot_use_its_link_names():
    eel = load_robot('eel')
    last = eel.links[-1].name
    model = build_model({f'height_m.{last}': 0.01}, eel)
    assert model.body.height_m[-1] == 0.01
    assert model.body.n_links == eel.n_links
    short = dataclasses.replace(eel, links=eel.links[:3], joints=eel.joints[:2])
    missing = eel.links[3].name
    with pytest.raises(OfflineError, match=rf"no link '{missing}'.*its links: head"):
        build_model({f'height_m.{missing}': 0.01}, short)


@pytest.mark.parametrize(
    'name, value, match',
    [
        ('mass_kg.fin', 0.1, r"no link 'fin'; its links: head, link_1"),
        ('mass_kg.tail', -0.1, r'mass_kg.tail must be finite and > 0'),
        ('length_m.tail', 0.1, r'unknown model parameter.*mass_kg.LINK'),
        ('colour.tail', 0.1, r'unknown model parameter'),
    ],
)
def test_bad_link_values_are_refused_with_what_is_valid(name, value, match):
    with pytest.raises(OfflineError, match=match):
        build_model({name: value})


def test_parse_free_takes_a_link_value_and_bounds_it_around_the_robots():
    base = build_model({})
    p = F.parse_free('width_m.tail', base)
    assert p.start == PROTOTYPE.links[-1].width_m
    assert p.lo == pytest.approx(p.start / F.DEFAULT_BOUND_FACTOR)
    assert p.hi == pytest.approx(p.start * F.DEFAULT_BOUND_FACTOR)
    assert F.parse_free('mass_kg.head=0.1:0.4', base).hi == 0.4
    with pytest.raises(F.FitError, match=r"no link 'fin'"):
        F.parse_free('mass_kg.fin', base)
    with pytest.raises(F.FitError, match=r'must stay within'):
        F.parse_free('height_m.tail=0.01:5', base)


def test_a_tail_fin_width_is_recovered_and_written_to_a_robot_file(tmp_path):
    """Swims "measured" with a wider tail fin (0.008 m, the file says 0.005): the fit of
    width_m.tail from the file's value finds it within 5 %."""
    truth = 0.008
    cases = []
    for f in (0.8, 1.2):
        g = PRESETS['cruising_straight'].replace(frequency=f)
        cases.append(
            F.Case(f'cruising@{f}', {'mean_speed_m_s': 1.0}, gait=g, duration=8.0, period=g.period)
        )
    ev = F.Evaluator(cases, ['width_m.tail'])
    for case, got in zip(cases, ev.metrics([[truth]])[0], strict=True):
        case.measured = {'mean_speed_m_s': got['mean_speed_m_s']}
    base = build_model({})
    free = [F.parse_free('width_m.tail', base)]
    result = F.fit(cases, free, max_evaluations=30)
    fitted = float(result.fitted[0])
    assert free[0].start == 0.005
    assert fitted == pytest.approx(truth, rel=0.05)
    # the ROS parameter file leaves the body to the robot file
    params = yaml.safe_load(F.model_yaml(result, {'C_D': 0.2}))['/**']['ros__parameters']
    assert params == {'C_D': 0.2}
    text = F.robot_yaml(PROTOTYPE, F.body_values(result, {'mass_kg.head': 0.25}))
    path = tmp_path / 'robot.yaml'
    path.write_text(text)
    robot = load_robot(path)
    assert robot.links[-1].width_m == fitted
    assert robot.links[0].mass_kg == 0.25
    assert robot.name == 'prototype_fitted'
    rest = [(link.length_m, link.mass_kg, link.height_m) for link in robot.links[1:]]
    assert rest == [(link.length_m, link.mass_kg, link.height_m) for link in PROTOTYPE.links[1:]]
    assert robot.body_markers == PROTOTYPE.body_markers
    # the fitted robot file simulates as the fitted value does
    a = build_model({}, robot).body.width_m
    b = build_model({'width_m.tail': fitted, 'mass_kg.head': 0.25}).body.width_m
    assert np.array_equal(a, b)
