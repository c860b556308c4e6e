"""Fixtures for multi-process tests over real DDS (private domain: see tests/conftest.py)."""

import subprocess
import time

import pytest

rclpy = pytest.importorskip('rclpy', reason='system tests need the [ros] extra')

from fish_bringup.processes import start_node, stop_node  # noqa: E402

pytestmark = pytest.mark.system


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

    def spin_until(self, predicate, timeout=10.0, what='condition'):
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
