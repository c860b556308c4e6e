"""The pure cores never import rclpy or message packages (design.md, Layout)."""

import subprocess
import sys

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
    'fish_msgs_py.split_bag', 'fish_msgs_py.units', 'fish_msgs_py.diagnostics', 'fish_bringup.cli',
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
