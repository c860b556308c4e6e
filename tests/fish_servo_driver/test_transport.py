"""The serial link: queries, reconnects, garbage, busy ports, file-like ports."""

import os
import time

import pytest

from fish_servo_driver.emulator import Faults, MaestroBoard, PtyEmulator, Ssc32Board
from fish_servo_driver.protocols import make_protocol
from fish_servo_driver.transport import SerialLink

CHANNELS = [0, 1, 2, 3, 4]


#: How long a wait may take before the test fails: generous (a loaded two-core CI machine
#: stretches every step); the condition, not the time, is what is asserted.
DEADLINE_S = 30.0


def wait_for(predicate, timeout, what):
    timeout = max(timeout, DEADLINE_S)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return time.monotonic()
        time.sleep(0.001)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


class BoardPort:
    """A file-like port: what is written goes to a board, its replies come back."""

    def __init__(self, board):
        self.board, self.pending = board, b''

    def write(self, data):
        self.pending += self.board.feed(data)
        return len(data)

    def read(self, n):
        out, self.pending = self.pending[:n], self.pending[n:]
        return out


@pytest.fixture
def maestro_pty(tmp_path):
    emu = PtyEmulator(MaestroBoard(), link=str(tmp_path / 'maestro')).start()
    yield emu
    emu.stop()


def test_frames_reach_the_board_and_positions_come_back(maestro_pty):
    p = make_protocol('maestro')
    results = []
    link = SerialLink(maestro_pty.path, on_result=lambda w, v, t: results.append((w, v)))
    link.add_query(p.position_query(CHANNELS), 0.02)
    link.start()
    try:
        wait_for(lambda: link.connected, 2, 'the link')
        link.send(p.set_targets({0: 1600.0, 4: 1400.25}), tag=time.monotonic())
        wait_for(
            lambda: any(w == 'positions' and v[0] == 1600.0 for w, v in results),
            2,
            'the read-back of the new target',
        )
        assert results[-1][1][4] == 1400.25
        assert link.status()['latency_target_to_write'].startswith('median')
    finally:
        link.stop()


def test_a_file_like_port_works_without_a_device():
    board = Ssc32Board()
    p = make_protocol('ssc32')
    link = SerialLink(BoardPort(board))
    link.add_query(p.position_query(CHANNELS), 0.01)
    link.start()
    try:
        link.send(p.set_targets({1: 1700.0}))
        wait_for(
            lambda: link.results.get('positions', ({},))[0].get(1) == 1700.0,
            2,
            'a position through the file-like port',
        )
    finally:
        link.stop()


def test_unplug_is_reported_at_once_and_the_link_comes_back_at_the_same_path(maestro_pty):
    p = make_protocol('maestro')
    link = SerialLink(maestro_pty.path, reconnect_max=0.5)
    link.add_query(p.position_query(CHANNELS), 0.02)
    link.start()
    try:
        wait_for(lambda: link.connected, 2, 'the link')
        maestro_pty.unplug(reconnect_after=1.0)
        # lost, then connected again after the replug (counted below); how fast is a figure
        # of benchmarks/bench_servo.py, not a bound here
        wait_for(lambda: link.state == 'lost', 1, 'the loss')
        wait_for(lambda: maestro_pty.plugged, 3, 'the replug')
        wait_for(lambda: link.connected, 3, 'the reconnect')
        before = len(maestro_pty.board.commands('target'))
        link.send(p.set_targets({2: 1555.0}))
        wait_for(
            lambda: len(maestro_pty.board.commands('target')) > before,
            1,
            'a frame after the reconnect',
        )
        assert link.losses == 1 and link.connects == 2
    finally:
        link.stop()


def test_a_missing_port_is_retried_until_it_appears(tmp_path):
    path = str(tmp_path / 'later')
    link = SerialLink(path, reconnect_max=0.1).start()
    try:
        wait_for(lambda: link.open_failures >= 3, 2, 'retries')
        assert link.state == 'connecting' and 'No such file' in link.last_error
        with PtyEmulator(MaestroBoard(), link=path):
            wait_for(lambda: link.connected, 2, 'the late port')
    finally:
        link.stop()


def test_a_port_held_by_another_driver_is_busy(maestro_pty):
    first = SerialLink(maestro_pty.path).start()
    try:
        wait_for(lambda: first.connected, 2, 'the first link')
        second = SerialLink(maestro_pty.path, reconnect_max=0.1).start()
        try:
            wait_for(lambda: second.open_failures >= 2, 2, 'the busy port refusals')
            assert not second.connected and 'lock' in second.last_error.lower()
        finally:
            second.stop()
    finally:
        first.stop()


def test_garbled_replies_are_counted_and_the_link_carries_on(tmp_path):
    emu = PtyEmulator(
        Ssc32Board(),
        link=str(tmp_path / 'noisy'),
        faults=Faults(garble_tx=0.3, drop_tx=0.05),
        seed=1,
    ).start()
    p = make_protocol('ssc32')
    link = SerialLink(emu.path, reply_timeout=0.02, link_timeout=1.0)
    link.add_query(p.position_query(CHANNELS), 0.005)
    link.start()
    try:
        link.send(p.set_targets({ch: 1500.0 for ch in CHANNELS}))
        wait_for(lambda: link.protocol_errors >= 20, 5, 'protocol errors')
        assert link.thread_alive()
        assert 'positions' in link.results  # some replies still get through
        assert link.last_protocol_error.startswith('positions:')
    finally:
        link.stop()
        emu.stop()


def test_a_silent_board_trips_the_watchdog(tmp_path):
    master, slave = os.openpty()  # a port nobody answers on
    try:
        link = SerialLink(os.ttyname(slave), reply_timeout=0.02, link_timeout=0.2)
        link.add_query(make_protocol('maestro').error_query(), 0.05)
        link.start()
        try:
            wait_for(lambda: link.losses >= 1, 2, 'the watchdog')
            assert 'no good reply for 0.2 s' in link.last_error
        finally:
            link.stop()
    finally:
        os.close(master)
        os.close(slave)
