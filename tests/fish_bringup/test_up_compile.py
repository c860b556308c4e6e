"""`fish up` on a first start: it waits for the sim's compile of its numba kernels and says
so. No process and no ROS graph: the graph is faked and the clock is the test's own."""

import threading

from fish_bringup import orchestrator
from fish_bringup.orchestrator import COMPILE_WAIT_S, PROGRESS_EVERY_S, Orchestrator
from fish_dynamics_sim import dynamics_numba as D


class FakeClock:
    """A clock that moves on by ``step`` s each time it is read."""

    def __init__(self, step=1.0):
        self.now, self.step = 0.0, step

    def __call__(self):
        self.now += self.step
        return self.now


def quiet_orchestrator(lines, clock):
    orch = Orchestrator([], log=lines.append)
    orch.clock = clock
    orch.supervise_once = lambda: True
    orch.expected_nodes = lambda: {'/fish/sim'}
    return orch


def test_the_orchestrator_reads_the_lines_the_sim_writes():
    assert orchestrator._COMPILING == D.COMPILING_NOTICE
    assert orchestrator._COMPILED == D.COMPILED_NOTICE
    assert D.compiling_notice('serial').startswith(D.COMPILING_NOTICE)
    assert f'about {D.COMPILE_S["serial"]} s' in D.compiling_notice('serial')


def test_a_compile_notice_holds_the_wait_open_until_the_compile_ends():
    lines = []
    orch = quiet_orchestrator(lines, FakeClock())
    assert orch.ready_deadline(100.0, 30.0) == 130.0
    compiling = '[sim] [INFO] [12.5] [fish.sim]: ' + D.compiling_notice('serial')
    orch._watch('sim', compiling)
    began = orch.compiling['sim']
    assert orch.ready_deadline(began - 5.0, 30.0) == began + COMPILE_WAIT_S
    compiled = f'[sim] [INFO] [40.1] [fish.sim]: {D.COMPILED_NOTICE} (serial loop) in 27 s'
    orch._watch('sim', compiled)
    assert orch.compiling == {}
    assert orch.compiled_at > began
    assert orch.ready_deadline(began - 5.0, 30.0) == orch.compiled_at + 30.0
    assert lines == [compiling, compiled]  # forwarded as they came


def test_wait_ready_waits_out_a_compile_longer_than_its_timeout_and_says_so():
    lines = []
    clock = FakeClock()
    orch = quiet_orchestrator(lines, clock)

    def visible():  # the sim: compiles from 3 s to 90 s of the clock, in the graph at 95 s
        if clock.now >= 3.0 and not orch.compiling and orch.compiled_at is None:
            orch._watch('sim', '[sim] ' + D.compiling_notice('serial'))
        if clock.now >= 90.0 and orch.compiling:
            orch._watch('sim', f'[sim] {D.COMPILED_NOTICE} (serial loop) in 87 s')
        return {'/fish/sim'} if clock.now >= 95.0 else set()

    orch.visible_nodes = visible
    took = orch.wait_ready(timeout=30.0)
    assert took is not None and took >= 90.0
    progress = [line for line in lines if line.startswith('[fish up] not ready yet')]
    assert len(progress) >= (90.0 - 3.0) // PROGRESS_EVERY_S - 1
    assert all(
        '/fish/sim missing' in line and 'sim has compiled its numba kernels for' in line
        for line in progress
    )


def test_wait_ready_ends_on_stop_while_the_sim_compiles():
    lines = []
    clock = FakeClock()
    orch = quiet_orchestrator(lines, clock)
    stop = threading.Event()

    def visible():
        if not orch.compiling and orch.compiled_at is None:
            orch._watch('sim', '[sim] ' + D.compiling_notice('serial'))
        if clock.now >= 12.0:
            stop.set()  # Ctrl-C
        return set()

    orch.visible_nodes = visible
    assert orch.wait_ready(timeout=30.0, stop=stop) is None
    assert clock.now < 30.0


def test_the_progress_line_survives_the_compile_ending_as_it_is_written():
    # the log thread deletes the entry when the sim says it compiled; the wait's own thread
    # may be between its check and its line: the line then says only what is missing
    lines = []
    orch = quiet_orchestrator(lines, FakeClock())
    orch._watch('sim', '[sim] ' + D.compiling_notice('serial'))
    assert 'compiled its numba kernels' in orch.compile_progress(10.0, ['/fish/sim'])
    orch._watch('sim', f'[sim] {D.COMPILED_NOTICE} (serial loop) in 27 s')
    line = orch.compile_progress(11.0, ['/fish/sim'])
    assert line == '[fish up] not ready yet (/fish/sim missing)'
