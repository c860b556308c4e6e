"""The board emulators behave as the boards' manuals say (bytes typed in from them)."""

import os
import time

import pytest
import serial

from fish_servo_driver.emulator import MaestroBoard, PtyEmulator, Ssc32Board


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_maestro_takes_targets_and_answers_positions_low_byte_first():
    board = MaestroBoard()
    assert board.feed(bytes([0x84, 0x02, 0x70, 0x2E])) == b''  # 1500 us on channel 2
    assert board.feed(bytes([0x90, 0x02])) == bytes([0x70, 0x17])
    assert board.commands('target')[0].value == 6000


def test_maestro_clamps_targets_to_its_channel_limits():
    board = MaestroBoard(min_us=992.0, max_us=2000.0)  # the board's factory settings
    board.feed(bytes([0x84, 0x00, 0x00, 0x7F]))  # 16256 quarter-us, far beyond
    assert board.target[0] == 8000


def test_maestro_moves_at_its_speed_limit():
    clock = Clock()
    board = MaestroBoard(clock=clock)
    board.feed(bytes([0x84, 0x00, 0x70, 0x2E]))  # 6000
    board.feed(bytes([0x87, 0x00, 0x0C, 0x01]))  # speed 140 = 0.25 us * 140 per 10 ms
    board.feed(bytes([0x84, 0x00, 0x40, 0x3E]))  # 8000
    clock.t = 0.1  # 10 periods of 10 ms: 1400 quarter-us
    value = int.from_bytes(board.feed(bytes([0x90, 0x00])), 'little')
    assert value == 6000 + 1400


def test_maestro_flags_a_protocol_error_and_clears_it_when_read():
    board = MaestroBoard()
    board.feed(bytes([0x84, 0x00, 0x70]))  # truncated ...
    board.feed(bytes([0x90, 0x00]))  # ... and a command byte where data was expected
    assert board.feed(bytes([0xA1])) == bytes([0x10, 0x00])  # bit 4: serial protocol error
    assert board.feed(bytes([0xA1])) == bytes([0x00, 0x00])
    board.feed(bytes([0x84, 30, 0x70, 0x2E]))  # channel 30 on a 24-channel board
    assert board.feed(bytes([0xA1])) == bytes([0x10, 0x00])


def test_maestro_pololu_protocol_answers_only_its_device_number():
    board = MaestroBoard(device_number=12)
    board.feed(bytes([0xAA, 0x0B, 0x04, 0x01, 0x70, 0x2E]))  # for device 11
    assert board.target[1] == 0
    board.feed(bytes([0xAA, 0x0C, 0x04, 0x01, 0x70, 0x2E]))
    assert board.target[1] == 6000
    assert board.feed(bytes([0xAA, 0x0C, 0x10, 0x01])) == bytes([0x70, 0x17])


def test_maestro_target_zero_and_go_home_stop_the_pulses():
    board = MaestroBoard()
    board.feed(bytes([0x84, 0x00, 0x70, 0x2E, 0x84, 0x01, 0x70, 0x2E]))
    board.feed(bytes([0x84, 0x00, 0x00, 0x00]))
    assert board.feed(bytes([0x90, 0x00])) == b'\x00\x00'
    board.feed(bytes([0xA2]))
    assert board.target[1] == 0


def test_ssc32_group_move_arrives_together_after_its_time():
    clock = Clock()
    board = Ssc32Board(clock=clock)
    board.feed(b'#0P1000#1P2000\r')
    board.feed(b'#0 P2000 #1 P1000 T1000\r')
    clock.t = 0.5
    assert board.feed(b'QP0 QP1\r') == bytes([150, 150])  # half way: 1500 us each
    assert board.feed(b'Q\r') == b'+'
    clock.t = 1.0
    assert board.feed(b'QP0QP1\r') == bytes([200, 100])
    assert board.feed(b'Q\r') == b'.'


def test_ssc32_ignores_lines_it_cannot_take_as_the_board_does():
    board = Ssc32Board()
    board.feed(b'#0P1500\r')
    for bad in (b'#0P2600\r', b'#0X1500\r', b'#40P1500\r', b'\xff\xfe\r', b'#0P1600 banana\r'):
        assert board.feed(bad) == b''
    assert board.pulse[0] == 1500.0 and board.rejected == 5
    board.feed(b'#0L\r')
    assert board.pulse[0] == 0.0 and board.commands('off')
    assert board.feed(b'VER\r').startswith(b'SSC32')


def test_pty_emulator_serves_a_real_serial_port_and_records_arrival_times(tmp_path):
    link = tmp_path / 'board'
    with PtyEmulator(MaestroBoard(), link=str(link)) as emu:
        assert os.path.realpath(link).startswith('/dev/pts/')
        with serial.Serial(str(link), 115200, timeout=0.5) as port:
            before = time.monotonic()
            port.write(bytes([0x84, 0x03, 0x70, 0x2E, 0x90, 0x03]))
            assert port.read(2) == bytes([0x70, 0x17])
        (target,) = emu.board.commands('target')
        assert target.channel == 3 and before <= target.time <= time.monotonic()


def test_unplugging_closes_the_port_and_replugging_restores_the_same_path(tmp_path):
    link = tmp_path / 'board'
    with PtyEmulator(Ssc32Board(), link=str(link)) as emu:
        port = serial.Serial(str(link), 115200, timeout=0.2)
        emu.unplug(reconnect_after=0.3)
        assert not os.path.exists(link)
        with pytest.raises(serial.SerialException):
            port.write(b'Q\r')
            port.read(1)
        port.close()
        deadline = time.monotonic() + 30  # generous: only keeps a broken replug from hanging
        while not os.path.exists(link) and time.monotonic() < deadline:
            time.sleep(0.01)
        # read(1) returns as soon as the byte is in: the timeout only keeps it from hanging
        with serial.Serial(str(link), 115200, timeout=10) as port:
            port.write(b'Q\r')
            assert port.read(1) == b'.'


def test_ssc32_speed_ramps_the_output_and_a_bare_move_jumps():
    clock = Clock()
    board = Ssc32Board(clock=clock)
    board.feed(b'#0P1000#1P1000\r')
    board.feed(b'#0P2000S1000#1P1200S1000\r')  # a group: both arrive after 1000 us / 1000 us/s
    clock.t = 0.25
    assert board.output(0) == 1250.0 and board.output(1) == 1050.0
    assert board.feed(b'Q\r') == b'+'
    clock.t = 1.0
    assert (board.output(0), board.output(1)) == (2000.0, 1200.0)
    board.feed(b'#0P1000\r')  # no S, no T: the board jumps
    assert board.output(0) == 1000.0
    (move,) = [r for r in board.commands('pulse') if r.channel == 0 and r.speed == 1000.0]
    assert move.value == 2000.0


def test_ssc32_takes_the_longer_of_time_and_speed():
    clock = Clock()
    board = Ssc32Board(clock=clock)
    board.feed(b'#0P1000\r')
    board.feed(b'#0P1500S1000T200\r')  # 0.5 s by speed, 0.2 s by time: 0.5 s
    clock.t = 0.2
    assert board.output(0) == pytest.approx(1200.0)
    board.feed(b'#0P0\r')  # pulse width 0: no pulses
    assert board.output(0) == 0.0 and board.commands('off')


def test_maestro_output_follows_its_speed_limit_between_commands():
    clock = Clock()
    board = MaestroBoard(clock=clock)
    board.feed(bytes([0x84, 0x00, 0x70, 0x2E]))  # 1500 us: the first target jumps
    board.feed(bytes([0x87, 0x00, 0x28, 0x00]))  # speed 40: 0.25 us * 40 per 10 ms = 1000 us/s
    board.feed(bytes([0x84, 0x00, 0x40, 0x3E]))  # 2000 us
    clock.t = 0.1
    assert board.output(0) == pytest.approx(1600.0)
    clock.t = 1.0
    assert board.output(0) == 2000.0
