"""Starting and stopping node processes (used by the demo, the orchestrator and the tests)."""

import importlib.util
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from fish_bringup.errors import BringupError
from fish_msgs_py.resources import AMENT_PREFIX_PATH, ament_prefixes, workspace_prefix

#: Python module of each node executable.
NODE_MODULES = {
    'cpg': 'fish_cpg.node',
    'sim': 'fish_dynamics_sim.node',
    'sim_camera': 'fish_dynamics_sim.camera_node',
    'servo_driver': 'fish_servo_driver.node',
    'tracker': 'fish_tracker.node',
    'camera': 'fish_tracker.camera_node',
    'pilot': 'fish_pilot.node',
    'foxglove': 'fish_bringup.foxglove_bridge.node',
}

#: Python module -> (ROS package, executable) of every program ``fish up`` starts, as
#: ``ros2 run PACKAGE EXECUTABLE`` names it (the console scripts of pyproject.toml and of
#: ros/*/setup.py).
EXECUTABLES = {
    'fish_cpg.node': ('fish_cpg', 'fish-cpg'),
    'fish_dynamics_sim.node': ('fish_dynamics_sim', 'fish-sim'),
    'fish_dynamics_sim.camera_node': ('fish_dynamics_sim', 'fish-sim-camera'),
    'fish_servo_driver.node': ('fish_servo_driver', 'fish-servo-driver'),
    'fish_servo_driver.emulator': ('fish_servo_driver', 'fish-servo-emulator'),
    'fish_tracker.node': ('fish_tracker', 'fish-tracker'),
    'fish_tracker.camera_node': ('fish_tracker', 'fish-camera'),
    'fish_pilot.node': ('fish_pilot', 'fish-pilot'),
    'fish_bringup.foxglove_bridge.node': ('fish_bringup', 'fish-foxglove'),
}


class ExecutableNotFoundError(BringupError, RuntimeError):
    """A node executable found neither in a ROS workspace nor in the Python environment."""


def _in_workspace(module, env):
    package, executable = EXECUTABLES[module]
    for prefix in ament_prefixes(package, env):
        path = prefix / 'lib' / package / executable
        if path.is_file() and os.access(path, os.X_OK):
            return [str(path)]
    return None


def _in_python(module, python):
    # Looked up without importing the package (its __init__ may be costly).
    top, _, rest = module.partition('.')
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        spec = None
    found = spec is not None and (
        not rest
        or any(
            (Path(location) / (rest.replace('.', os.sep) + '.py')).is_file()
            for location in spec.submodule_search_locations or ()
        )
    )
    return [python, '-u', '-m', module] if found else None


def find_executable(module, env=None, python=None):
    """The command that starts ``module``'s program, looked up in two places.

    * the ROS workspace: ``<prefix>/lib/<package>/<executable>`` for every prefix on
      ``AMENT_PREFIX_PATH`` whose ament index registers the package (what ``ros2 run``
      runs);
    * the Python environment: ``python -u -m module``, when this interpreter imports it
      (a pip install, or a source tree on the path).

    The place this ``fish_bringup`` itself is installed in is searched first, so a pip
    install starts its own nodes even in a shell where a workspace is sourced, and a
    workspace install its own. Modules without an executable run as ``python -u -m``.

    Args:
        module: a Python module, e.g. ``'fish_cpg.node'``.
        env: the environment to read ``AMENT_PREFIX_PATH`` from (default: this process's).
        python: the interpreter (default: this one).

    Raises:
        ExecutableNotFoundError: found in neither place; the message names both.
    """
    env = os.environ if env is None else env
    python = python or sys.executable
    if module not in EXECUTABLES:
        return [python, '-u', '-m', module]
    places = [lambda: _in_workspace(module, env), lambda: _in_python(module, python)]
    if workspace_prefix('fish_bringup', __file__, env) is None:
        places.reverse()
    for place in places:
        cmd = place()
        if cmd:
            return cmd
    package, executable = EXECUTABLES[module]
    prefixes = env.get(AMENT_PREFIX_PATH, '')
    workspace = (
        f'{AMENT_PREFIX_PATH}={prefixes}'
        if prefixes
        else f'{AMENT_PREFIX_PATH} is not set: no workspace is sourced'
    )
    raise ExecutableNotFoundError(
        f'cannot find {executable} (ROS package {package}, Python module {module}). Looked '
        f'in the ROS workspace: no lib/{package}/{executable} under any prefix that '
        f'registers {package} ({workspace}); and in the Python environment: {python} cannot '
        f'import {module}. Build {package} in your workspace and source its '
        'install/setup.bash, or pip install robofish into this Python environment'
    )


def start_module(module, args=(), env=None, stdout=None, stderr=None):
    """Start ``module``'s program with ``args`` in its own session (Ctrl-C in a terminal
    does not reach it: whoever started it stops it).

    The program is a node executable of a sourced ROS workspace or ``python -u -m module``
    (see :func:`find_executable`); raises :class:`ExecutableNotFoundError` if neither.
    """
    env = dict(env if env is not None else os.environ)
    cmd = [*find_executable(module, env), *args]
    if cmd[0] != sys.executable:  # a workspace's console script: unbuffered like -u
        env['PYTHONUNBUFFERED'] = '1'
    return subprocess.Popen(cmd, env=env, stdout=stdout, stderr=stderr, start_new_session=True)


def node_command_args(ros_args=(), params_file=None, namespace=None):
    """The ``--ros-args`` part of a node's command line."""
    items = []
    if namespace:
        items += ['-r', f'__ns:={namespace}']
    if params_file:
        items += ['--params-file', str(params_file)]
    items += list(ros_args)
    return ['--ros-args', *items] if items else []


def start_node(
    name, ros_args=(), env=None, stdout=None, stderr=None, params_file=None, namespace=None
):
    """Start a node of the suite as its own process (``python -m <module> --ros-args ...``).

    Args:
        name: a key of :data:`NODE_MODULES`.
        ros_args: extra ``--ros-args`` items, e.g. ``['-p', 'control_rate:=100.0']``.
        env: environment (default: this process's).
        params_file: a ROS parameter file for the node.
        namespace: remap the node's namespace (default: the node's own, /fish).
    """
    if name not in NODE_MODULES:
        raise ExecutableNotFoundError(f'unknown node {name!r}; known: {", ".join(NODE_MODULES)}')
    return start_module(
        NODE_MODULES[name],
        node_command_args(ros_args, params_file, namespace),
        env=env,
        stdout=stdout,
        stderr=stderr,
    )


def stop_node(proc, timeout=5.0):
    """Stop a node process and its children: SIGINT (clean shutdown), then SIGTERM, then
    SIGKILL (see :func:`stop_all`)."""
    return stop_all([proc], timeout)[0]


def _signal(proc, sig):
    """Send ``sig`` to ``proc``'s process group when it leads one (:func:`start_module`
    starts each program in its own session: its children, such as the sim's compile of its
    numba kernels, are in its group and outlive it otherwise), else to ``proc`` alone."""
    try:
        os.killpg(proc.pid, sig)
        return
    except ProcessLookupError:  # no group of that id: proc leads none (or all are gone)
        pass
    except PermissionError:  # a group of that id that is not ours
        pass
    if proc.poll() is None:
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            pass


def group_alive(proc):
    """True while ``proc`` runs, or any process of the group it leads (its children)."""
    if proc.poll() is None:
        return True
    try:
        os.killpg(proc.pid, 0)
    except (ProcessLookupError, PermissionError):
        return False
    return True


def end_group(proc):
    """SIGKILL what is left of the group of ``proc``, a leader found dead (its children, e.g.
    a compile it started). Call it as soon as the leader is reaped: the group's id cannot be
    taken by another process while a member lives, but once it is empty it can."""
    if proc.poll() is not None:
        _signal(proc, signal.SIGKILL)


def stop_all(procs, timeout=3.0, term_timeout=1.5):
    """Stop processes together, each with its process group (the children it started):
    SIGINT to all, then SIGTERM, then SIGKILL to the groups with a process left.

    A process reaped before the call is passed over (its group was ended when it was found
    dead, :func:`end_group`): its id may since belong to another process's group.

    Returns the exit codes, in order.
    """
    unreaped = [p for p in procs if p.returncode is None]
    for sig, wait in (
        (signal.SIGINT, timeout),
        (signal.SIGTERM, term_timeout),
        (signal.SIGKILL, 2.0),
    ):
        alive = [p for p in unreaped if group_alive(p)]
        if not alive:
            break
        for p in alive:
            _signal(p, sig)
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and any(group_alive(p) for p in alive):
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
