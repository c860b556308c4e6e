"""The pure cores never import rclpy or message packages (design.md, Layout)."""

import ast
import subprocess
import sys
from pathlib import Path

CORES = [
    'fish_msgs_py', 'fish_msgs_py.contract', 'fish_msgs_py.gait',
    'fish_cpg', 'fish_cpg.oscillator', 'fish_cpg.body_wave', 'fish_cpg.motions',
    'fish_cpg.chain', 'fish_cpg.generator', 'fish_cpg.kinematics',
    'fish_dynamics_sim', 'fish_dynamics_sim.model', 'fish_dynamics_sim.dynamics_numpy',
    'fish_dynamics_sim.dynamics_numba', 'fish_dynamics_sim.simulator',
    'fish_dynamics_sim.targets', 'fish_msgs_py.metrics', 'fish_dynamics_sim.offline',
    'fish_servo_driver', 'fish_servo_driver.protocols', 'fish_servo_driver.protocols.maestro',
    'fish_servo_driver.protocols.ssc32', 'fish_servo_driver.calibration',
    'fish_servo_driver.controller', 'fish_servo_driver.transport', 'fish_servo_driver.emulator',
    'fish_tracker', 'fish_tracker.image', 'fish_tracker.homography', 'fish_tracker.detect',
    'fish_tracker.body',
    'fish_tracker.tracker', 'fish_tracker.trajectory', 'fish_tracker.offline',
    'fish_tracker.midline', 'fish_bringup.kinematics_cli', 'fish_bringup.midline_cli',
    'fish_dynamics_sim.kinematics',
    'fish_dynamics_sim.camera', 'fish_msgs_py.dds', 'fish_msgs_py.bags', 'fish_msgs_py.robot',
    'fish_msgs_py.split_bag', 'fish_msgs_py.units', 'fish_msgs_py.diagnostics',
    'fish_msgs_py.progress', 'fish_msgs_py.tables', 'fish_cpg.errors', 'fish_dynamics_sim.errors',
    'fish_bringup.cli',
    'fish_bringup.foxglove_bridge', 'fish_bringup.foxglove_bridge.schema',
    'fish_bringup.foxglove_bridge.policy', 'fish_bringup.foxglove_bridge.buffer',
    'fish_bringup.foxglove_bridge.gate', 'fish_bringup.foxglove_bridge.compat',
    'fish_bringup.foxglove_bridge.parameters',
]
BLOCKER = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        root = name.split('.')[0]
        if root == 'rclpy' or root.endswith('_msgs') or root in ('builtin_interfaces',
                                                               'rcl_interfaces', 'std_srvs'):
            raise ImportError(f'{name} imported by a pure core')
sys.meta_path.insert(0, Block())
"""


def test_every_core_module_imports_without_ros():
    code = BLOCKER + ''.join(f'import {m}\n' for m in CORES) + 'print("ok")'
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == 'ok'


def test_the_tracker_does_not_depend_on_the_sim():
    code = ('import sys\nimport fish_tracker.tracker, fish_tracker.trajectory, '
            'fish_tracker.offline, fish_tracker.node\n'
            'print(sorted(m for m in sys.modules if m.startswith("fish_dynamics_sim")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == '[]'


def test_the_blocker_does_block_a_node():
    code = BLOCKER + 'import fish_cpg.node\n'
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode != 0 and 'imported by a pure core' in out.stderr


SRC = Path(__file__).resolve().parents[1] / 'src'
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
            if module.startswith(BAG_MODULES) or (module.startswith('rosbags')
                                                  and name in BAG_NAMES):
                offenders.append(f'{where}: opens a bag ({module} {name or ""})')
            if name in ('DiagnosticArray', 'DiagnosticStatus', 'KeyValue'):
                offenders.append(f'{where}: builds /diagnostics ({module}.{name})')
        offenders += [f'{where}: builds /diagnostics (DiagnosticArray)'
                      for node in ast.walk(tree)
                      if isinstance(node, ast.Name) and node.id == 'DiagnosticArray']
    assert offenders == [], 'use fish_msgs_py.bags / .split_bag / .diagnostics:\n' + '\n'.join(
        offenders)


def test_the_check_above_sees_a_bag_opened_and_a_diagnostic_array_built():
    tree = ast.parse('from rosbags.highlevel import AnyReader\n'
                     'from diagnostic_msgs.msg import DiagnosticArray\n')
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
                if (cls.__module__ == module.__name__ and issubclass(cls, BaseException)
                        and not name.startswith('_') and not issubclass(cls, base)):
                    strays.append(f'{module.__name__}.{name}')
    assert read > 60  # the walk did reach the modules
    assert not strays, f'exceptions outside their package base: {strays}'
