"""Path files: the good ones load, every bad one is refused with a message naming why."""

import pytest

from fish_pilot.errors import PilotError
from fish_pilot.pilot import load_path


def write(tmp_path, text, name='lap.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    'text, points, loop',
    [
        ('waypoints: [[1, 1], [2, 1], [2, 1.5]]\n', [(1.0, 1.0), (2.0, 1.0), (2.0, 1.5)], False),
        (
            'waypoints:\n  - [0.7, 0.6]\n  - [2.3, 0.6]\nloop: true\n',
            [(0.7, 0.6), (2.3, 0.6)],
            True,
        ),
        ('waypoints: [[1.5, 1.0]]\nloop: false\n', [(1.5, 1.0)], False),
        ('- [1, 1]\n- [2.5, 1.25]\n', [(1.0, 1.0), (2.5, 1.25)], False),  # a bare list
        ('[[1.0e+0, 0.5]]', [(1.0, 0.5)], False),
    ],
)
def test_a_good_path_file_loads(tmp_path, text, points, loop):
    got, got_loop = load_path(write(tmp_path, text))
    assert got == points
    assert got_loop is loop
    assert all(isinstance(v, float) for p in got for v in p)


@pytest.mark.parametrize(
    'text, words',
    [
        ('waypoints: [[1, 1], [2, 1]\n', 'is not YAML'),
        ('waypoints: [[1, 1]]\n  loop: true\n  - x\n', 'is not YAML'),
        ('', 'expected a mapping with waypoints'),
        ('loop: true\n', 'expected a mapping with waypoints'),
        ('just text\n', 'expected a mapping with waypoints'),
        ('42\n', 'expected a mapping with waypoints'),
        ('waypoints: [[1, 1]]\nspeed: 2\n', 'unknown key(s) speed'),
        ('waypoints: [[1, 1]]\nlop: true\n', 'unknown key(s) lop'),
        ('waypoints: [[1, 1], [2, 1, 0]]\n', 'list of [x, y] pairs'),
        ('waypoints: [[1, 1], [2]]\n', 'list of [x, y] pairs'),
        ('waypoints: [1, 1]\n', 'list of [x, y] pairs'),
        ('waypoints: {x: 1, y: 1}\n', 'list of [x, y] pairs'),
        ('waypoints:\n', 'list of [x, y] pairs'),
        ('waypoints: [[1, 1], [.nan, 1]]\n', 'waypoint 2'),
        ('waypoints: [[1, .inf]]\n', 'waypoint 1'),
        ('waypoints: [[1, -.inf]]\n', 'not a pair of finite numbers'),
        ('waypoints: [[1, one]]\n', 'not a pair of finite numbers'),
        ('waypoints: [[1, true]]\n', 'not a pair of finite numbers'),
        ('waypoints: [[1, 1]]\nloop: 1\n', 'loop must be true or false'),
        ("waypoints: [[1, 1]]\nloop: 'true'\n", 'loop must be true or false'),
        ('waypoints: [[1, 1]]\nloop: maybe\n', 'loop must be true or false'),
    ],
)
def test_a_bad_path_file_is_refused_naming_the_problem(tmp_path, text, words):
    path = write(tmp_path, text)
    with pytest.raises(PilotError) as info:
        load_path(path)
    message = str(info.value)
    assert words in message
    assert str(path) in message  # which file


def test_a_missing_path_file_is_refused_naming_it(tmp_path):
    path = tmp_path / 'nowhere.yaml'
    with pytest.raises(PilotError, match='cannot read the path file') as info:
        load_path(path)
    assert 'nowhere.yaml' in str(info.value)
    assert 'No such file' in str(info.value)


def test_a_directory_is_not_a_path_file(tmp_path):
    with pytest.raises(PilotError, match='cannot read the path file'):
        load_path(tmp_path)
