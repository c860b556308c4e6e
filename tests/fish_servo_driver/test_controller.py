"""The driver's safety logic, driven with explicit timestamps (no ROS, no serial)."""

import numpy as np
import pytest

from fish_servo_driver.calibration import Calibration, JointCalibration
from fish_servo_driver.controller import ServoController
from fish_servo_driver.emulator import MaestroBoard, Ssc32Board
from fish_servo_driver.errors import ServoError
from fish_servo_driver.protocols import make_protocol

US_PER_RAD = 500.0


def calibration(n=3, max_speed=10.0):
    return Calibration({f'joint_{i + 1}': JointCalibration(
        channel=i, neutral_us=1500.0 + 10 * i, us_per_rad=US_PER_RAD, min_rad=-1.0,
        max_rad=1.0, max_speed_rad_s=max_speed) for i in range(n)})


def controller(protocol='maestro', max_speed=10.0, **kwargs):
    return ServoController(calibration(max_speed=max_speed), make_protocol(protocol), **kwargs)


def board_for(protocol):
    return Ssc32Board() if protocol == 'ssc32' else MaestroBoard()


def pulses_on(board):
    """The commanded pulse of channels 0-2 in us, from the board's own state."""
    if isinstance(board, MaestroBoard):
        return [board.target[ch] / 4.0 for ch in range(3)]
    return [board.pulse[ch] for ch in range(3)]


@pytest.mark.parametrize('protocol', ['maestro', 'maestro_pololu', 'ssc32'])
def test_frames_set_the_calibrated_pulses_on_the_board(protocol):
    c, board = controller(protocol), board_for(protocol)
    c.on_targets([0.1, -0.05, 0.02], timestamp=0.0)
    board.feed(c.poll(0.0))
    # neutral 1500/1510/1520 us + 500 us/rad * angle
    expected = [1550.0, 1485.0, 1530.0]
    tol = 0.25 if protocol != 'ssc32' else 1.0
    np.testing.assert_allclose(pulses_on(board), expected, atol=tol)


def test_nothing_is_sent_before_the_first_target():
    c = controller()
    for t in np.arange(0, 2, 0.01):
        assert c.poll(t) is None
    assert c.state == 'waiting' and c.frames_sent == 0


def test_non_finite_targets_are_refused_whole_and_the_last_good_ones_kept():
    c, board = controller(), MaestroBoard()
    c.on_targets([0.1, 0.1, 0.1], 0.0)
    board.feed(c.poll(0.0))
    assert c.on_targets([0.2, float('nan'), 0.2], 0.02) is False
    assert c.on_targets([0.2, float('inf'), 0.2], 0.03) is False
    assert c.on_targets([0.2, 0.2], 0.04) is False
    assert c.targets_refused == 3 and 'finite' in c.last_refusal
    assert c.poll(0.05) is None
    np.testing.assert_allclose(pulses_on(board), [1550.0, 1560.0, 1570.0])


def test_targets_beyond_the_limits_are_clamped_and_counted():
    c, board = controller(), MaestroBoard()
    c.on_targets([0.0, 0.0, 0.0], 0.0)
    board.feed(c.poll(0.0))
    for i in range(1, 40):
        c.on_targets([3.0, -3.0, 0.5], i * 0.01)
        frame = c.poll(i * 0.01)
        if frame:
            board.feed(frame)
    np.testing.assert_allclose(pulses_on(board), [2000.0, 1010.0, 1770.0])
    assert c.clamp_events.tolist() == [39, 39, 0]
    assert 'joint_1, joint_2' in c.last_clamp


def test_the_rate_limit_holds_between_frames():
    c, board = controller(), MaestroBoard()
    c.on_targets([0.0, 0.0, 0.0], 0.0)
    board.feed(c.poll(0.0))
    c.on_targets([1.0, -1.0, 0.0], 0.001)
    seen = []
    for i in range(1, 30):
        t = 0.001 + i * 0.01
        frame = c.poll(t)
        if frame:
            board.feed(frame)
            seen.append((t, pulses_on(board)[0]))
    steps = np.diff([1500.0] + [p for _, p in seen])
    gaps = np.diff([0.0] + [t for t, _ in seen])
    # 10 rad/s * 500 us/rad = 5000 us/s, until 1 rad (2000 us) is reached
    assert np.all(steps <= 5000.0 * gaps + 0.25)
    assert seen[-1][1] == 2000.0
    assert len([s for s in steps if s > 0]) == 10


def test_sends_are_no_faster_than_the_send_rate():
    c = controller(send_rate=50.0)
    times = []
    for i in range(200):
        t = i * 0.005  # targets at 200 Hz
        c.on_targets([0.01 * (i % 3)] * 3, t)
        if c.poll(t):
            times.append(t)
    assert np.min(np.diff(times)) >= 0.02 - 1e-9


@pytest.mark.parametrize('action', ['hold', 'neutral', 'limp'])
def test_the_command_timeout_triggers_the_action(action):
    c = controller(on_timeout=action, command_timeout=0.5, max_speed=1000.0)
    board = MaestroBoard()
    c.on_targets([0.2, 0.2, 0.2], 0.0)
    board.feed(c.poll(0.0))
    fired = None
    for i in range(1, 200):
        t = i * 0.01
        frame = c.poll(t)
        if frame:
            board.feed(frame)
            fired = fired or t
    assert c.state == 'timed_out' and c.timeouts == 1
    if action == 'hold':
        assert fired is None
        np.testing.assert_allclose(pulses_on(board), [1600.0, 1610.0, 1620.0])
    elif action == 'neutral':
        assert fired == pytest.approx(0.5)
        np.testing.assert_allclose(pulses_on(board), [1500.0, 1510.0, 1520.0])
    else:
        assert fired == pytest.approx(0.5)
        assert pulses_on(board) == [0.0, 0.0, 0.0]  # Maestro target 0: no pulses


def test_after_a_timeout_the_next_target_resumes():
    c = controller(on_timeout='neutral')
    c.on_targets([0.2, 0.2, 0.2], 0.0)
    c.poll(0.0)
    for i in range(1, 100):
        c.poll(i * 0.01)
    c.on_targets([0.1, 0.1, 0.1], 1.0)
    assert c.state == 'running' and c.poll(1.0) is not None


def test_estop_sends_neutral_at_once_ignores_targets_and_waits_after_release():
    c, board = controller(), MaestroBoard()
    c.on_targets([0.8, 0.8, 0.8], 0.0)
    board.feed(c.poll(0.0))
    frame = c.on_estop(True, 0.003)
    board.feed(frame)
    np.testing.assert_allclose(pulses_on(board), [1500.0, 1510.0, 1520.0])  # no rate limit
    for i in range(1, 50):
        c.on_targets([0.5, 0.5, 0.5], i * 0.01)
        assert c.poll(i * 0.01) is None
    assert c.targets_ignored == 49
    assert c.on_estop(False, 1.0) is None and c.state == 'waiting'
    assert c.poll(1.1) is None  # nothing moves until a new target
    c.on_targets([0.1, 0.1, 0.1], 1.2)
    board.feed(c.poll(1.2))
    np.testing.assert_allclose(pulses_on(board), [1550.0, 1560.0, 1570.0])


def test_an_explicit_neutral_moves_before_any_target():
    c, board = controller('ssc32'), Ssc32Board()
    board.feed(c.neutral(0.0))
    assert pulses_on(board) == [1500.0, 1510.0, 1520.0]
    assert c.state == 'waiting'


def test_the_first_move_starts_from_the_read_back_position():
    c = controller()
    c.on_positions({0: 1600.0, 1: 1610.0, 2: 1620.0})  # the joints sit at 0.2 rad
    c.on_targets([0.2, 0.2, 0.2], 0.0)
    c.poll(0.0)
    np.testing.assert_allclose(c.commanded, [0.2, 0.2, 0.2])  # no rate-limited detour


@pytest.mark.parametrize('kwargs, match', [
    ({'on_timeout': 'panic'}, 'on_timeout must be one of hold, neutral, limp'),
    ({'command_timeout': 0.0}, 'command_timeout must be > 0'),
    ({'send_rate': -1.0}, 'send_rate must be > 0'),
])
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(ServoError, match=match):
        controller(**kwargs)


def test_a_calibration_beyond_the_protocol_is_refused():
    cal = Calibration({'joint_1': JointCalibration(channel=0, min_us=400.0)})
    with pytest.raises(ServoError, match='exceed what ssc32 can send'):
        ServoController(cal, make_protocol('ssc32'))
