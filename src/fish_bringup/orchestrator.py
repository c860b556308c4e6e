"""`fish up`: the whole fish as processes, supervised (ros2 launch is not on PyPI).

A system description (``config/system.yaml``: the namespace, the nodes with their
parameter files, and what each backend adds) becomes one process per node. The
orchestrator

* runs privately by default: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (``--network``
  lifts it) and the ``ROS_DOMAIN_ID`` of ``--domain-id`` (else the environment's, else 0);
* with ``--backend hardware --port emulator`` first starts a board emulator on a
  pseudo-terminal and points the servo driver at it;
* with ``--record DIR`` first starts the bag recorder (a new file every ``--split-seconds``);
* prefixes and forwards every process's log (``[cpg] ...``);
* says ``ready`` once every node is visible in the ROS graph with its own topics (and,
  recording, once the recorder subscribes every one of them); while the sim says it compiles
  its numba kernels (a first start after an install), the wait for ready lasts until that
  is done (up to :data:`COMPILE_WAIT_S`) and says so every :data:`PROGRESS_EVERY_S`;
* respawns a node that dies, at most ``max_restarts`` times in ``restart_window`` seconds,
  then gives up loudly and stops everything; a respawned cpg gets the last gait it
  published back as parameters, so the fish swims on as commanded;
* stops on Ctrl-C, SIGTERM or after ``--duration``: SIGINT to every process, then SIGTERM,
  then SIGKILL, leaving none behind (the recorder last, so it keeps the final messages).
"""

import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from fish_bringup.bag_record_play import EXIT_WRITE_FAILED
from fish_bringup.errors import BringupError
from fish_bringup.processes import (
    NODE_MODULES,
    ExecutableNotFoundError,
    end_group,
    find_executable,
    forward_output,
    node_command_args,
    start_module,
    stop_all,
)
from fish_msgs_py import contract
from fish_msgs_py.dds import UDP_BUFFER_BYTES, socket_buffer_limits
from fish_msgs_py.gait import FIELDS
from fish_msgs_py.resources import data_dir
from fish_msgs_py.yaml_file import read_yaml
from fish_servo_driver.controller import MAX_SHUTDOWN_S

# share/fish_bringup/config in a colcon workspace, fish_bringup/config in a pip install
CONFIG_DIR = data_dir('fish_bringup', __file__, 'config')
DEFAULT_SYSTEM = CONFIG_DIR / 'system.yaml'
BACKENDS = ('sim', 'hardware')
EXIT_GAVE_UP = 1
EXIT_NOT_READY = 3
#: The longest wait for ready while the sim compiles its numba kernels, s (a first start:
#: about dynamics_numba.COMPILE_S on a quiet machine, several times that on a busy one).
COMPILE_WAIT_S = 600.0
#: How often the wait for ready says what it waits for while the sim compiles, s.
PROGRESS_EVERY_S = 10.0
# What the sim logs before and after it compiles (dynamics_numba.COMPILING_NOTICE and
# COMPILED_NOTICE; a test holds them equal): read here without importing the simulator.
_COMPILING = 'compiling the numba kernels'
_COMPILED = 'numba kernels compiled'


class SystemConfigError(BringupError, ValueError):
    """A system description or option that cannot be run (says what and how to fix it)."""


@dataclass
class NodeSpec:
    """One node of a system: its name, parameter file and extra --ros-args."""

    name: str
    params_file: Path | None = None
    ros_args: list = field(default_factory=list)


def load_system(path=DEFAULT_SYSTEM, backend='sim'):
    """(namespace, [NodeSpec]) of a system description for ``backend``."""
    path = Path(path)
    data = read_yaml(path, SystemConfigError, 'system description')
    if not isinstance(data, dict) or not isinstance(data.get('nodes', {}), dict):
        raise SystemConfigError(
            f'{path}: expected a mapping with "nodes" (and "backends", '
            '"namespace"); see fish_bringup/config/system.yaml'
        )
    if backend not in BACKENDS:
        raise SystemConfigError(
            f'--backend must be one of {", ".join(BACKENDS)}, received {backend!r}'
        )
    backends = data.get('backends') or {}
    if backend not in backends:
        raise SystemConfigError(
            f'{path} has no backend {backend!r} (it has {", ".join(backends) or "none"})'
        )
    nodes = {**(data.get('nodes') or {}), **(backends[backend] or {})}
    specs = []
    for name, settings in nodes.items():
        if name not in NODE_MODULES:
            raise SystemConfigError(
                f'{path}: unknown node {name!r}; known: {", ".join(NODE_MODULES)}'
            )
        settings = settings or {}
        params = settings.get('params')
        params_file = None
        if params:
            params_file = Path(params) if Path(params).is_absolute() else path.parent / params
            if not params_file.exists():
                raise SystemConfigError(
                    f'{path}: parameter file {params_file} of {name} is missing'
                )
        specs.append(NodeSpec(name, params_file, [str(a) for a in settings.get('args', [])]))
    return data.get('namespace', contract.NAMESPACE), specs


@dataclass
class RestartPolicy:
    """How the orchestrator answers the exit of one managed process.

    Attributes:
        respawn: restart it, at most ``max_restarts`` times in ``restart_window`` s; False:
            its exit stops everything (the board emulator: the driver's port went with it).
        fatal: exit code -> why that exit stops everything at once, with no respawn (the
            recorder that could not write).
        estop_on_fatal: engage the e-stop before stopping on a fatal exit.
        arguments: () -> the extra ``--ros-args`` of a respawn (the cpg: its last gait).
        next_start: n -> the start function of the n-th respawn (the recorder: into a new
            part directory), or None: the same as before.
        on_respawn: the line said on a respawn, or ''.
    """

    respawn: bool = True
    fatal: dict = field(default_factory=dict)
    estop_on_fatal: bool = False
    arguments: object = None
    next_start: object = None
    on_respawn: str = ''


class Managed:
    """A supervised process: how to (re)start it, what its exit means, its restarts."""

    def __init__(self, name, start, is_node=True, policy=None):
        self.name, self.starter, self.is_node = name, start, is_node
        self.policy = policy or RestartPolicy()
        self.proc = None
        self.restarts = deque()
        self.starts = 0

    def start(self, extra=()):
        self.proc = self.starter(extra)
        self.starts += 1
        return self.proc


class Orchestrator:
    """Starts, watches and stops the processes of a system (see the module doc).

    Args:
        specs: the :class:`NodeSpec` list; namespace: the nodes' namespace.
        record: a bag directory, or None. split_seconds: the length of its files.
        emulator: a protocol name to start a board emulator for, or None.
        env: the environment of every process (ROS_DOMAIN_ID etc. already set).
        log: a function taking one line.
    """

    def __init__(
        self,
        specs,
        namespace=contract.NAMESPACE,
        record=None,
        split_seconds=10.0,
        storage='mcap',
        emulator=None,
        env=None,
        log=None,
        max_restarts=5,
        restart_window=60.0,
        record_exclude=(),
    ):
        self.specs, self.namespace = specs, namespace
        self.record, self.split_seconds, self.storage = record, split_seconds, storage
        self.record_exclude = list(record_exclude)
        self.emulator = emulator
        self.env = dict(env if env is not None else os.environ)
        self.log = log or (lambda line: print(line, flush=True))
        self.max_restarts, self.restart_window = max_restarts, restart_window
        self.managed = []
        self.stopping = threading.Event()
        self.gave_up = None
        self.last_gait = None
        self._rcl = None
        self._tmp = None
        #: name -> monotonic time its compile was announced, while it compiles.
        self.compiling = {}
        #: monotonic time the last compile ended (the wait for ready starts over then).
        self.compiled_at = None
        #: The clock of the wait for ready and of the compile notices (a test's own).
        self.clock = time.monotonic

    # --- starting ----------------------------------------------------------------------

    def _spawn(self, name, module, args, prefix):
        proc = start_module(
            module, args, env=self.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
        )
        forward_output(proc, prefix, lambda line: self._watch(name, line))
        return proc

    def _watch(self, name, line):
        """Forward a process's log line, noting when it says it compiles (and is done)."""
        if _COMPILING in line:
            self.compiling[name] = self.clock()
        elif _COMPILED in line and name in self.compiling:
            del self.compiling[name]
            self.compiled_at = self.clock()
        self.log(line)

    def start(self):
        if self.emulator:
            self._start_emulator()
        if self.record:
            rec = Managed(
                'bag',
                lambda extra: self._spawn(
                    'bag', 'fish_bringup.cli', self._bag_args(self.record), '[bag] '
                ),
                is_node=False,
                policy=RestartPolicy(
                    fatal={
                        EXIT_WRITE_FAILED: 'the recorder stopped: it could not write (disk '
                        'full?); the bag holds the files closed before that'
                    },
                    estop_on_fatal=True,
                    next_start=self._bag_restarter,
                    on_respawn='the recorder restarts into a new part directory',
                ),
            )
            rec.start()
            self.managed.append(rec)
        for spec in self.specs:
            policy = RestartPolicy(arguments=self._gait_arguments if spec.name == 'cpg' else None)
            m = Managed(spec.name, self._node_starter(spec), policy=policy)
            m.start()
            self.managed.append(m)

    def _node_starter(self, spec):
        def start(extra):
            args = node_command_args([*spec.ros_args, *extra], spec.params_file, self.namespace)
            return self._spawn(spec.name, NODE_MODULES[spec.name], args, f'[{spec.name}] ')

        return start

    def _start_emulator(self):
        self._tmp = tempfile.mkdtemp(prefix='fish-up-')
        link = Path(self._tmp) / 'servo-board'
        protocol = self.emulator
        proc = start_module(
            'fish_servo_driver.emulator',
            ['--protocol', protocol, '--link', str(link)],
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        first = proc.stdout.readline().decode(errors='replace').strip()
        if not link.exists():
            raise SystemConfigError(f'the board emulator did not start: {first}')
        self.log(f'[emulator] {first}')
        forward_output(proc, '[emulator] ', self.log)
        m = Managed('emulator', lambda extra: proc, is_node=False, policy=RestartPolicy(False))
        m.proc = proc
        self.managed.insert(0, m)
        for spec in self.specs:
            if spec.name == 'servo_driver':
                spec.ros_args += ['-p', f'port:={link}', '-p', f'protocol:={protocol}']

    # --- the graph ---------------------------------------------------------------------

    def _graph(self):
        if self._rcl is None:
            from fish_msgs_py.dds import use_suite_profile

            use_suite_profile()  # this process watches the graph: no shared memory
            import rclpy
            from rclpy.executors import SingleThreadedExecutor
            from rclpy.signals import SignalHandlerOptions

            from fish_msgs_py import qos

            context = rclpy.Context()
            rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
            node = rclpy.create_node('fish_up', context=context, start_parameter_services=False)
            qos.subscription(
                node,
                contract.TOPIC_GAIT,
                lambda msg: setattr(self, 'last_gait', msg.data),
                f'{self.namespace}/{contract.TOPIC_GAIT}',
            )
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            self._rcl = (context, node, executor)
        return self._rcl

    def engage_estop(self):
        """Publish the latched e-stop (the servo driver sends neutral, the sim holds 0) and
        give it a moment to be delivered."""
        from std_msgs.msg import Bool

        from fish_msgs_py import qos

        _, node, executor = self._graph()
        pub = qos.publisher(node, contract.TOPIC_ESTOP, f'{self.namespace}/{contract.TOPIC_ESTOP}')
        pub.publish(Bool(data=True))
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)

    def visible_nodes(self):
        """Nodes in the graph that offer topics of their own (beyond /rosout and
        /parameter_events): a node appears as soon as it is created, but offers its topics
        only once its set-up (the sim's compiled kernels, say) is done."""
        from rclpy.node import NodeNameNonExistentError  # rclpy re-exports its C error

        _, node, executor = self._graph()
        executor.spin_once(timeout_sec=0.02)
        out = set()
        for name, ns in node.get_node_names_and_namespaces():
            try:
                topics = node.get_publisher_names_and_types_by_node(name, ns)
            except NodeNameNonExistentError:  # it left between the two calls
                continue
            if any(t not in ('/rosout', '/parameter_events') for t, _ in topics):
                out.add((ns.rstrip('/') or '') + '/' + name)
        return out

    def expected_nodes(self):
        ns = self.namespace.rstrip('/')
        return {f'{ns}/{m.name}' for m in self.managed if m.is_node}

    def unrecorded_topics(self):
        """Topics the nodes offer that the recorder does not subscribe yet (when recording)."""
        if not self.record:
            return set()
        from rclpy.node import NodeNameNonExistentError  # rclpy re-exports its C error

        _, node, _ = self._graph()
        offered = set()
        for full in self.expected_nodes():
            ns, _, name = full.rpartition('/')
            try:
                topics = node.get_publisher_names_and_types_by_node(name, ns or '/')
            except NodeNameNonExistentError:  # not in the graph (yet)
                continue
            offered |= {t for t, _ in topics}
        offered -= {'/rosout', '/parameter_events', *self.record_exclude}
        return {
            t
            for t in offered
            if not any(
                i.node_name == 'fish_bag_recorder' for i in node.get_subscriptions_info_by_topic(t)
            )
        }

    def ready_deadline(self, start, timeout):
        """The monotonic time the wait for ready begun at ``start`` ends: ``timeout`` after
        the start, or after the last compile ended; while a process compiles, not before
        :data:`COMPILE_WAIT_S` after its compile began."""
        deadline = max(start, self.compiled_at or start) + timeout
        for began in list(self.compiling.values()):
            deadline = max(deadline, began + COMPILE_WAIT_S)
        return deadline

    def wait_ready(self, timeout=30.0, stop=None):
        """Block until every node is in the graph (and, when recording, every topic they
        offer is being recorded); returns the seconds it took, or None (not in time, gave
        up, or ``stop`` or :attr:`stopping` set). While a node compiles (see
        :meth:`ready_deadline`), says every :data:`PROGRESS_EVERY_S` what it waits for."""
        clock = self.clock
        start = clock()
        said = start
        while (
            clock() < self.ready_deadline(start, timeout)
            and not self.stopping.is_set()
            and (stop is None or not stop.is_set())
        ):
            missing = self.expected_nodes() - self.visible_nodes()
            if not missing and not self.unrecorded_topics():
                return clock() - start
            self.supervise_once()
            if self.gave_up:
                return None
            now = clock()
            if self.compiling and now - said >= PROGRESS_EVERY_S:
                said = now
                self.log(self.compile_progress(now, missing))
            time.sleep(0.05)
        return None

    def compile_progress(self, now, missing=()):
        """The line that says what the wait for ready waits for while a node compiles."""
        from fish_dynamics_sim.dynamics_numba import COMPILE_S

        expected = max(COMPILE_S.values())
        compiling = dict(self.compiling)  # one copy: the log threads change the dict
        if not compiling:
            return f'[fish up] not ready yet ({", ".join(sorted(missing)) or "topics"} missing)'
        parts = [
            f'{name} has compiled its numba kernels for {now - began:.0f} s (about '
            f'{expected} s on a quiet 2-core machine; a first start after an install '
            'only)'
            for name, began in sorted(compiling.items())
        ]
        wait = max(began + COMPILE_WAIT_S for began in compiling.values()) - now
        return (
            f'[fish up] not ready yet ({", ".join(sorted(missing)) or "topics"} missing): '
            + '; '.join(parts)
            + f'; waiting for it up to {wait:.0f} s more (Ctrl-C stops)'
        )

    # --- supervision -------------------------------------------------------------------

    def supervise_once(self):
        """Respawn what died (bounded); returns False once it gave up."""
        if self._rcl is not None:
            self._rcl[2].spin_once(timeout_sec=0)
        for m in self.managed:
            code = m.proc.poll()
            if code is None or self.stopping.is_set():
                continue
            end_group(m.proc)  # its children too, before its group id is free
            now = time.monotonic()
            while m.restarts and now - m.restarts[0] > self.restart_window:
                m.restarts.popleft()
            policy = m.policy
            if code in policy.fatal:
                self.gave_up = policy.fatal[code]
                then = (
                    'engaging the e-stop (the fish holds neutral) and '
                    if policy.estop_on_fatal
                    else ''
                )
                self.log(f'[fish up] ERROR: {self.gave_up}; {then}stopping everything')
                if policy.estop_on_fatal:
                    self.engage_estop()
                return False
            if not policy.respawn or len(m.restarts) >= self.max_restarts:
                self.gave_up = (
                    f'{m.name} exited with {code} and was restarted '
                    f'{len(m.restarts)} times in the last {self.restart_window:g} '
                    's: giving up'
                    if policy.respawn
                    else f'{m.name} exited with {code}'
                )
                self.log(f'[fish up] ERROR: {self.gave_up}; stopping everything')
                return False
            m.restarts.append(now)
            self.log(
                f'[fish up] {m.name} exited with {code}: restarting ({len(m.restarts)} '
                f'of at most {self.max_restarts} in {self.restart_window:g} s)'
            )
            if policy.on_respawn:
                self.log(f'[fish up] {policy.on_respawn}')
            if policy.next_start is not None:
                m.starter = policy.next_start(len(m.restarts))
            m.start(policy.arguments() if policy.arguments else [])
        return True

    def _bag_args(self, path):
        args = [
            'bag',
            'record',
            str(path),
            '--storage',
            self.storage,
            '--split-seconds',
            str(self.split_seconds),
        ]
        return args + (['--exclude', *self.record_exclude] if self.record_exclude else [])

    def _bag_restarter(self, n):
        path = f'{self.record}.restart{n}'
        return lambda extra: self._spawn('bag', 'fish_bringup.cli', self._bag_args(path), '[bag] ')

    def _gait_arguments(self):
        if not self.last_gait:
            return []
        try:
            gait = yaml.safe_load(self.last_gait)
        except yaml.YAMLError:
            return []
        args = []
        for name, value in gait.items():
            if name in FIELDS:
                v = (
                    float(value)
                    if not isinstance(value, int) or name != 'driven_joints'
                    else (int(value))
                )
                args += ['-p', f'{name}:={v}']
        if args:
            self.log(
                '[fish up] the cpg gets back its last gait: '
                + ', '.join(a.split(':=')[0] + '=' + a.split(':=')[1] for a in args[1::2])
            )
        return args

    # --- stopping ----------------------------------------------------------------------

    def stop(self):
        """Stop every process (the nodes first, then the recorder and the emulator).

        Returns {name: exit code}.
        """
        self.stopping.set()
        nodes = [m for m in self.managed if m.is_node]
        rest = [m for m in self.managed if not m.is_node]  # the recorder, the emulator
        # the servo driver ramps the servos to neutral and stops the pulses on SIGINT,
        # within its shutdown_timeout (at most MAX_SHUTDOWN_S): give it that before SIGTERM
        grace = 3.0 if all(m.name != 'servo_driver' for m in nodes) else MAX_SHUTDOWN_S + 1.0
        codes = dict(
            zip(
                [m.name for m in nodes],
                stop_all([m.proc for m in nodes], timeout=grace),
                strict=True,
            )
        )
        codes.update(
            zip([m.name for m in rest], stop_all([m.proc for m in rest], timeout=5.0), strict=True)
        )
        if self._rcl is not None:
            import rclpy

            context, node, executor = self._rcl
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=context)
            self._rcl = None
        if self._tmp:
            import shutil

            shutil.rmtree(self._tmp, ignore_errors=True)
        return codes

    def alive(self):
        return [m.name for m in self.managed if m.proc.poll() is None]


def private_environment(domain_id=None, network=False, base=None):
    """The environment of a private run (see the module doc)."""
    from fish_msgs_py.dds import clear_suite_choice

    env = clear_suite_choice(dict(os.environ if base is None else base))
    if domain_id is not None:
        if not 0 <= domain_id <= 232:
            raise SystemConfigError(f'--domain-id must be 0..232, received {domain_id}')
        env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_DOMAIN_ID', '0')
    if not network:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env  # each process chooses its Fast DDS profile for its role (fish_msgs_py.dds)


def _params_value(params_file, name, default):
    """A parameter's value in a ROS parameter file (any node section), or ``default``."""
    from fish_msgs_py.errors import ParameterFileError
    from fish_msgs_py.parameter_file import read_parameter_file

    if params_file is None:
        return default
    try:
        sections = read_parameter_file(params_file)
    except ParameterFileError:  # the node itself says what is wrong with it at start-up
        return default
    for params in sections.values():
        if params.get(name) is not None:
            return params[name]
    return default


@dataclass
class UpPlan:
    """What `fish up` runs, from its options (see :func:`plan_up`).

    Attributes:
        namespace: the nodes' namespace.
        specs: the :class:`NodeSpec` to start, their ``ros_args`` with the options applied.
        env: the environment of every process (:func:`private_environment`).
        emulator: the protocol of a board emulator to start first, or None.
        elsewhere: the system's nodes that --nodes leaves out (started on another host).
    """

    namespace: str
    specs: list
    env: dict
    emulator: str | None = None
    elsewhere: list = field(default_factory=list)


def plan_up(args, base_env=None):
    """The nodes of a `fish up` run and their parameters, from its parsed options (no
    process started, no ROS graph); raises :class:`SystemConfigError` on an option that cannot
    be run. ``base_env``: the environment to start from (default: this process's)."""
    namespace, specs = load_system(args.params or DEFAULT_SYSTEM, args.backend)
    _apply_camera(specs, getattr(args, 'camera', None))  # before --nodes and --set name it
    specs, elsewhere = _select_nodes(specs, args.nodes)
    specs = _leave_out(specs, getattr(args, 'without', None))
    _apply_sets(specs, args.set)
    _apply_real_time_factor(specs, getattr(args, 'real_time_factor', None))
    _apply_robot(specs, getattr(args, 'robot', None))
    _apply_foxglove(specs, getattr(args, 'foxglove', None), args.network)
    emulator = _apply_port(specs, args.port, args.protocol)
    env = private_environment(args.domain_id, args.network, base=base_env)
    return UpPlan(namespace, specs, env, emulator, elsewhere)


def _select_nodes(specs, nodes):
    """(the specs --nodes names, the names of the others); all of them without --nodes."""
    if not nodes:
        return specs, []
    wanted = [n.strip() for n in nodes.split(',') if n.strip()]
    unknown = set(wanted) - {s.name for s in specs}
    if unknown:
        raise SystemConfigError(
            f'--nodes names {sorted(unknown)}, not in this system '
            f'({", ".join(s.name for s in specs)})'
        )
    return [s for s in specs if s.name in wanted], [s.name for s in specs if s.name not in wanted]


def _leave_out(specs, nodes):
    """The specs but those --without names (not started anywhere, unlike --nodes)."""
    if not nodes:
        return specs
    unwanted = {n.strip() for n in nodes.split(',') if n.strip()}
    unknown = unwanted - {s.name for s in specs}
    if unknown:
        raise SystemConfigError(
            f'--without names {sorted(unknown)}, not in this system '
            f'({", ".join(s.name for s in specs)})'
        )
    return [s for s in specs if s.name not in unwanted]


def _apply_sets(specs, items):
    """--set NODE.PARAM=VALUE: a -p PARAM:=VALUE for that node."""
    for item in items:
        target, sep, value = item.partition('=')
        node, dot, param = target.partition('.')
        match = [s for s in specs if s.name == node]
        if not (sep and dot and match):
            raise SystemConfigError(
                f'--set takes NODE.PARAM=VALUE for a node of this system, received {item!r}'
            )
        match[0].ros_args += ['-p', f'{param}:={value}']


def _apply_real_time_factor(specs, rtf):
    """--real-time-factor: the sim publishes /clock at that rate; every node runs on it."""
    if rtf is None:
        return
    if not (math.isfinite(rtf) and 0 < rtf <= 100):
        raise SystemConfigError(f'--real-time-factor must be > 0 and <= 100, received {rtf}')
    if not any(s.name == 'sim' for s in specs):
        raise SystemConfigError(
            '--real-time-factor is for the sim backend (the sim publishes /clock)'
        )
    for s in specs:
        s.ros_args += (
            ['-p', f'real_time_factor:={float(rtf)!r}', '-p', 'publish_clock:=true']
            if s.name == 'sim'
            else ['-p', 'use_sim_time:=true']
        )


def _apply_robot(specs, name):
    """--robot: the same robot description for every node."""
    if not name:
        return
    from fish_msgs_py.robot import RobotError, load_robot

    try:
        robot = load_robot(name)
    except RobotError as exc:
        raise SystemConfigError(str(exc)) from None
    for s in specs:
        s.ros_args += ['-p', f'robot:={robot.source}']


def _apply_foxglove(specs, port, network):
    """--foxglove [PORT]: the bridge, a node like the others but not in system.yaml (on
    localhost unless --network)."""
    if port is None:
        return
    if not 0 <= port <= 65535:
        raise SystemConfigError(f'--foxglove takes a TCP port 0..65535, received {port}')
    specs.append(
        NodeSpec(
            'foxglove',
            None,
            ['-p', f'port:={port}', '-p', f'host:={"0.0.0.0" if network else "127.0.0.1"}'],
        )
    )


def _apply_camera(specs, source):
    """--camera SOURCE: fish-camera, a node like the others but not in system.yaml (the real
    fish's camera: the sim draws its own frames)."""
    if not source:
        return
    if any(s.name == 'sim' for s in specs):
        raise SystemConfigError(
            '--camera is for --backend hardware (with the sim, its virtual camera gives the '
            'frames)'
        )
    if "'" in source:
        raise SystemConfigError(f'--camera: a source with a quote is not taken: {source!r}')
    # quoted, so that an index (0) stays the text the node declares
    specs.append(NodeSpec('camera', CONFIG_DIR / 'camera.yaml', ['-p', f"source:='{source}'"]))


def _apply_port(specs, port, protocol):
    """--port and --protocol of the servo driver; returns the protocol of the board
    emulator to start (--port emulator), else None."""
    emulator = None
    if port:
        driver = [s for s in specs if s.name == 'servo_driver']
        if not driver:
            raise SystemConfigError('--port is for --backend hardware (the servo driver)')
        if port == 'emulator':
            emulator = protocol or _params_value(driver[0].params_file, 'protocol', 'maestro')
        else:
            driver[0].ros_args += ['-p', f'port:={port}']
    if protocol and not port:
        for s in specs:
            if s.name == 'servo_driver':
                s.ros_args += ['-p', f'protocol:={protocol}']
    return emulator


def check_startable(plan, record=None):
    """Raise :class:`SystemConfigError` unless every executable of ``plan`` is found (before any
    is started) and the bag directory ``record`` is new."""
    for module in [NODE_MODULES[s.name] for s in plan.specs] + (
        ['fish_servo_driver.emulator'] if plan.emulator else []
    ):
        try:
            find_executable(module, plan.env)
        except ExecutableNotFoundError as exc:
            raise SystemConfigError(str(exc)) from None
    if record and Path(record).exists():
        raise SystemConfigError(f'{record} exists already: give a new bag directory')


def up_main(args):
    """`fish up`."""
    try:
        plan = plan_up(args)
        check_startable(plan, args.record)
    except SystemConfigError as exc:
        print(f'fish up: {exc}', file=sys.stderr)
        return 2
    os.environ.update(plan.env)  # this process joins the same private graph
    orch = Orchestrator(
        plan.specs,
        plan.namespace,
        record=args.record,
        split_seconds=args.split_seconds,
        storage=args.storage,
        emulator=plan.emulator,
        env=plan.env,
        record_exclude=args.record_exclude,
    )
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return supervise(orch, plan, args, stop)


def supervise(orch, plan, args, stop):
    """Start ``orch``, wait until it is ready, then supervise it until ``stop`` is set,
    --duration has passed or it gave up; stop everything. Returns the exit status."""
    code = 0
    try:
        _log_start(orch, plan, args)
        orch.start()
        took = orch.wait_ready(args.ready_timeout, stop)
        if took is None:
            if not stop.is_set():
                _log_not_ready(orch, args.ready_timeout)
                code = EXIT_NOT_READY if not orch.gave_up else EXIT_GAVE_UP
        else:
            orch.log(
                f'[fish up] ready in {took:.1f} s: '
                + ', '.join(f'{m.name} (pid {m.proc.pid})' for m in orch.managed)
                + (f'; stopping after {args.duration:g} s' if args.duration else '; Ctrl-C stops')
            )
            code = _supervise_until(orch, stop, args.duration)
    except SystemConfigError as exc:
        orch.log(f'[fish up] ERROR: {exc}')
        code = 2
    finally:
        orch.log('[fish up] stopping')
        codes = orch.stop()
        left = orch.alive()
        orch.log(
            '[fish up] stopped: '
            + ', '.join(f'{k} exit {v}' for k, v in codes.items())
            + (f'; STILL RUNNING: {left}' if left else '')
        )
    return code


def _supervise_until(orch, stop, duration):
    """Respawn what dies until ``stop`` is set or ``duration`` s (None: no end) have passed;
    EXIT_GAVE_UP when the orchestrator gave up, else 0."""
    deadline = time.monotonic() + duration if duration else None
    while not stop.is_set():
        if deadline is not None and time.monotonic() >= deadline:
            break
        if not orch.supervise_once():
            return EXIT_GAVE_UP
        stop.wait(0.05)
    return 0


def _log_start(orch, plan, args):
    """The run's first lines: what starts where, and a warning of small UDP buffers."""
    orch.log(
        f'[fish up] starting {", ".join(s.name for s in plan.specs)} ({args.backend} '
        f'backend) in {plan.namespace}, robot {args.robot or "prototype"}, '
        f'ROS_DOMAIN_ID={plan.env["ROS_DOMAIN_ID"]}'
        + ('' if args.network else ', this host only')
        + (f', recording into {args.record}' if args.record else '')
    )
    if plan.elsewhere:
        orch.log(
            f'[fish up] --nodes: {", ".join(plan.elsewhere)} not started here (on another '
            'host, say); "ready" does not wait for them'
            + ('' if args.network else ' (and without --network this run cannot see other hosts)')
        )
    if args.network:
        limits = socket_buffer_limits()
        if limits is not None and min(limits) < UDP_BUFFER_BYTES:
            orch.log(
                f'[fish up] WARNING: net.core.rmem_max / wmem_max are {limits[0]} / '
                f'{limits[1]} bytes, below the {UDP_BUFFER_BYTES} the camera frames '
                'ask for: frames that cross to another host over UDP will be lost '
                '(sudo sysctl -w net.core.rmem_max=4194304 '
                'net.core.wmem_max=4194304)'
            )


def _log_not_ready(orch, timeout):
    """What is missing when the run is not ready in time."""
    missing = orch.expected_nodes() - orch.visible_nodes()
    unrecorded = orch.unrecorded_topics()
    compiling = sorted(orch.compiling)
    orch.log(
        f'[fish up] ERROR: not ready after {timeout:g} s; missing '
        f'{", ".join(sorted(missing)) or "no node"}'
        + (f', not yet recorded: {", ".join(sorted(unrecorded))}' if unrecorded else '')
        + (
            f'; {", ".join(compiling)} still compiling its numba kernels after '
            f'{COMPILE_WAIT_S:g} s (a busy machine? compile them first: python -m '
            'fish_dynamics_sim.dynamics_numba)'
            if compiling
            else ''
        )
        + ' (see the logs above)'
    )
