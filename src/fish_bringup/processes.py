"""Starting and stopping node processes (used by the demo, the orchestrator and the tests)."""

import os
import signal
import subprocess
import sys
import threading

#: Python module of each node executable.
NODE_MODULES = {
    'cpg': 'fish_cpg.node',
    'sim': 'fish_dynamics_sim.node',
    'servo_driver': 'fish_servo_driver.node',
    'tracker': 'fish_tracker.node',
}


def start_node(name, ros_args=(), env=None, stdout=None, stderr=None):
    """Start a node of the suite as its own process (``python -m <module> --ros-args ...``).

    Args:
        name: a key of :data:`NODE_MODULES`.
        ros_args: extra ``--ros-args`` items, e.g. ``['-p', 'control_rate:=100.0']``.
        env: environment (default: this process's).
    """
    if name not in NODE_MODULES:
        raise ValueError(f'unknown node {name!r}; known: {", ".join(NODE_MODULES)}')
    cmd = [sys.executable, '-u', '-m', NODE_MODULES[name]]
    if ros_args:
        cmd += ['--ros-args', *ros_args]
    return subprocess.Popen(cmd, env=env if env is not None else os.environ.copy(),
                            stdout=stdout, stderr=stderr, start_new_session=True)


def stop_node(proc, timeout=5.0):
    """Stop a node process: SIGINT (clean shutdown), then SIGTERM, then SIGKILL."""
    if proc.poll() is not None:
        return proc.returncode
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, timeout), (signal.SIGKILL, 2)):
        try:
            proc.send_signal(sig)
            return proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue
        except ProcessLookupError:
            break
    return proc.poll()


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
