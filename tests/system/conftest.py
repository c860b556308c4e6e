"""Fixtures for multi-process tests over real DDS (private domain: see tests/conftest.py)."""

import contextlib
import subprocess
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy', reason='system tests need the [ros] extra')

from fish_bringup.processes import start_node, stop_node  # noqa: E402

pytestmark = pytest.mark.system

#: The modules that start `fish up` or the camera loop (the sim, its virtual camera, the
#: tracker, the pilot), the recorder and many nodes at once. `make test` runs tests/system
#: on three workers (`-n 3 --dist loadgroup`): these go to one worker, one after another,
#: so two of them never share the two cores; the other modules (a node or two each, or a
#: bridge) run on the other two workers beside them, each module whole (xdist hands out
#: the groups largest first).
HEAVY = {
    'test_chaos',
    'test_closed_loop',
    'test_cmd_vel',
    'test_fish_up',
    'test_joins',
    'test_measured_joints',
}


def pytest_collection_modifyitems(config, items):
    here = Path(__file__).parent
    ours = [item for item in items if item.path.parent == here]  # the hook sees them all
    for item in ours:
        module = item.path.stem
        item.add_marker(pytest.mark.xdist_group('heavy' if module in HEAVY else module))


#: The shortest deadline of any wait for a condition (s): waits return as soon as it holds.
MIN_DEADLINE_S = 60.0


class Probe:
    """A test-side node on a private context, with helpers that spin until something holds."""

    def __init__(self, context):
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.context = context
        self.node = Node('test_probe', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def subscribe(self, msg_type, topic, qos):
        received = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def spin_until(self, predicate, timeout=60.0, what='condition'):
        # a deadline is for a hang, never a speed: on a shared, loaded two-core machine a
        # node can take many seconds to start (numba) or to answer, so none is shorter than
        # MIN_DEADLINE_S whatever a test asks
        timeout = max(timeout, MIN_DEADLINE_S)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            self.executor.spin_once(timeout_sec=0.02)
        if predicate():
            return
        raise AssertionError(f'timed out after {timeout} s waiting for {what}')

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def probe():
    context = rclpy.Context()
    rclpy.init(context=context)
    p = Probe(context)
    yield p
    p.close()
    rclpy.try_shutdown(context=context)


@pytest.fixture
def node_log(tmp_path):
    return tmp_path / 'node.log'


@pytest.fixture
def cpg_node(node_log):
    """The cpg node in its own process, its log in ``node_log``."""
    with open(node_log, 'wb') as log:
        proc = start_node('cpg', stdout=log, stderr=subprocess.STDOUT)
        yield proc
        code = stop_node(proc)
    assert code == 0, f'cpg node exited with {code}:\n{node_log.read_text()}'


@pytest.fixture
def launch(tmp_path):
    """Start nodes of the suite (name, ros_args); all are stopped and checked at the end."""
    started = []

    def start(name, ros_args=()):
        log_path = tmp_path / f'{name}.log'
        log = open(log_path, 'wb')
        proc = start_node(name, ros_args=ros_args, stdout=log, stderr=subprocess.STDOUT)
        started.append((name, proc, log, log_path))
        return proc

    yield start
    for name, proc, log, log_path in started:
        code = stop_node(proc)
        log.close()
        assert code == 0, f'{name} node exited with {code}:\n{log_path.read_text()}'


class FishUp:
    """`fish up` in its own process; every process it starts carries a marker in its
    environment, so the test can find them all (and check that none is left)."""

    def __init__(self, args, tmp_path, marker):
        import os
        import sys

        self.marker = marker
        self.log_path = tmp_path / f'fish-up-{marker}.log'
        self.log = open(self.log_path, 'wb')
        env = os.environ.copy()
        env['FISH_TEST_RUN'] = marker
        if '--ready-timeout' not in args:  # its 30 s default is short for a loaded machine
            args = [*args, '--ready-timeout', str(5 * MIN_DEADLINE_S)]
        self.proc = subprocess.Popen(
            [sys.executable, '-u', '-m', 'fish_bringup.cli', 'up', *args],
            env=env,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def text(self):
        return self.log_path.read_text(errors='replace')

    def wait_for(self, text, timeout):
        timeout = max(timeout, 3 * MIN_DEADLINE_S)  # fish up's start-up has its own, below
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.text():
                return time.monotonic()
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'fish up never printed {text!r}:\n{self.text()[-3000:]}')

    def pids(self, module=''):
        """PIDs of live processes started for this run (optionally running ``module``)."""
        import os

        found = []
        for entry in os.listdir('/proc'):
            if not entry.isdigit() or int(entry) == self.proc.pid:
                continue
            try:
                with open(f'/proc/{entry}/environ', 'rb') as f:
                    environ = f.read()
                with open(f'/proc/{entry}/cmdline', 'rb') as f:
                    cmdline = f.read().replace(b'\0', b' ').decode(errors='replace')
                with open(f'/proc/{entry}/stat') as f:
                    state = f.read().split(') ')[-1].split()[0]
            except OSError:
                continue
            if (
                f'FISH_TEST_RUN={self.marker}'.encode() in environ
                and module in cmdline
                and (state != 'Z')
            ):
                found.append(int(entry))
        return found

    def stop(self, sig=2, timeout=60):
        """Signal `fish up` and wait for it (``timeout`` s, then SIGKILL): it stops its
        nodes within its own graces (up to ~15 s), longer on a busy machine."""
        import signal as sg

        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.send_signal(sg.SIGKILL)
                self.proc.wait(5)
        self.log.close()
        return self.proc.returncode


@contextlib.contextmanager
def _fish_up_runs(folder):
    """A starter of `fish up ARGS...` runs; all are stopped with SIGINT at the end, and any
    process left of them is killed."""
    import os
    import signal as sg
    import uuid

    runs = []

    def start(*args):
        run = FishUp([str(a) for a in args], folder, uuid.uuid4().hex[:12])
        runs.append(run)
        return run

    try:
        yield start
    finally:
        for run in runs:
            run.stop()
            for pid in run.pids():
                os.kill(pid, sg.SIGKILL)


@pytest.fixture
def fish_up(tmp_path):
    """Start `fish up ARGS...` (stopped with SIGINT at the end; leftovers are killed)."""
    with _fish_up_runs(tmp_path) as start:
        yield start


@pytest.fixture(scope='module')
def module_fish_up(tmp_path_factory):
    """The same, for runs one module's tests share (each test leaves it as the next can use)."""
    with _fish_up_runs(tmp_path_factory.mktemp('fish_up')) as start:
        yield start
