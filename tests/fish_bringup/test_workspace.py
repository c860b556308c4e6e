"""The suite as ROS packages: package.xml files, a colcon build, the installed workspace.

The build (``colcon_workspace`` in tests/conftest.py) runs colcon from the dev extra
against this venv's pip-installed ROS wheels; nothing here starts a node on DDS (only
``--help``, which exits before rclpy.init; the DDS check is tests/system/test_workspace.py).
"""

import ast
import importlib.metadata
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
ROS = REPO / 'ros'
PACKAGES = [
    'fish_msgs_py',
    'fish_cpg',
    'fish_dynamics_sim',
    'fish_servo_driver',
    'fish_tracker',
    'fish_pilot',
    'fish_learn',
    'fish_bringup',
]
PYPROJECT = (REPO / 'pyproject.toml').read_text()
VERSION = re.search(r"^version = '([^']+)'", PYPROJECT, re.M).group(1)
LICENSE = re.search(r"^license = '([^']+)'", PYPROJECT, re.M).group(1)
#: executable -> its package: the console scripts of the pip install (pyproject.toml's)
EXECUTABLES = {
    ep.name: ep.value.split('.')[0]
    for ep in importlib.metadata.distribution('robofish').entry_points
    if ep.group == 'console_scripts'
}
#: Python modules the code imports that a package.xml does not name (and why)
UNDECLARED = {
    'cv2': 'optional: only for video files and camera devices (README)',
    'cma': 'no rosdep key: pip-only, named in the README and checked by setup.py',
    'distributed': 'optional: --scheduler/--workers of sweep, fit and optimize (the dask '
    'extra); without it they run in-process, and --scheduler says what to install',
    'dask': 'optional, as distributed',
    'foxglove': 'foxglove-sdk has no rosdep key: pip-only, checked by setup.py (README)',
    'gymnasium': 'the learn extra, no rosdep key: pip-only, checked by setup.py',
    'stable_baselines3': 'the learn extra, as gymnasium',
    'torch': 'the learn extra (the CPU build, pinned), as gymnasium',
}

sys.path.insert(0, str(ROS))
import robofish_ament  # noqa: E402


def test_every_ros_package_of_the_suite_has_a_directory_under_ros():
    assert sorted(p.name for p in ROS.iterdir() if (p / 'package.xml').exists()) == sorted(
        PACKAGES
    )
    src = sorted(p.name for p in (REPO / 'src').iterdir() if (p / '__init__.py').exists())
    assert src == sorted(PACKAGES), 'a new package in src/ needs its ros/<package>/ too'


@pytest.mark.parametrize('package', PACKAGES)
def test_every_package_xml_is_a_valid_format_3_ament_python_manifest(package):
    from catkin_pkg.package import parse_package

    warnings = []
    pkg = parse_package(str(ROS / package / 'package.xml'), warnings=warnings)
    pkg.validate(warnings=warnings)
    assert warnings == []
    assert (pkg.name, pkg.package_format) == (package, 3)
    assert pkg.get_build_type() == 'ament_python'
    assert pkg.version == VERSION
    assert [str(lic) for lic in pkg.licenses] == [LICENSE]
    assert pkg.maintainers and pkg.maintainers[0].email and pkg.description


@pytest.mark.parametrize('package', PACKAGES)
def test_the_python_package_of_each_ros_package_is_the_one_in_src(package):
    assert (ROS / package / package).is_symlink()
    assert (ROS / package / package).resolve() == REPO / 'src' / package
    assert (ROS / package / 'resource' / package).read_text() == ''


def _imported_modules(package):
    modules = set()
    for path in (REPO / 'src' / package).rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                modules |= {alias.name.split('.')[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                modules.add(node.module.split('.')[0])
    return {m for m in modules if m not in sys.stdlib_module_names and m != package}


@pytest.mark.parametrize('package', PACKAGES)
def test_each_package_xml_declares_every_module_its_code_imports(package):
    declared = {
        robofish_ament.ROSDEP_MODULES.get(key, key)
        for key in robofish_ament.exec_depends(ROS / package / 'package.xml')
    }
    undeclared = _imported_modules(package) - declared - set(UNDECLARED)
    assert not undeclared, f'{package}/package.xml lacks an exec_depend for {undeclared}'


def test_a_missing_dependency_is_named_with_its_rosdep_key_and_how_to_install_it():
    def without_numpy_and_cma(module):
        return None if module in ('numpy', 'cma') else importlib.util.find_spec(module)

    missing = robofish_ament.missing_dependencies(
        ROS / 'fish_dynamics_sim' / 'package.xml', ['cma'], find_spec=without_numpy_and_cma
    )
    assert missing == [('python3-numpy', 'numpy'), ('cma (pip)', 'cma')]
    text = robofish_ament.missing_message('fish_dynamics_sim', missing, '/venv/bin/python')
    assert 'fish_dynamics_sim: /venv/bin/python cannot import' in text
    assert 'python3-numpy (Python module numpy)' in text and 'rosdep install' in text
    assert 'pip install cma' in text
    assert robofish_ament.missing_message('fish_cpg', []) is None


def test_a_missing_sibling_package_is_named_too():
    def without_fish_msgs_py(module):
        return None if module == 'fish_msgs_py' else importlib.util.find_spec(module)

    missing = robofish_ament.missing_dependencies(
        ROS / 'fish_cpg' / 'package.xml', find_spec=without_fish_msgs_py
    )
    assert missing == [('fish_msgs_py', 'fish_msgs_py')]


def test_a_sibling_seen_only_as_a_directory_on_sys_path_is_missing(tmp_path, monkeypatch):
    # as setup.py sees ros/fish_pilot/ when fish_pilot has a COLCON_IGNORE: a directory
    # without __init__.py on sys.path (a namespace package), not the package
    ros_like, built = tmp_path / 'ros', tmp_path / 'install'
    (ros_like / 'fish_ghost_sibling' / 'resource').mkdir(parents=True)
    (ros_like / 'fish_ghost_sibling' / 'COLCON_IGNORE').touch()
    (ros_like / 'fish_ghost_sibling' / 'package.xml').touch()
    (built / 'fish_ghost_built').mkdir(parents=True)
    (built / 'fish_ghost_built' / '__init__.py').touch()
    (ros_like / 'fish_ghost_built').mkdir()  # its ros/ directory too, before the real one
    (ros_like / 'fish_ghost_built' / 'package.xml').touch()
    (tmp_path / 'lib' / 'fish_ghost_namespace' / 'part').mkdir(parents=True)  # as rosbags
    manifest = tmp_path / 'package.xml'
    manifest.write_text(
        (ROS / 'fish_bringup' / 'package.xml')
        .read_text()
        .replace(
            '<exec_depend>fish_pilot</exec_depend>',
            '<exec_depend>fish_pilot</exec_depend>\n  <exec_depend>fish_ghost_sibling'
            '</exec_depend>\n  <exec_depend>fish_ghost_built</exec_depend>\n'
            '  <exec_depend>fish_ghost_namespace</exec_depend>',
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path / 'lib'))
    monkeypatch.syspath_prepend(str(built))
    monkeypatch.syspath_prepend(str(ros_like))
    importlib.invalidate_caches()
    assert importlib.util.find_spec('fish_ghost_sibling') is not None  # what fooled it
    missing = robofish_ament.missing_dependencies(manifest)  # the real find_spec
    assert ('fish_ghost_sibling', 'fish_ghost_sibling') in missing
    assert all(
        module not in ('fish_ghost_built', 'fish_ghost_namespace') for _, module in missing
    ), missing


def test_the_foxglove_sdk_is_named_by_its_distribution_on_pypi():
    def without_foxglove(module):
        return None if module == 'foxglove' else importlib.util.find_spec(module)

    missing = robofish_ament.missing_dependencies(
        ROS / 'fish_bringup' / 'package.xml',
        {'foxglove': 'foxglove-sdk'},
        find_spec=without_foxglove,
    )
    assert missing == [('foxglove-sdk (pip)', 'foxglove')]
    text = robofish_ament.missing_message('fish_bringup', missing, '/venv/bin/python')
    assert 'pip install foxglove-sdk (no rosdep key)' in text
    setup_py = (ROS / 'fish_bringup' / 'setup.py').read_text()
    assert "pip_only={'foxglove': 'foxglove-sdk'}" in setup_py


# --- the colcon build ------------------------------------------------------------------


def test_colcon_builds_every_package_without_warnings(colcon_workspace):
    out = colcon_workspace.output
    for package in PACKAGES:
        assert f'Finished <<< {package}' in out
    # no missing dependency (robofish_ament), no implicit marker or manifest (colcon-ros)
    assert 'WARNING' not in out, out


def test_a_workspace_build_with_a_missing_dependency_says_which(tmp_path):
    # fish_cpg as a lab would have it, with one more dependency that nothing provides
    src = tmp_path / 'src'
    (src / 'fish_cpg').mkdir(parents=True)
    (src / 'robofish_ament.py').write_bytes((ROS / 'robofish_ament.py').read_bytes())
    for name in ('setup.py', 'setup.cfg'):
        (src / 'fish_cpg' / name).write_bytes((ROS / 'fish_cpg' / name).read_bytes())
    os.symlink(ROS / 'fish_cpg' / 'resource', src / 'fish_cpg' / 'resource')
    os.symlink(REPO / 'src' / 'fish_cpg', src / 'fish_cpg' / 'fish_cpg')
    manifest = (ROS / 'fish_cpg' / 'package.xml').read_text()
    (src / 'fish_cpg' / 'package.xml').write_text(
        manifest.replace(
            '<exec_depend>rclpy</exec_depend>',
            '<exec_depend>rclpy</exec_depend>\n  <exec_depend>fish_ghost</exec_depend>',
        )
    )
    env = {
        k: v for k, v in os.environ.items() if k not in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH')
    }
    env['COLCON_HOME'] = str(tmp_path / 'colcon_home')
    out = subprocess.run(
        [
            str(Path(sys.executable).parent / 'colcon'),
            '--log-base',
            'log',
            'build',
            '--base-paths',
            'src',
        ],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout  # colcon itself does not check exec_depends
    assert '--- stderr: fish_cpg' in out.stdout
    assert f'WARNING: fish_cpg: {sys.executable} cannot import its dependencies fish_ghost' in (
        out.stdout
    ), out.stdout


@pytest.mark.parametrize('package', PACKAGES)
def test_the_install_holds_marker_manifest_and_executables(colcon_workspace, package):
    prefix = colcon_workspace.install / package
    assert (prefix / 'share/ament_index/resource_index/packages' / package).is_file()
    assert (prefix / 'share' / package / 'package.xml').read_bytes() == (
        ROS / package / 'package.xml'
    ).read_bytes()
    lib = prefix / 'lib' / package
    wanted = sorted(name for name, pkg in EXECUTABLES.items() if pkg == package)
    installed = sorted(p.name for p in lib.iterdir()) if lib.exists() else []
    assert installed == wanted
    for name in installed:
        assert os.access(lib / name, os.X_OK)


def test_the_config_and_data_files_are_installed_under_share(colcon_workspace):
    for package, subdir in (('fish_bringup', 'config'), ('fish_msgs_py', 'data')):
        source = REPO / 'src' / package / subdir
        share = colcon_workspace.install / package / 'share' / package / subdir
        wanted = sorted(
            str(p.relative_to(source))
            for p in source.rglob('*')
            if p.is_file() and p.suffix in ('.yaml', '.xml', '.json')
        )
        assert wanted, source
        assert sorted(str(p.relative_to(share)) for p in share.rglob('*') if p.is_file()) == (
            wanted
        )
        for name in wanted:
            assert (share / name).read_bytes() == (source / name).read_bytes()


def _run(ws, code):
    out = subprocess.run(
        [sys.executable, '-c', code], env=ws.env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_ament_index_python_finds_every_package_in_the_sourced_workspace(colcon_workspace):
    ws = colcon_workspace
    out = _run(
        ws,
        'from ament_index_python.packages import get_package_prefix, '
        'get_package_share_directory\n'
        f'for p in {PACKAGES!r}:\n'
        '    print(p, get_package_prefix(p), get_package_share_directory(p))',
    )
    for line, package in zip(out.splitlines(), PACKAGES, strict=True):
        prefix = ws.install / package
        assert line.split() == [package, str(prefix), str(prefix / 'share' / package)]


def test_the_workspace_code_reads_its_files_from_share_and_starts_its_own_executables(
    colcon_workspace,
):
    ws = colcon_workspace
    out = _run(
        ws,
        'import fish_cpg, fish_msgs_py.dds as dds, fish_msgs_py.robot as robot\n'
        'from fish_bringup import orchestrator, processes\n'
        'print(fish_cpg.__file__)\nprint(orchestrator.DEFAULT_SYSTEM)\n'
        'print(dds.PROFILE)\nprint(robot.PROTOTYPE_FILE)\n'
        'print(processes.find_executable("fish_cpg.node")[0])\n'
        'print(processes.find_executable("fish_servo_driver.emulator")[0])\n'
        'print(orchestrator.load_system()[1][0].params_file)',
    )
    lines = out.splitlines()
    install = ws.install
    assert Path(lines[0]).is_relative_to(install / 'fish_cpg')
    assert lines[1:] == [
        str(install / 'fish_bringup/share/fish_bringup/config/system.yaml'),
        str(install / 'fish_msgs_py/share/fish_msgs_py/data/fastdds_profile.xml'),
        str(install / 'fish_msgs_py/share/fish_msgs_py/data/robots/prototype.yaml'),
        str(ws.executable('fish_cpg', 'fish-cpg')),
        str(ws.executable('fish_servo_driver', 'fish-servo-emulator')),
        str(install / 'fish_bringup/share/fish_bringup/config/cpg.yaml'),
    ]


def test_every_installed_executable_prints_its_help(colcon_workspace):
    ws = colcon_workspace
    commands = [[str(ws.executable(pkg, name)), '--help'] for name, pkg in EXECUTABLES.items()]
    commands.append(['fish', 'up', '--help'])  # bin/fish: `fish` on PATH once sourced
    procs = [
        subprocess.Popen(
            cmd, env=ws.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for cmd in commands
    ]
    for cmd, proc in zip(commands, procs, strict=True):
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, f'{cmd}: {err}'
        assert 'usage' in out.lower(), f'{cmd}: {out}'


def test_the_workspace_fish_is_the_one_on_path(colcon_workspace):
    ws = colcon_workspace
    out = subprocess.run(
        ['sh', '-c', 'command -v fish'], env=ws.env, capture_output=True, text=True, timeout=30
    )
    assert out.stdout.strip() == str(ws.install / 'fish_bringup' / 'bin' / 'fish')
