"""The layering: import-linter's contracts ([tool.importlinter] in pyproject.toml: the pure
cores import no ROS package, fish_dynamics_sim's layers, the tracker without the simulator),
and what they cannot say (who opens a bag, each package's one exception base)."""

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: import-linter's own dependency
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = str(Path(sys.executable).with_name('lint-imports'))


def _lint_imports(src, cwd):
    """lint-imports run with the project's contracts on the packages under ``src``."""
    env = {**os.environ, 'PYTHONPATH': str(src)}
    return subprocess.run(
        [LINT_IMPORTS, '--no-cache', '--config', str(ROOT / 'pyproject.toml')],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
        env=env,
    )


def _contracts():
    return tomllib.loads((ROOT / 'pyproject.toml').read_text())['tool']['importlinter'][
        'contracts'
    ]


def test_the_import_contracts_hold(tmp_path):
    out = _lint_imports(ROOT / 'src', tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    kept = [line for line in out.stdout.splitlines() if line.endswith('KEPT') or ' KEPT (' in line]
    assert len(kept) == len(_contracts()) >= 4, out.stdout
    assert f'Contracts: {len(_contracts())} kept, 0 broken.' in out.stdout


@pytest.mark.parametrize(
    ('module', 'line', 'broken'),
    [
        # a pure core of fish_pilot (which the hand-written list of cores left out)
        (
            'fish_pilot/geometry.py',
            'import rclpy.node\n',
            'fish_pilot.geometry is not allowed to import rclpy',
        ),
        # one that reaches ROS through another module: the chain is followed
        (
            'fish_msgs_py/units.py',
            'from fish_msgs_py import qos\n',
            'fish_msgs_py.units is not allowed to import rclpy',
        ),
        # the circle the layers forbid (cluster <-> offline), even inside a function
        (
            'fish_dynamics_sim/cluster.py',
            'def _late():\n    from fish_dynamics_sim import offline\n',
            'fish_dynamics_sim.cluster is not allowed to import fish_dynamics_sim.offline',
        ),
        (
            'fish_tracker/tracker.py',
            'import fish_dynamics_sim.simulator\n',
            'fish_tracker is not allowed to import fish_dynamics_sim',
        ),
        (
            'fish_bringup/offline_args.py',
            'from fish_bringup import offline_cli\n',
            'fish_bringup.offline_args is not allowed to import fish_bringup.offline_cli',
        ),
    ],
)
def test_the_contracts_catch_an_import_that_breaks_the_layering(tmp_path, module, line, broken):
    src = tmp_path / 'src'
    shutil.copytree(ROOT / 'src', src, ignore=shutil.ignore_patterns('__pycache__'))
    path = src / module
    path.write_text(path.read_text(encoding='utf-8') + '\n' + line, encoding='utf-8')
    out = _lint_imports(src, tmp_path)
    assert out.returncode != 0
    assert broken in out.stdout, out.stdout
    assert 'Contracts: ' in out.stdout and ' 1 broken.' in out.stdout


#: The roots of the ROS packages (rclpy and its message packages) besides ``*_msgs``.
ROS_ROOTS = ('rclpy', 'builtin_interfaces', 'rcl_interfaces', 'std_srvs')


def test_every_ros_package_imported_under_src_is_forbidden_to_the_cores():
    roots = set()
    for path in sorted((ROOT / 'src').rglob('*.py')):
        for module, _ in _imports(ast.parse(path.read_text(encoding='utf-8'))):
            root = module.split('.')[0]
            if root.endswith('_msgs') or root in ROS_ROOTS:
                roots.add(root)
    (cores,) = [c for c in _contracts() if c['id'] == 'pure-cores']
    assert 'rclpy' in roots and 'std_msgs' in roots  # the scan did see the nodes' imports
    assert sorted(roots - set(cores['forbidden_modules'])) == []
    assert set(ROS_ROOTS) <= set(cores['forbidden_modules'])


SRC = ROOT / 'src'
#: What opens a bag (to read or to write one) or builds the /diagnostics message: only
#: fish_msgs_py does (bags.py, split_bag.py, diagnostics.py); the others call it.
BAG_MODULES = ('rosbags.rosbag1', 'rosbags.rosbag2', 'rosbags.highlevel', 'mcap')
BAG_NAMES = {'Reader', 'Writer', 'AnyReader'}


def _imports(tree):
    """(module, name) of every import of a module's AST, name None for `import module`."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from ((a.name, None) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield from ((node.module, a.name) for a in node.names)


def test_only_fish_msgs_py_opens_a_bag_or_builds_a_diagnostic_array():
    offenders = []
    for path in sorted(SRC.rglob('*.py')):
        if path.relative_to(SRC).parts[0] == 'fish_msgs_py':
            continue
        tree = ast.parse(path.read_text(encoding='utf-8'))
        where = path.relative_to(SRC)
        for module, name in _imports(tree):
            if module.startswith(BAG_MODULES) or (
                module.startswith('rosbags') and name in BAG_NAMES
            ):
                offenders.append(f'{where}: opens a bag ({module} {name or ""})')
            if name in ('DiagnosticArray', 'DiagnosticStatus', 'KeyValue'):
                offenders.append(f'{where}: builds /diagnostics ({module}.{name})')
        offenders += [
            f'{where}: builds /diagnostics (DiagnosticArray)'
            for node in ast.walk(tree)
            if isinstance(node, ast.Name) and node.id == 'DiagnosticArray'
        ]
    assert offenders == [], 'use fish_msgs_py.bags / .split_bag / .diagnostics:\n' + '\n'.join(
        offenders
    )


def test_the_check_above_sees_a_bag_opened_and_a_diagnostic_array_built():
    tree = ast.parse(
        'from rosbags.highlevel import AnyReader\n'
        'from diagnostic_msgs.msg import DiagnosticArray\n'
    )
    found = list(_imports(tree))
    assert ('rosbags.highlevel', 'AnyReader') in found
    assert ('diagnostic_msgs.msg', 'DiagnosticArray') in found


#: Each package's one exception base: every exception class it defines derives from it.
ERROR_BASES = {
    'fish_bringup': 'fish_bringup.errors.BringupError',
    'fish_cpg': 'fish_cpg.errors.CpgError',
    'fish_dynamics_sim': 'fish_dynamics_sim.errors.SimError',
    'fish_msgs_py': 'fish_msgs_py.errors.FishMsgsError',
    'fish_pilot': 'fish_pilot.errors.PilotError',
    'fish_servo_driver': 'fish_servo_driver.errors.ServoError',
    'fish_tracker': 'fish_tracker.errors.TrackerError',
}


def test_every_exception_a_package_defines_derives_from_its_one_base():
    import importlib
    import inspect
    import pkgutil

    strays, read = [], 0
    for package, base_path in ERROR_BASES.items():
        module_name, base_name = base_path.rsplit('.', 1)
        base = getattr(importlib.import_module(module_name), base_name)
        root = importlib.import_module(package)
        for info in pkgutil.walk_packages(root.__path__, package + '.'):
            try:
                module = importlib.import_module(info.name)
            except ImportError:  # an optional extra (foxglove, dask) that is not installed
                continue
            read += 1
            for name, cls in inspect.getmembers(module, inspect.isclass):
                if (
                    cls.__module__ == module.__name__
                    and issubclass(cls, BaseException)
                    and not name.startswith('_')
                    and not issubclass(cls, base)
                ):
                    strays.append(f'{module.__name__}.{name}')
    assert read > 60  # the walk did reach the modules
    assert not strays, f'exceptions outside their package base: {strays}'
