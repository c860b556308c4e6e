"""GaitCommand parsing, validation and round trips; random input never escapes."""

import json
import math

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from fish_msgs_py.errors import GaitCommandError
from fish_msgs_py.gait import (
    COMMAND_KEYS,
    DEFAULT_GAIT,
    FIELDS,
    PRESETS,
    Gait,
    GaitCommand,
)


def test_a_bare_preset_name_parses_to_that_preset():
    command = GaitCommand.parse('c_turn')
    assert command.motion == 'c_turn' and command.fields == {}
    assert command.resolve(DEFAULT_GAIT) == PRESETS['c_turn']


@pytest.mark.parametrize(
    'text',
    [
        '{motion: c_turn}',
        'motion: c_turn\n',
        '{"motion": "c_turn"}',
        '  c_turn  ',
    ],
)
def test_yaml_json_and_bare_forms_agree(text):
    assert GaitCommand.parse(text).resolve() == PRESETS['c_turn']


def test_a_preset_fills_what_the_mapping_does_not_give():
    gait = GaitCommand.parse('{motion: cruising_straight, frequency: 1.5}').resolve(
        PRESETS['c_turn']
    )
    assert gait == PRESETS['cruising_straight'].replace(frequency=1.5)


def test_a_mapping_without_preset_changes_only_what_it_names():
    running = PRESETS['cruising_straight']
    gait = GaitCommand.parse('{B: 3, R: 0.7}').resolve(running)
    assert gait == running.replace(B=3.0, R=0.7)


def test_the_design_example_mapping_parses():
    gait = GaitCommand.parse('{B: 3, M: 3, R: 0.5, k: 3.14159, frequency: 1.0}').resolve()
    assert (gait.B, gait.M, gait.R, gait.k, gait.frequency) == (3, 3, 0.5, 3.14159, 1.0)
    assert isinstance(gait.B, float)


@pytest.mark.parametrize(
    'text, field, words',
    [
        ('{B: .nan}', 'B', 'finite'),
        ('{B: .inf}', 'B', 'finite'),
        ('{R: -1}', 'R', '> 0'),
        ('{R: 0}', 'R', '> 0'),
        ('{M: -0.1}', 'M', '>= 0'),
        ('{frequency: 0}', 'frequency', '> 0'),
        ('{frequency: 10.5}', 'frequency', '<= 10'),
        ('{k: -1}', 'k', '>= 0'),
        ('{k_b: 0}', 'k_b', '> 0'),
        ('{k_m: -2}', 'k_m', '> 0'),
        ('{c1: .nan}', 'c1', 'finite'),
        ('{B: "3"}', 'B', 'number'),
        ('{B: true}', 'B', 'number'),
        ('{B: [1, 2]}', 'B', 'number'),
        ('{driven_joints: 1.5}', 'driven_joints', 'whole'),
        ('{motion: flip}', 'motion', 'valid presets: cruising_straight'),
        ('flip', 'motion', 'valid presets'),
        ('{motion: null}', 'motion', 'unknown motion preset'),
        ('{X: 1}', 'X', 'valid keys: motion, B, M'),
        ('{B: 1, frequncy: 2}', 'frequncy', 'valid keys'),
    ],
)
def test_bad_commands_are_refused_with_a_reason_that_names_the_field(text, field, words):
    with pytest.raises(GaitCommandError, match=repr(field) if field != 'motion' else None) as e:
        GaitCommand.parse(text)
    assert e.value.field == field
    assert words in str(e.value)


@pytest.mark.parametrize(
    'text, words',
    [
        ('not yaml: [', 'not valid YAML at line 1'),
        ('', 'empty'),
        ('[1, 2, 3]', 'received list'),
        ('42', 'received int'),
        ('{}', 'names no field'),
        ('a: 1\x00', 'NUL'),
        ('x' * 20000, 'limit is 16384'),
    ],
)
def test_unreadable_commands_are_refused_with_what_to_do(text, words):
    with pytest.raises(GaitCommandError, match='gait command') as e:
        GaitCommand.parse(text)
    assert words in str(e.value)


def test_a_command_round_trips_through_yaml():
    command = GaitCommand.parse('{motion: s_turn, B: -2.5, driven_joints: 3}')
    assert GaitCommand.parse(command.to_yaml()) == command


@pytest.mark.parametrize('name', sorted(PRESETS))
def test_a_gait_round_trips_through_its_yaml(name):
    gait = PRESETS[name]
    data = yaml.safe_load(gait.to_yaml(motion_class='x'))
    assert data.pop('motion_class') == 'x'
    assert Gait.from_dict(data) == gait
    assert GaitCommand.parse(json.dumps(data)).resolve() == gait


def test_every_field_has_a_description_and_a_limit_in_one_table():
    assert set(FIELDS) == {f.name for f in Gait.__dataclass_fields__.values()}
    assert COMMAND_KEYS[0] == 'motion'
    for spec in FIELDS.values():
        assert spec.description and spec.maximum > spec.minimum


def test_a_gait_validates_on_construction():
    with pytest.raises(GaitCommandError, match="'R'"):
        Gait(R=-1)
    with pytest.raises(GaitCommandError, match='unknown gait field'):
        Gait.from_dict({'Q': 1})


_keys = st.sampled_from(list(COMMAND_KEYS) + ['x', 'B ', 'motion2', '', '1'])
_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True),
    st.text(max_size=20),
    st.sampled_from(list(PRESETS) + ['flip']),
)
_values = st.recursive(
    _scalars,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=6,
)
_structured = st.dictionaries(_keys, _values, max_size=6).map(
    lambda d: yaml.safe_dump(d, default_flow_style=True) if d else '{}'
)
_texts = st.one_of(
    st.text(max_size=300),
    st.binary(max_size=300).map(lambda b: b.decode('latin-1')),
    _structured,
    st.lists(st.sampled_from(list('{}[]:,-?&*!|>\'"%@` \n\t#abcBMRk019.')), max_size=80).map(
        ''.join
    ),
)


@pytest.mark.fuzz
@given(_texts)
def test_random_text_gives_a_command_or_the_package_error_and_nothing_else(text):
    try:
        command = GaitCommand.parse(text)
    except GaitCommandError as exc:
        assert str(exc)
        return
    gait = command.resolve(DEFAULT_GAIT)  # whatever parsed must resolve to a valid gait
    assert all(math.isfinite(v) for v in gait.as_dict().values())


def test_a_gait_file_is_a_plain_mapping_or_a_ros_parameter_file(tmp_path):
    from fish_msgs_py.gait import read_gait_text

    plain = tmp_path / 'g.yaml'
    plain.write_text('motion: c_turn\nfrequency: 1.5\n')
    assert GaitCommand.parse(read_gait_text(str(plain))).resolve() == PRESETS['c_turn'].replace(
        frequency=1.5
    )
    ros = tmp_path / 'best_gait.yaml'
    ros.write_text('/**:\n  ros__parameters:\n    M: 4.5\n    k: 1.6\n    control_rate: 50.0\n')
    got = GaitCommand.parse(read_gait_text(str(ros))).resolve()
    assert (got.M, got.k) == (4.5, 1.6)  # control_rate is the cpg's, not the gait's
    assert read_gait_text('c_turn') == 'c_turn'  # not a file: the text itself
    bad = tmp_path / 'bad.yaml'
    bad.write_text('- 1\n')
    with pytest.raises(GaitCommandError, match='a mapping of gait keys'):
        read_gait_text(str(bad))
    bad.write_text('{a: [\n')
    with pytest.raises(GaitCommandError, match='not valid YAML'):
        read_gait_text(str(bad))
