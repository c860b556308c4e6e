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

_worker = int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0')[2:])
if 'FISH_TEST_DOMAIN_ID' in os.environ:  # a worker of pytest -n takes the next ones
    os.environ['ROS_DOMAIN_ID'] = str(int(os.environ['FISH_TEST_DOMAIN_ID']) + _worker)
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

# Hypothesis: `make test` (and CI) runs the `ci` profile; `make long` runs the tests marked
# `fuzz` with the `long` one, twenty times the examples (HYPOTHESIS_PROFILE=long). The tests
# give no max_examples of their own, so the profile decides.
try:
    from hypothesis import HealthCheck, settings

    settings.register_profile(
        'ci', max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow]
    )
    settings.register_profile(
        'long', max_examples=4000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
    )
    settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'ci'))
except ImportError:  # hypothesis comes with the dev extra
    pass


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


def _build_environment(root):
    """This process's environment without a sourced workspace, colcon's home in ``root``."""
    base = {k: v for k, v in os.environ.items() if k not in _WORKSPACE_VARIABLES}
    base['COLCON_HOME'] = str(Path(root) / 'colcon_home')  # no user defaults or mixins
    return base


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
        base = _build_environment(self.root)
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
        self.env = self._sourced(base) if build.returncode == 0 else None

    def _sourced(self, base):
        """This session's environment with ``install/setup.sh`` sourced."""
        sourced = subprocess.run(
            ['sh', '-c', '. install/setup.sh && env -0'],
            cwd=self.root,
            env=base,
            capture_output=True,
            timeout=60,
            check=True,
        )
        return dict(
            item.split('=', 1) for item in sourced.stdout.decode().split('\0') if '=' in item
        )

    @classmethod
    def reuse(cls, root, output):
        """The workspace a finished build left in ``root`` (``output``: colcon's), with this
        session's environment sourced."""
        ws = cls.__new__(cls)
        ws.root = Path(root)
        ws.install = ws.root / 'install'
        ws.returncode, ws.output = 0, output
        ws.env = ws._sourced(_build_environment(ws.root))
        return ws

    def executable(self, package, name):
        return self.install / package / 'lib' / package / name


def _workspace_key():
    """A hash of everything the workspace build reads: ``ros/`` and ``src/`` (the files git
    would see, not caches) and the interpreter."""
    import hashlib

    digest = hashlib.sha256(sys.executable.encode())
    for top in ('ros', 'src'):
        for path in sorted((REPO / top).rglob('*')):
            if path.is_file() and '__pycache__' not in path.parts and '.egg-info' not in str(path):
                digest.update(str(path.relative_to(REPO)).encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@pytest.fixture(scope='session')
def colcon_workspace(tmp_path_factory):
    """The suite's ROS packages built with colcon (see ColconWorkspace) once for these
    sources: the in-process tests and the system tests of one ``make test`` share the build
    (in ``.pytest_cache``, keyed by a hash of ``ros/``, ``src/`` and the interpreter; a
    build is reused only when it finished)."""
    import fcntl
    import json
    import shutil

    cache = REPO / '.pytest_cache' / 'colcon'
    cache.mkdir(parents=True, exist_ok=True)
    root = cache / _workspace_key()
    with open(cache / 'lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another session may be building the same
        done = root / 'built.json'
        if done.exists():
            ws = ColconWorkspace.reuse(root, json.loads(done.read_text())['output'])
        else:
            shutil.rmtree(root, ignore_errors=True)  # a build that did not finish
            for old in cache.iterdir():  # builds of other sources
                if old.is_dir():
                    shutil.rmtree(old, ignore_errors=True)
            root.mkdir()
            ws = ColconWorkspace(root)
            if ws.returncode == 0:
                done.write_text(json.dumps({'output': ws.output}))
    assert ws.returncode == 0, f'colcon build failed:\n{ws.output[-6000:]}'
    return ws


#: The slowest in-process test files, slowest first (the sums of `pytest --durations=0` per
#: file). `make test` hands files to its two workers in collection order
#: (`--no-loadscope-reorder`): these go first, and the many short files fill in after them,
#: so that no long file is left to run alone at the end while the other worker idles.
SLOW_FIRST = (
    'fish_dynamics_sim/test_servos.py',
    'fish_tracker/test_camera_calibration.py',
    'fish_dynamics_sim/test_cluster.py',
    'fish_learn/test_envs.py',
    'fish_dynamics_sim/test_fit.py',
    'fish_tracker/test_tracker.py',
    'fish_bringup/test_workspace.py',
    'fish_dynamics_sim/test_walls.py',
    'fish_bringup/test_fit_cli.py',
    'fish_bringup/test_optimize_cli.py',
    'fish_tracker/test_tracker_lens.py',
    'fish_bringup/test_wall_window.py',
    'fish_tracker/test_lens_end_to_end.py',
    'fish_tracker/test_body.py',
    'fish_dynamics_sim/test_numba_cache.py',
)


def pytest_collection_modifyitems(config, items):
    here = Path(__file__).parent
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}

    def order(item):
        try:
            name = item.path.relative_to(here).as_posix()
        except ValueError:
            return len(rank)
        return rank.get(name, len(rank))

    items.sort(key=order)  # stable: the rest keep pytest's order
