"""Stopping a started program stops the children it started too (its process group).

The sim compiles its numba kernels in a child process of its own on a first start; stopping
`fish up` then must not leave that child running. A fake program here starts a grandchild
and both are asserted gone by pid, with no ROS graph.
"""

import contextlib
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from fish_bringup.processes import start_module, stop_all

# The fake node: starts a grandchild (ignoring SIGINT when told, as a busy child may), waits
# until the grandchild has set its handlers, prints the grandchild's pid, then sleeps.
PARENT = textwrap.dedent("""
    import subprocess, sys, time
    child = subprocess.Popen([sys.executable, '-c', sys.argv[1]], stdout=subprocess.PIPE)
    child.stdout.readline()
    print(child.pid, flush=True)
    time.sleep(600)
""")
GRANDCHILD = textwrap.dedent("""
    import signal, time
    if {ignore_sigint}:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    print('ready', flush=True)
    time.sleep(600)
""")


def _running(pid):
    """True while ``pid`` is a process that is not a zombie."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            state = f.read().rpartition(')')[2].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != 'Z'


def _gone(pid, deadline_s=60.0):
    """Wait (generously) for ``pid`` to be gone; True once it is."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        if not _running(pid):
            return True
        time.sleep(0.05)
    return False


@pytest.fixture
def fake_node(tmp_path, monkeypatch):
    (tmp_path / 'fake_node_with_child.py').write_text(PARENT)
    monkeypatch.setenv('PYTHONPATH', str(tmp_path))
    started = []

    def start(ignore_sigint):
        proc = start_module(
            'fake_node_with_child',
            [GRANDCHILD.format(ignore_sigint=ignore_sigint)],
            stdout=subprocess.PIPE,
        )
        started.append(proc)
        grandchild = int(proc.stdout.readline())
        return proc, grandchild

    yield start
    for proc in started:  # whatever a failed test left behind
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='reads /proc')
@pytest.mark.parametrize('ignore_sigint', [False, True])
def test_stop_all_stops_the_grandchild_too(fake_node, ignore_sigint):
    proc, grandchild = fake_node(ignore_sigint)
    assert _running(proc.pid) and _running(grandchild)
    codes = stop_all([proc], timeout=5.0, term_timeout=5.0)
    assert codes[0] is not None
    assert _gone(grandchild), f'the grandchild {grandchild} still runs'


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='reads /proc')
def test_a_leader_found_dead_has_what_is_left_of_its_group_ended(fake_node):
    from fish_bringup.processes import end_group

    proc, grandchild = fake_node(True)
    os.kill(proc.pid, signal.SIGKILL)  # the node dies; its child lives on in its group
    proc.wait()
    assert _running(grandchild)
    end_group(proc)  # as the orchestrator does on finding it dead
    assert _gone(grandchild), f'the grandchild {grandchild} still runs'


def test_stop_all_passes_over_a_process_reaped_before_it(monkeypatch):
    # its id may belong to another process's group by now: no signal may go to that group
    proc = subprocess.Popen([sys.executable, '-c', 'pass'], start_new_session=True)
    assert proc.wait(60) == 0
    signalled = []
    monkeypatch.setattr(os, 'killpg', lambda pid, sig: signalled.append((pid, sig)))
    assert stop_all([proc]) == [0]
    assert signalled == []
