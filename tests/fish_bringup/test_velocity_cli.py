"""`fish velocity-map`: the map file (loadable, naming its command), its plot, bad grids."""

import pytest

from fish_bringup import cli
from fish_pilot.velocity import VelocityMap


def test_fish_velocity_map_writes_a_map_the_pilot_loads_and_its_plot(tmp_path, capsys):
    out = tmp_path / 'map.yaml'
    argv = ['velocity-map', '--frequency', '0.8:1.6:2', '--B=-2:2:3', '--duration', '6']
    assert cli.main([*argv, '-o', str(out)]) == 0
    vmap = VelocityMap.load(out)
    assert vmap.speed.shape == (2, 3)
    assert list(vmap.frequency) == [0.8, 1.6] and list(vmap.B) == [-2.0, 0.0, 2.0]
    # faster at the higher frequency, straight at B = 0 (the model's physics, not the code's)
    assert (vmap.speed[1] > vmap.speed[0]).all()
    assert abs(vmap.yaw_rate[0, 1]) < 1e-3
    assert out.read_text().startswith('# The velocity map of fish-pilot')
    assert 'fish velocity-map' in out.read_text().splitlines()[1]
    assert (tmp_path / 'map.png').stat().st_size > 10000
    assert 'speed' in capsys.readouterr().out


@pytest.mark.parametrize(
    'option, value, words',
    [
        ('--frequency', '2:1:3', 'LO < HI'),
        ('--frequency', '0:1:3', 'above 0 Hz'),
        ('--B', '1:2:1', 'COUNT >= 2'),
        ('--duration', '1', 'at least 4 s'),
    ],
)
def test_a_bad_grid_is_refused_naming_the_option(tmp_path, capsys, option, value, words):
    out = tmp_path / 'map.yaml'
    assert cli.main(['velocity-map', option, value, '-o', str(out)]) == 2
    err = capsys.readouterr().err
    assert words in err and (option in err or option == '--duration')
    assert not out.exists()
