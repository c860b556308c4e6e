"""`fish up`'s options turned into a plan (which nodes, with which parameters) and its
supervision loop, with no process started and no ROS graph."""

import threading
from types import SimpleNamespace

import pytest

from fish_bringup.cli import build_parser
from fish_bringup.orchestrator import (
    EXIT_GAVE_UP,
    EXIT_NOT_READY,
    SystemConfigError,
    UpPlan,
    check_startable,
    plan_up,
    supervise,
)
from fish_msgs_py.robot import load_robot


def plan(*options, env=None):
    return plan_up(build_parser().parse_args(['up', *options]), base_env=env or {})


def args_of(result):
    return {s.name: s.ros_args for s in result.specs}


def test_the_default_plan_is_the_sim_system_on_this_host_in_domain_0():
    result = plan()
    assert isinstance(result, UpPlan)
    assert result.namespace == '/fish'
    assert [s.name for s in result.specs] == ['cpg', 'tracker', 'pilot', 'sim', 'sim_camera']
    assert all(s.params_file.exists() for s in result.specs)
    assert args_of(result) == {'cpg': [], 'tracker': [], 'pilot': [], 'sim': [], 'sim_camera': []}
    assert result.emulator is None and result.elsewhere == []
    assert result.env['ROS_DOMAIN_ID'] == '0'
    assert result.env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_domain_id_and_network_set_the_environment_of_the_run():
    result = plan('--domain-id', '7', '--network', env={'ROS_DOMAIN_ID': '3'})
    assert result.env['ROS_DOMAIN_ID'] == '7'
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in result.env
    assert plan(env={'ROS_DOMAIN_ID': '3'}).env['ROS_DOMAIN_ID'] == '3'
    with pytest.raises(SystemConfigError, match='--domain-id must be 0..232, received 300'):
        plan('--domain-id', '300')


def test_nodes_keeps_the_named_nodes_and_names_the_others():
    result = plan('--nodes', 'tracker, cpg')
    assert [s.name for s in result.specs] == ['cpg', 'tracker']
    assert result.elsewhere == ['pilot', 'sim', 'sim_camera']
    with pytest.raises(
        SystemConfigError,
        match=r"--nodes names \['camera'\], not in this system "
        r'\(cpg, tracker, pilot, sim, sim_camera\)',
    ):
        plan('--nodes', 'cpg,camera')


def test_without_leaves_nodes_out_and_names_none_elsewhere():
    result = plan('--without', 'sim_camera, pilot')
    assert [s.name for s in result.specs] == ['cpg', 'tracker', 'sim']
    assert result.elsewhere == []
    with pytest.raises(SystemConfigError, match=r"--without names \['camera'\], not in"):
        plan('--without', 'camera')


def test_set_gives_one_node_a_parameter():
    result = plan('--set', 'sim_camera.camera_rate=15.0', '--set', 'cpg.frequency=2')
    assert args_of(result) == {
        'cpg': ['-p', 'frequency:=2'],
        'tracker': [],
        'pilot': [],
        'sim': [],
        'sim_camera': ['-p', 'camera_rate:=15.0'],
    }
    for bad in ('sim=1', 'camera.rate=1', 'sim.rate'):
        with pytest.raises(
            SystemConfigError,
            match=f"--set takes NODE.PARAM=VALUE for a node of this system, received '{bad}'",
        ):
            plan('--set', bad)


def test_real_time_factor_puts_every_node_on_the_sims_clock():
    result = plan('--real-time-factor', '5')
    assert args_of(result)['sim'] == ['-p', 'real_time_factor:=5.0', '-p', 'publish_clock:=true']
    for name in ('cpg', 'tracker', 'pilot', 'sim_camera'):
        assert args_of(result)[name] == ['-p', 'use_sim_time:=true']
    with pytest.raises(SystemConfigError, match='must be > 0 and <= 100, received 0.0'):
        plan('--real-time-factor', '0')
    with pytest.raises(SystemConfigError, match='--real-time-factor is for the sim backend'):
        plan('--real-time-factor', '2', '--backend', 'hardware')


def test_robot_gives_every_node_the_same_description():
    result = plan('--robot', 'eel')
    source = load_robot('eel').source
    assert all(s.ros_args == ['-p', f'robot:={source}'] for s in result.specs)
    with pytest.raises(SystemConfigError):
        plan('--robot', 'no_such_robot')


def test_port_and_protocol_go_to_the_servo_driver():
    result = plan('--backend', 'hardware', '--port', '/dev/ttyACM0', '--protocol', 'ssc32')
    assert [s.name for s in result.specs] == ['cpg', 'tracker', 'pilot', 'servo_driver']
    assert args_of(result)['servo_driver'] == ['-p', 'port:=/dev/ttyACM0']
    assert result.emulator is None
    result = plan('--backend', 'hardware', '--protocol', 'ssc32')
    assert args_of(result)['servo_driver'] == ['-p', 'protocol:=ssc32']
    with pytest.raises(SystemConfigError, match=r'--port is for --backend hardware'):
        plan('--port', 'emulator')


def test_port_emulator_starts_an_emulator_of_the_params_files_protocol():
    result = plan('--backend', 'hardware', '--port', 'emulator')
    assert result.emulator == 'maestro'  # servo_driver.yaml's
    assert args_of(result)['servo_driver'] == []  # the emulator's link is added at its start
    result = plan('--backend', 'hardware', '--port', 'emulator', '--protocol', 'ssc32')
    assert result.emulator == 'ssc32' and args_of(result)['servo_driver'] == []


def test_a_missing_system_description_is_refused(tmp_path):
    with pytest.raises(SystemConfigError, match='No such file'):
        plan('--params', str(tmp_path / 'none.yaml'))


def test_an_existing_bag_directory_is_refused_before_anything_starts(tmp_path):
    with pytest.raises(SystemConfigError, match='exists already: give a new bag directory'):
        check_startable(UpPlan('/fish', [], {}), str(tmp_path))


class FakeOrchestrator:
    """What :func:`supervise` uses of an Orchestrator, with no process behind it."""

    def __init__(self, ready_after=0.5, gives_up_after=None):
        self.lines, self.ready_after, self.gives_up_after = [], ready_after, gives_up_after
        self.gave_up, self.rounds = None, 0
        self.managed = [SimpleNamespace(name='cpg', proc=SimpleNamespace(pid=42))]
        self.compiling = {}  # no node is compiling

    def log(self, line):
        self.lines.append(line)

    def start(self):
        self.lines.append('started')

    def wait_ready(self, timeout, stop=None):
        return self.ready_after

    def supervise_once(self):
        self.rounds += 1
        return self.gives_up_after is None or self.rounds < self.gives_up_after

    def expected_nodes(self):
        return {'/fish/cpg', '/fish/sim'}

    def visible_nodes(self):
        return {'/fish/cpg'}

    def unrecorded_topics(self):
        return set()

    def stop(self):
        return {'cpg': 0}

    def alive(self):
        return []


def run_args(**options):
    return SimpleNamespace(
        **{
            'ready_timeout': 30.0,
            'duration': None,
            'backend': 'sim',
            'robot': None,
            'network': False,
            'record': None,
            **options,
        }
    )


def test_supervise_runs_until_the_orchestrator_gives_up_then_stops_everything():
    orch = FakeOrchestrator(gives_up_after=3)
    code = supervise(orch, plan(), run_args(), threading.Event())
    assert code == EXIT_GAVE_UP and orch.rounds == 3
    assert orch.lines[0].startswith(
        '[fish up] starting cpg, tracker, pilot, sim, sim_camera (sim backend) '
        'in /fish, robot prototype, ROS_DOMAIN_ID=0, this host only'
    )
    assert orch.lines[1] == 'started'
    assert orch.lines[2] == '[fish up] ready in 0.5 s: cpg (pid 42); Ctrl-C stops'
    assert orch.lines[-2:] == ['[fish up] stopping', '[fish up] stopped: cpg exit 0']


def test_supervise_stops_after_the_duration_with_status_0():
    orch = FakeOrchestrator()
    assert supervise(orch, plan(), run_args(duration=0.2), threading.Event()) == 0
    assert orch.lines[2].endswith('; stopping after 0.2 s') and orch.rounds >= 1


def test_supervise_says_what_is_missing_when_not_ready():
    orch = FakeOrchestrator(ready_after=None)
    assert supervise(orch, plan(), run_args(ready_timeout=2.0), threading.Event()) == (
        EXIT_NOT_READY
    )
    assert '[fish up] ERROR: not ready after 2 s; missing /fish/sim (see the logs above)' in (
        orch.lines
    )


def test_camera_starts_fish_camera_on_the_source_with_the_hardware_backend():
    result = plan('--backend', 'hardware', '--camera', '/dev/video0')
    assert [s.name for s in result.specs] == ['cpg', 'tracker', 'pilot', 'servo_driver', 'camera']
    camera = result.specs[-1]
    # quoted: an index such as 0 stays the text parameter the node declares
    assert camera.ros_args == ['-p', "source:='/dev/video0'"]
    assert camera.params_file.name == 'camera.yaml' and camera.params_file.exists()
    assert args_of(plan('--backend', 'hardware', '--camera', '0'))['camera'] == [
        '-p',
        "source:='0'",
    ]
    with pytest.raises(SystemConfigError, match=r'--camera is for --backend hardware'):
        plan('--camera', '/dev/video0')
    # --set and --nodes name it like the others
    result = plan('--backend', 'hardware', '--camera', '0', '--set', 'camera.width=1280')
    assert args_of(result)['camera'] == ['-p', "source:='0'", '-p', 'width:=1280']
    result = plan('--backend', 'hardware', '--camera', '0', '--nodes', 'camera,tracker')
    assert [s.name for s in result.specs] == ['tracker', 'camera']
