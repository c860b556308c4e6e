"""Session-wide test setup: a private ROS domain so parallel runs never cross-talk.

The environment is set before anything imports rclpy, and every subprocess a test starts
inherits it.
"""

import os
import random
import subprocess
import sys
from pathlib import Path

import pytest

if 'FISH_TEST_DOMAIN_ID' in os.environ:
    os.environ['ROS_DOMAIN_ID'] = os.environ['FISH_TEST_DOMAIN_ID']
elif 'PYTEST_XDIST_WORKER' in os.environ:  # pytest -n: one domain per worker, never shared
    base = random.Random(os.environ.get('PYTEST_XDIST_TESTRUNUID', '')).randint(11, 79)
    os.environ['ROS_DOMAIN_ID'] = str(base + int(os.environ['PYTEST_XDIST_WORKER'][2:]) % 20)
else:
    os.environ['ROS_DOMAIN_ID'] = str(random.Random(os.getpid()).randint(11, 99))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('MPLBACKEND', 'Agg')

from fish_msgs_py.dds import use_suite_profile  # noqa: E402

use_suite_profile(large_data=True)  # the probes publish and subscribe camera frames too


# --- a colcon workspace of ros/* (tests/fish_bringup/test_workspace.py, tests/system) -------
REPO = Path(__file__).resolve().parents[1]
#: Variables of a sourced ROS or colcon workspace: unset for the build, so that only the
#: workspace under test (and the pip-installed ROS wheels of this venv) are seen.
_WORKSPACE_VARIABLES = (
    'AMENT_PREFIX_PATH',
    'COLCON_PREFIX_PATH',
    'CMAKE_PREFIX_PATH',
    'COLCON_CURRENT_PREFIX',
)


class ColconWorkspace:
    """``ros/*`` built by colcon in a temporary workspace.

    Attributes:
        root: the workspace; ``install`` its install space (one prefix per package).
        output: colcon's combined output.
        env: the environment with ``install/setup.sh`` sourced.
    """

    def __init__(self, root):
        self.root = Path(root)
        self.install = self.root / 'install'
        colcon = Path(sys.executable).parent / 'colcon'
        if not colcon.exists():
            raise RuntimeError(
                f'{colcon} is missing: colcon comes with the dev extra '
                "(pip install -e '.[ros,plot,dev]')"
            )
        base = {k: v for k, v in os.environ.items() if k not in _WORKSPACE_VARIABLES}
        base['COLCON_HOME'] = str(self.root / 'colcon_home')  # no user defaults or mixins
        build = subprocess.run(
            [
                str(colcon),
                '--log-base',
                'log',
                'build',
                '--base-paths',
                str(REPO / 'ros'),
                '--build-base',
                'build',
                '--install-base',
                'install',
                '--event-handlers',
                'console_direct-',
            ],
            cwd=self.root,
            env=base,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            timeout=600,
        )
        self.returncode, self.output = build.returncode, build.stdout
        self.env = None
        if build.returncode == 0:
            sourced = subprocess.run(
                ['sh', '-c', '. install/setup.sh && env -0'],
                cwd=self.root,
                env=base,
                capture_output=True,
                timeout=60,
                check=True,
            )
            self.env = dict(
                item.split('=', 1) for item in sourced.stdout.decode().split('\0') if '=' in item
            )

    def executable(self, package, name):
        return self.install / package / 'lib' / package / name


@pytest.fixture(scope='session')
def colcon_workspace(tmp_path_factory):
    """The suite's ROS packages built with colcon once per session (see ColconWorkspace)."""
    ws = ColconWorkspace(tmp_path_factory.mktemp('colcon_ws'))
    assert ws.returncode == 0, f'colcon build failed:\n{ws.output[-6000:]}'
    return ws
