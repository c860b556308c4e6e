"""The `fish` command line: help, plots, and clear refusals (no ROS graph needed)."""

import subprocess
import sys

import pytest

from fish_bringup.cli import main


def fish(*args):
    return subprocess.run(
        [sys.executable, '-m', 'fish_bringup.cli', *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_help_lists_the_commands_and_the_gait_keys():
    out = fish('--help')
    assert out.returncode == 0
    for word in ('gait', 'plot', 'demo'):
        assert word in out.stdout
    out = fish('gait', '--help')
    assert 'driven_joints' in out.stdout and 'exit status' in out.stdout


def test_plot_curve_writes_a_png(tmp_path):
    pytest.importorskip('matplotlib', reason='plots need the [plot] extra')
    target = tmp_path / 'c.png'
    assert main(['plot', 'curve', '{motion: c_turn, M: 4}', '--output', str(target)]) == 0
    data = target.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 20000


def test_plot_curve_refuses_a_bad_gait_with_the_reason():
    out = fish('plot', 'curve', '{k_b: -1}')
    assert out.returncode != 0
    assert "bad gait: field 'k_b' must be > 0" in out.stderr
