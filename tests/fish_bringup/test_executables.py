"""Where `fish up` finds the node executables and its files: a colcon workspace or pip.

No process is started here: the lookups are pure functions of the environment, tried on
fake workspaces (an ament index in a temporary directory).
"""

import os
import sys
from pathlib import Path

import pytest

from fish_bringup import orchestrator, processes
from fish_bringup.cli import main as fish_main
from fish_msgs_py import resources

SRC = Path(__file__).resolve().parents[2] / 'src'


def fake_prefix(root, package, executables=()):
    """An ament prefix registering ``package``, with executables in lib/<package>/."""
    marker = root / resources.PACKAGE_MARKERS / package
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text('')
    for name in executables:
        exe = root / 'lib' / package / name
        exe.parent.mkdir(parents=True, exist_ok=True)
        exe.write_text('#!/bin/sh\n')
        exe.chmod(0o755)
    return root


def test_a_pip_install_runs_its_nodes_as_python_modules():
    assert processes.find_executable('fish_cpg.node', env={}) == [
        sys.executable,
        '-u',
        '-m',
        'fish_cpg.node',
    ]


def test_a_pip_install_prefers_its_own_nodes_to_those_of_a_sourced_workspace(tmp_path):
    ws = fake_prefix(tmp_path, 'fish_cpg', ['fish-cpg'])
    env = {resources.AMENT_PREFIX_PATH: str(ws)}
    assert processes.find_executable('fish_cpg.node', env=env)[1:] == ['-u', '-m', 'fish_cpg.node']


def test_a_node_missing_from_the_python_environment_is_found_in_the_workspace(
    tmp_path, monkeypatch
):
    monkeypatch.setitem(processes.EXECUTABLES, 'fish_ghost.node', ('fish_ghost', 'fish-ghost'))
    ws = fake_prefix(tmp_path, 'fish_ghost', ['fish-ghost'])
    env = {resources.AMENT_PREFIX_PATH: os.pathsep.join(['/nowhere', str(ws)])}
    assert processes.find_executable('fish_ghost.node', env=env) == [
        str(ws / 'lib' / 'fish_ghost' / 'fish-ghost')
    ]


def test_a_workspace_fish_bringup_runs_the_workspace_executables_first(tmp_path, monkeypatch):
    ws = fake_prefix(tmp_path, 'fish_cpg', ['fish-cpg'])
    fake_prefix(tmp_path, 'fish_bringup')
    env = {resources.AMENT_PREFIX_PATH: str(ws)}
    # as if this fish_bringup were installed under the workspace prefix
    monkeypatch.setattr(processes, '__file__', str(tmp_path / 'lib' / 'fish_bringup' / 'x.py'))
    assert processes.find_executable('fish_cpg.node', env=env) == [
        str(ws / 'lib' / 'fish_cpg' / 'fish-cpg')
    ]


def test_an_executable_found_nowhere_names_both_places_it_looked(tmp_path, monkeypatch):
    monkeypatch.setitem(processes.EXECUTABLES, 'fish_ghost.node', ('fish_ghost', 'fish-ghost'))
    env = {resources.AMENT_PREFIX_PATH: str(tmp_path)}
    with pytest.raises(processes.ExecutableNotFoundError) as err:
        processes.find_executable('fish_ghost.node', env=env, python='/venv/bin/python')
    text = str(err.value)
    assert 'cannot find fish-ghost (ROS package fish_ghost, Python module fish_ghost.node)' in (
        text
    )
    assert (
        f'no lib/fish_ghost/fish-ghost under any prefix that registers fish_ghost '
        f'(AMENT_PREFIX_PATH={tmp_path})' in text
    )
    assert 'in the Python environment: /venv/bin/python cannot import fish_ghost.node' in text
    with pytest.raises(processes.ExecutableNotFoundError, match='AMENT_PREFIX_PATH is not set'):
        processes.find_executable('fish_ghost.node', env={})


def test_fish_up_that_finds_no_node_executable_says_where_it_looked_and_starts_nothing(
    monkeypatch, capsys
):
    monkeypatch.setitem(processes.EXECUTABLES, 'fish_ghost.node', ('fish_ghost', 'fish-ghost'))
    monkeypatch.setitem(orchestrator.NODE_MODULES, 'cpg', 'fish_ghost.node')
    monkeypatch.delenv(resources.AMENT_PREFIX_PATH, raising=False)
    monkeypatch.setattr(orchestrator, 'Orchestrator', None)  # would fail if reached
    assert fish_main(['up', '--duration', '1']) == 2
    err = capsys.readouterr().err
    assert err.startswith('fish up: cannot find fish-ghost')
    assert 'ROS workspace' in err and 'Python environment' in err


def test_a_pip_install_reads_its_files_from_the_package(tmp_path):
    fake_prefix(tmp_path, 'fish_bringup')  # a sourced workspace that is not this install
    env = {resources.AMENT_PREFIX_PATH: str(tmp_path)}
    module = SRC / 'fish_bringup' / 'orchestrator.py'
    assert resources.data_dir('fish_bringup', module, 'config', env=env) == (
        SRC / 'fish_bringup' / 'config'
    )
    assert orchestrator.CONFIG_DIR == SRC / 'fish_bringup' / 'config'


def test_a_workspace_install_reads_its_files_from_share(tmp_path):
    prefix = fake_prefix(tmp_path / 'install' / 'fish_msgs_py', 'fish_msgs_py')
    module = prefix / 'lib/python3.12/site-packages/fish_msgs_py/dds.py'
    env = {resources.AMENT_PREFIX_PATH: os.pathsep.join(['', '/opt/ros/jazzy', str(prefix)])}
    assert resources.workspace_prefix('fish_msgs_py', module, env) == prefix
    assert resources.data_dir('fish_msgs_py', module, 'data', 'robots', env=env) == (
        prefix / 'share' / 'fish_msgs_py' / 'data' / 'robots'
    )
