"""Starting and stopping node processes (used by the demo, the orchestrator and the tests)."""

import os
import signal
import subprocess
import sys
import threading
import time

#: Python module of each node executable.
NODE_MODULES = {
    'cpg': 'fish_cpg.node',
    'sim': 'fish_dynamics_sim.node',
    'servo_driver': 'fish_servo_driver.node',
    'tracker': 'fish_tracker.node',
    'pilot': 'fish_pilot.node',
}


def start_module(module, args=(), env=None, stdout=None, stderr=None):
    """``python -u -m module args...`` in its own session (Ctrl-C in a terminal does not
    reach it: whoever started it stops it)."""
    cmd = [sys.executable, '-u', '-m', module, *args]
    return subprocess.Popen(cmd, env=env if env is not None else os.environ.copy(),
                            stdout=stdout, stderr=stderr, start_new_session=True)


def node_command_args(ros_args=(), params_file=None, namespace=None):
    """The ``--ros-args`` part of a node's command line."""
    items = []
    if namespace:
        items += ['-r', f'__ns:={namespace}']
    if params_file:
        items += ['--params-file', str(params_file)]
    items += list(ros_args)
    return ['--ros-args', *items] if items else []


def start_node(name, ros_args=(), env=None, stdout=None, stderr=None, params_file=None,
               namespace=None):
    """Start a node of the suite as its own process (``python -m <module> --ros-args ...``).

    Args:
        name: a key of :data:`NODE_MODULES`.
        ros_args: extra ``--ros-args`` items, e.g. ``['-p', 'control_rate:=100.0']``.
        env: environment (default: this process's).
        params_file: a ROS parameter file for the node.
        namespace: remap the node's namespace (default: the node's own, /fish).
    """
    if name not in NODE_MODULES:
        raise ValueError(f'unknown node {name!r}; known: {", ".join(NODE_MODULES)}')
    return start_module(NODE_MODULES[name], node_command_args(ros_args, params_file,
                                                              namespace),
                        env=env, stdout=stdout, stderr=stderr)


def stop_node(proc, timeout=5.0):
    """Stop a node process: SIGINT (clean shutdown), then SIGTERM, then SIGKILL."""
    return stop_all([proc], timeout)[0]


def stop_all(procs, timeout=3.0, term_timeout=1.5):
    """Stop processes together: SIGINT to all, then SIGTERM, then SIGKILL to those left.

    Returns the exit codes, in order.
    """
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, term_timeout),
                      (signal.SIGKILL, 2.0)):
        alive = [p for p in procs if p.poll() is None]
        if not alive:
            break
        for p in alive:
            try:
                p.send_signal(sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and any(p.poll() is None for p in alive):
            time.sleep(0.02)
    return [p.poll() for p in procs]


def forward_output(proc, prefix, sink=None):
    """Forward a node's combined stdout/stderr (started with ``stdout=PIPE``) line by line,
    each line behind ``prefix``, from a daemon thread. Returns the thread."""
    sink = sink or (lambda line: print(line, flush=True))

    def pump():
        for raw in iter(proc.stdout.readline, b''):
            sink(f'{prefix}{raw.decode(errors="replace").rstrip()}')
        proc.stdout.close()

    thread = threading.Thread(target=pump, name=f'log {prefix.strip()}', daemon=True)
    thread.start()
    return thread
