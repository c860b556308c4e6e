"""The one reader and writer of ROS parameter files (fish_msgs_py.parameter_file)."""

import pytest

from fish_msgs_py.errors import FishMsgsError, ParameterFileError
from fish_msgs_py.parameter_file import (
    is_parameter_file,
    parameter_file_text,
    read_parameter_file,
    write_parameter_file,
)


def test_the_writer_writes_one_section_for_every_node_after_its_comment(tmp_path):
    path = write_parameter_file(
        tmp_path / 'best_gait.yaml',
        {'M': 4.5, 'k': 1.6},
        comment='fish optimize: speed\nfish gait --file best_gait.yaml',
    )
    assert path.read_text() == (
        '# fish optimize: speed\n# fish gait --file best_gait.yaml\n'
        '/**:\n  ros__parameters:\n    M: 4.5\n    k: 1.6\n'
    )
    assert parameter_file_text({'walls': True}, node='/fish/sim') == (
        '/fish/sim:\n  ros__parameters:\n    walls: true\n'
    )


def test_the_reader_gives_every_section_in_file_order(tmp_path):
    path = tmp_path / 'params.yaml'
    path.write_text(
        '# a comment\n/fish/servo_driver:\n  ros__parameters:\n    protocol: ssc32\n'
        '/**:\n  ros__parameters: {C_D: 0.31, walls: false}\n'
    )
    sections = read_parameter_file(path)
    assert sections == {
        '/fish/servo_driver': {'protocol': 'ssc32'},
        '/**': {'C_D': 0.31, 'walls': False},
    }
    assert list(sections) == ['/fish/servo_driver', '/**']


def test_what_the_writer_wrote_the_reader_reads(tmp_path):
    path = write_parameter_file(tmp_path / 'model.yaml', {'C_D': 0.25, 'K_p': 80.0}, comment='x')
    assert read_parameter_file(path) == {'/**': {'C_D': 0.25, 'K_p': 80.0}}


@pytest.mark.parametrize(
    'text, message',
    [
        ('{a: [\n', 'is not valid YAML'),
        ('', 'maps a node name to ros__parameters .*; this one holds nothing'),
        ('- 1\n', 'maps a node name to ros__parameters .*; this one holds a list'),
        ('/**: {other: 1}\n', "'/\\*\\*' has no ros__parameters mapping"),
        ('/**: {ros__parameters: [1, 2]}\n', "'/\\*\\*' has no ros__parameters mapping"),
        ('/**: {ros__parameters: {M: 4}}\n/a: 3\n', "'/a' has no ros__parameters mapping"),
    ],
)
def test_a_bad_parameter_file_is_refused_naming_the_file_and_what_is_wrong(
    tmp_path, text, message
):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ParameterFileError, match=message) as caught:
        read_parameter_file(path)
    assert str(caught.value).startswith(str(path))
    assert isinstance(caught.value, FishMsgsError)  # the package's one base


def test_a_missing_file_is_named_with_why(tmp_path):
    with pytest.raises(ParameterFileError, match=r'missing\.yaml: cannot read it \(No such'):
        read_parameter_file(tmp_path / 'missing.yaml')


@pytest.mark.parametrize(
    'data, expected',
    [
        ({'/**': {'ros__parameters': {'M': 4.5}}}, True),
        ({'/a': {'ros__parameters': {}}, '/b': {'ros__parameters': {'x': 1}}}, True),
        ({'motion': 'c_turn', 'frequency': 1.5}, False),  # a plain gait mapping
        ({'/**': {'ros__parameters': None}}, False),
        ({}, False),
        (None, False),
        ([1], False),
    ],
)
def test_a_parameter_file_is_told_from_another_yaml_document(data, expected):
    assert is_parameter_file(data) is expected


def test_the_gait_and_model_readers_report_the_reader_s_errors(tmp_path):
    from fish_dynamics_sim import fit as F
    from fish_msgs_py.errors import GaitCommandError
    from fish_msgs_py.gait import read_gait_text

    path = tmp_path / 'g.yaml'
    path.write_text('{a: [\n')
    with pytest.raises(GaitCommandError, match=f'^gait file {path} is not valid YAML'):
        read_gait_text(str(path))
    with pytest.raises(F.FitError, match=f'^{path} is not valid YAML'):
        F.read_model_file(path)
