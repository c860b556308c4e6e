"""The orchestrator's answer to a process that exits, as each process's RestartPolicy says:
respawn (the cpg with its last gait), a new part directory (the recorder), stop at once
(the recorder that could not write: with the e-stop; the board emulator), give up after
max_restarts. Real short-lived processes, no ROS graph."""

import subprocess
import sys

from fish_bringup.bag_record_play import EXIT_WRITE_FAILED
from fish_bringup.orchestrator import Managed, Orchestrator, RestartPolicy


def exits_with(code):
    """A start function whose process exits with ``code`` at once; it records its extras."""
    calls = []

    def start(extra):
        calls.append(list(extra))
        proc = subprocess.Popen(
            [sys.executable, '-c', f'import sys; sys.exit({code})'], start_new_session=True
        )
        proc.wait(30)
        return proc

    start.calls = calls
    return start


def orchestrator(*managed, max_restarts=5):
    lines = []
    orch = Orchestrator([], log=lines.append, max_restarts=max_restarts)
    orch.estops = []
    orch.engage_estop = lambda: orch.estops.append(True)
    for m in managed:
        m.start()
        orch.managed.append(m)
    return orch, lines


def test_a_node_respawns_with_the_arguments_its_policy_gives():
    start = exits_with(1)
    cpg = Managed('cpg', start, policy=RestartPolicy(arguments=lambda: ['-p', 'frequency:=2.0']))
    orch, lines = orchestrator(cpg)
    assert orch.supervise_once() and orch.gave_up is None
    assert start.calls == [[], ['-p', 'frequency:=2.0']] and cpg.starts == 2
    assert lines == ['[fish up] cpg exited with 1: restarting (1 of at most 5 in 60 s)']


def test_a_node_that_keeps_dying_is_given_up_after_max_restarts():
    start = exits_with(1)
    orch, lines = orchestrator(Managed('tracker', start), max_restarts=2)
    assert orch.supervise_once() and orch.supervise_once()
    assert not orch.supervise_once()
    assert len(start.calls) == 3
    assert orch.gave_up == (
        'tracker exited with 1 and was restarted 2 times in the last 60 s: giving up'
    )
    assert lines[-1].startswith('[fish up] ERROR: tracker exited with 1 and was restarted 2')


def test_a_fatal_exit_engages_the_estop_and_stops_without_a_respawn():
    start = exits_with(EXIT_WRITE_FAILED)
    bag = Managed(
        'bag',
        start,
        is_node=False,
        policy=RestartPolicy(fatal={EXIT_WRITE_FAILED: 'disk full'}, estop_on_fatal=True),
    )
    orch, lines = orchestrator(bag)
    assert not orch.supervise_once()
    assert orch.gave_up == 'disk full' and orch.estops == [True] and len(start.calls) == 1
    assert lines == [
        '[fish up] ERROR: disk full; engaging the e-stop (the fish holds neutral) and '
        'stopping everything'
    ]


def test_another_exit_of_the_recorder_restarts_it_with_its_next_start():
    first, later = exits_with(1), exits_with(0)
    parts = []

    def next_start(n):
        parts.append(n)
        return later

    bag = Managed(
        'bag',
        first,
        is_node=False,
        policy=RestartPolicy(
            fatal={EXIT_WRITE_FAILED: 'disk full'}, next_start=next_start, on_respawn='new part'
        ),
    )
    orch, lines = orchestrator(bag)
    assert orch.supervise_once()
    assert parts == [1] and len(first.calls) == 1 and len(later.calls) == 1
    assert lines[-1] == '[fish up] new part' and orch.estops == []


def test_a_process_that_is_not_respawned_stops_everything_when_it_exits():
    start = exits_with(0)
    orch, lines = orchestrator(
        Managed('emulator', start, is_node=False, policy=RestartPolicy(respawn=False))
    )
    assert not orch.supervise_once()
    assert orch.gave_up == 'emulator exited with 0' and len(start.calls) == 1
    assert lines == ['[fish up] ERROR: emulator exited with 0; stopping everything']


def test_the_recorders_policy_in_a_recording_run():
    orch = Orchestrator([], record='/tmp/never-started', log=lambda line: None)
    orch._spawn = lambda name, module, args, prefix: (name, args)
    orch.start()
    (bag,) = orch.managed
    assert bag.policy.fatal.keys() == {EXIT_WRITE_FAILED} and bag.policy.estop_on_fatal
    assert bag.policy.next_start(2)([])[1][2] == '/tmp/never-started.restart2'
