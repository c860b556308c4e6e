"""fish-cpg from a colcon workspace (``ros2 run fish_cpg fish-cpg``) on real DDS.

The workspace is built once per session by the ``colcon_workspace`` fixture
(tests/conftest.py); tests/fish_bringup/test_workspace.py checks its build and install, and
that the workspace's executables run the workspace's code.
"""

import re
import subprocess
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy', reason='system tests need the [ros] extra')

from sensor_msgs.msg import JointState  # noqa: E402

from fish_bringup.processes import stop_node  # noqa: E402
from fish_msgs_py import contract, qos  # noqa: E402

pytestmark = pytest.mark.system


def test_fish_cpg_from_the_workspace_publishes_joint_targets(colcon_workspace, probe, tmp_path):
    ws = colcon_workspace
    exe = ws.executable('fish_cpg', 'fish-cpg')
    log_path = tmp_path / 'fish-cpg.log'
    # the sourced workspace's environment carries the probe's private domain
    # (tests/conftest.py sets it before the fixture captures the environment)
    env = dict(ws.env)
    targets = probe.subscribe(JointState, f'{contract.NAMESPACE}/joint_targets', qos.TARGETS)
    params = ws.install / 'fish_bringup/share/fish_bringup/config/cpg.yaml'
    with open(log_path, 'wb') as log:
        proc = subprocess.Popen(
            [str(exe), '--ros-args', '--params-file', str(params)],
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        try:
            probe.spin_until(
                lambda: len(targets) >= 20, 30.0, 'joint_targets from the workspace fish-cpg'
            )
        finally:
            code = stop_node(proc)
    assert code == 0, f'fish-cpg exited with {code}:\n{log_path.read_text()}'
    for msg in targets[-10:]:
        assert list(msg.name) == list(contract.JOINT_NAMES)
        assert len(msg.position) == len(contract.JOINT_NAMES)


def test_fish_up_from_the_workspace_starts_the_workspace_cpg(colcon_workspace, tmp_path):
    ws = colcon_workspace
    log_path = tmp_path / 'fish-up.log'
    with open(log_path, 'wb') as log:
        # `fish` of the workspace's bin/ (on PATH once install/setup.sh is sourced)
        proc = subprocess.Popen(
            ['fish', 'up', '--nodes', 'cpg', '--ready-timeout', '60'],
            env=dict(ws.env),
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        try:
            deadline = time.monotonic() + 90  # only keeps a broken run from hanging
            ready = None
            while ready is None and proc.poll() is None and time.monotonic() < deadline:
                ready = re.search(
                    r'\[fish up\] ready in .*cpg \(pid (\d+)\)',
                    log_path.read_text(errors='replace'),
                )
                time.sleep(0.1)
            text = log_path.read_text(errors='replace')
            assert ready, f'fish up never got ready:\n{text}'
            cmdline = Path(f'/proc/{ready.group(1)}/cmdline').read_bytes().split(b'\0')
            assert str(ws.executable('fish_cpg', 'fish-cpg')).encode() in cmdline, cmdline
        finally:
            code = stop_node(proc, timeout=15.0)
    text = log_path.read_text(errors='replace')
    assert code == 0, text
    assert 'cpg exit 0' in text, text
