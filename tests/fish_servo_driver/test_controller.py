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
    return Calibration(
        {
            f'joint_{i + 1}': JointCalibration(
                channel=i,
                neutral_us=1500.0 + 10 * i,
                us_per_rad=US_PER_RAD,
                min_rad=-1.0,
                max_rad=1.0,
                max_speed_rad_s=max_speed,
            )
            for i in range(n)
        }
    )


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
    # a frame may be due a quarter period early (timer jitter), never earlier
    assert np.min(np.diff(times)) >= 0.75 * 0.02 - 1e-9
    assert len(times) <= 1 + 1.0 / (0.75 * 0.02)


@pytest.mark.parametrize('action', ['hold', 'neutral', 'limp'])
def test_the_command_timeout_triggers_the_action(action):
    c = controller(on_timeout=action, command_timeout=0.5, max_speed=40.0)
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
        # 0.2 rad at 40 rad/s is one frame: the ramp itself is tested below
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
    c.neutral(0.0)
    board.feed(c.poll(0.0))
    assert pulses_on(board) == [1500.0, 1510.0, 1520.0]
    assert c.state == 'waiting' and c.poll(0.5) is None


def test_an_explicit_neutral_ramps_and_is_refused_in_an_estop():
    c = controller(max_speed=10.0)  # 5000 us/s: 50 us a frame at 100 Hz
    c.on_targets([0.8, -0.8, 0.0], 0.0)
    t = 0.0
    while c.poll(t) is not None or t < 0.2:
        t += 0.01
    c.neutral(t)
    pulses = []
    for i in range(20):
        if c.poll(t + i * 0.01) is not None:
            pulses.append(c.cal.to_pulses(c.commanded)[0])
    # 400 us to neutral at 50 us a frame: 8 frames, then nothing
    np.testing.assert_allclose(np.diff([1900.0] + pulses), -50.0)
    assert len(pulses) == 8 and pulses[-1] == 1500.0
    c.on_estop(True, 1.0)
    with pytest.raises(ServoError, match='e-stop engaged'):
        c.neutral(1.01)


def test_the_first_move_starts_from_the_read_back_position():
    c = controller()
    c.on_positions({0: 1600.0, 1: 1610.0, 2: 1620.0})  # the joints sit at 0.2 rad
    c.on_targets([0.2, 0.2, 0.2], 0.0)
    c.poll(0.0)
    np.testing.assert_allclose(c.commanded, [0.2, 0.2, 0.2])  # no rate-limited detour


@pytest.mark.parametrize(
    'kwargs, match',
    [
        ({'on_timeout': 'panic'}, 'on_timeout must be one of hold, neutral, limp'),
        ({'on_shutdown': 'sleep'}, 'on_shutdown must be one of neutral, limp, hold'),
        ({'command_timeout': 0.0}, 'command_timeout must be > 0'),
        ({'send_rate': -1.0}, 'send_rate must be > 0'),
        # 10 rad/s * 500 us/rad / 20 Hz = 250 us a frame, over a tenth of the 2000 us span
        ({'send_rate': 20.0}, 'send_rate 20 Hz is too low to ramp joint_1: .* at least 25 Hz'),
    ],
)
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(ServoError, match=match):
        controller(**kwargs)


def test_a_calibration_beyond_the_protocol_is_refused():
    cal = Calibration({'joint_1': JointCalibration(channel=0, min_us=400.0)})
    with pytest.raises(ServoError, match='exceed what ssc32 can send'):
        ServoController(cal, make_protocol('ssc32'))


@pytest.mark.parametrize('value', [0.0, -1.0, float('nan'), float('inf')])
def test_a_bad_rate_limit_is_refused(value):
    from fish_servo_driver.errors import CalibrationError

    with pytest.raises(CalibrationError, match='max_speed_rad_s must be'):
        calibration(max_speed=value)


# --- the motion generator over made-up target sequences ---------------------------------

RESOLUTION = {'maestro': 0.25, 'ssc32': 1.0}
SPEED = np.array([10.0, 4.0, 18.0])  # rad/s per joint
SEND_RATE = 100.0


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def ramp_calibration():
    return Calibration(
        {
            f'joint_{i + 1}': JointCalibration(
                channel=i,
                neutral_us=1500.0 + 10 * i,
                direction=(1, -1, 1)[i],
                us_per_rad=US_PER_RAD,
                min_rad=-1.0,
                max_rad=1.0,
                min_us=1000.0,
                max_us=2000.0,
                max_speed_rad_s=float(SPEED[i]),
            )
            for i in range(3)
        }
    )


def board_pulses(board, protocol):
    """What the board was last told, per joint (us; 0 = no pulses), from its own parser."""
    if protocol == 'maestro':
        return np.array([board.target[ch] / 4.0 for ch in range(3)])
    return np.array([board.pulse[ch] for ch in range(3)])


def random_run(protocol, seed, on_timeout, duration=20.0):
    """Drive a controller with a seeded random sequence; every frame through the board.

    Returns [(time, kind, pulses)], kind 'ramp', 'estop' or 'limp'.
    """
    rng = np.random.default_rng(seed)
    clock = Clock()
    board = MaestroBoard(clock=clock) if protocol == 'maestro' else Ssc32Board(clock=clock)
    c = ServoController(
        ramp_calibration(),
        make_protocol(protocol),
        command_timeout=0.3,
        on_timeout=on_timeout,
        send_rate=SEND_RATE,
    )
    frames = []

    def sent(frame, kind):
        if frame:
            board.feed(frame)
            p = board_pulses(board, protocol)
            frames.append((clock.t, 'limp' if not p.any() else kind, p))

    t, next_tick, next_event = 0.0, 0.0, 0.0
    while t < duration:
        t = min(next_tick, next_event)
        clock.t = t
        if t == next_event:
            r = rng.random()
            if r < 0.70:  # a target, sometimes far beyond the limits
                c.on_targets(rng.uniform(-1.6, 1.6, 3), t)
            elif r < 0.76:  # junk, refused whole
                junk = [[np.nan, 0, 0], [0, np.inf, 0], [0.1, 0.2]][rng.integers(3)]
                assert c.on_targets(junk, t) is False
            elif r < 0.80:
                sent(c.on_estop(bool(rng.random() < 0.5), t), 'estop')
            elif r < 0.83 and c.state not in ('estop',):
                c.neutral(t)
            sent(c.poll(t), 'ramp')
            # bursts (1 ms apart), a steady stream, or a pause past the timeout
            gap = rng.choice([0.001, 0.02, rng.uniform(0.05, 1.0)], p=[0.3, 0.55, 0.15])
            next_event = t + gap
        if t == next_tick:
            sent(c.poll(t), 'ramp')
            next_tick = t + rng.uniform(0.6, 1.4) / SEND_RATE  # a jittery timer
    return c, frames


@pytest.mark.parametrize('protocol', ['maestro', 'ssc32'])
@pytest.mark.parametrize('seed', range(6))
def test_no_frame_moves_a_joint_faster_than_the_rate_limit(protocol, seed):
    on_timeout = ON_TIMEOUT_CYCLE[seed % 3]
    c, frames = random_run(protocol, seed, on_timeout)
    assert len(frames) > 50 and c.targets_refused > 0
    step_max = SPEED * US_PER_RAD / SEND_RATE + RESOLUTION[protocol]  # us per frame
    last = None  # the last pulsed frame (a limp frame gives no position)
    kinds = {k for _, k, _ in frames}
    assert {'ramp', 'estop'} <= kinds and (on_timeout != 'limp' or 'limp' in kinds)
    for t, kind, pulses in frames:
        if kind == 'limp':
            continue
        assert np.all((pulses >= 1000.0 - 1e-9) & (pulses <= 2000.0 + 1e-9)), (t, pulses)
        if last is not None and kind == 'ramp':
            step = np.abs(pulses - last[2])
            assert np.all(step <= step_max + 1e-9), (t, step, step_max, last)
            # and no faster than the rate limit over the time since that frame either
            assert np.all(
                step <= SPEED * US_PER_RAD * max(t - last[0], 1e-3) + RESOLUTION[protocol] + 1e-9
            ), (t, step)
        last = (t, kind, pulses)


ON_TIMEOUT_CYCLE = ('neutral', 'hold', 'limp')


@pytest.mark.parametrize('protocol', ['maestro', 'ssc32'])
def test_a_target_after_a_pause_is_ramped_to_in_the_predicted_time(protocol):
    # the case: -1.2 rad, a 0.22 s gap, then +1.2 rad (clamped to 1 rad here)
    clock = Clock()
    board = MaestroBoard(clock=clock) if protocol == 'maestro' else Ssc32Board(clock=clock)
    c = ServoController(
        ramp_calibration(), make_protocol(protocol), command_timeout=0.5, send_rate=SEND_RATE
    )
    times, seen = [], []
    for i in range(200):
        t = clock.t = round(i * 0.01, 10)
        if t <= 0.3 and i % 2 == 0:
            c.on_targets([-1.0, -1.0, -1.0], t)  # at 50 Hz, then nothing for 0.22 s
        if t == 0.52:
            c.on_targets([1.0, 1.0, 1.0], t)
        frame = c.poll(t)
        if frame:
            board.feed(frame)
            times.append(t)
            seen.append(board_pulses(board, protocol))
    seen = np.array(seen)
    cal = ramp_calibration()
    start = cal.to_pulses(cal.limit_angles([-1.0, -1.0, -1.0])[0])
    goal = cal.to_pulses(cal.limit_angles([1.0, 1.0, 1.0])[0])
    for j in range(3):
        per_frame = SPEED[j] * US_PER_RAD / SEND_RATE
        leg = [i for i in range(len(times)) if times[i] >= 0.52]
        assert abs(seen[leg[0] - 1, j] - start[j]) <= RESOLUTION[protocol], j  # at -1 rad
        reached = [times[i] for i in leg if abs(seen[i, j] - goal[j]) <= RESOLUTION[protocol]]
        # the first frame at 0.52 s is the first step; |goal - start| / step frames in all
        frames = np.ceil(abs(goal[j] - start[j]) / per_frame - 1e-9)
        assert reached[0] == pytest.approx(0.52 + (frames - 1) * 0.01, abs=1e-9), j
        assert np.all(np.abs(np.diff(seen[:, j])) <= per_frame + RESOLUTION[protocol] + 1e-9)


@pytest.mark.parametrize('protocol', ['maestro', 'ssc32'])
def test_the_timeout_ramps_to_neutral(protocol):
    # the case: the last target at 1.0 rad, then nothing: 637 us was one jump
    c = ServoController(
        ramp_calibration(),
        make_protocol(protocol),
        command_timeout=0.5,
        on_timeout='neutral',
        send_rate=SEND_RATE,
    )
    c.on_targets([1.0, 1.0, 1.0], 0.0)
    t = 0.0
    while t < 0.45:
        c.poll(t)
        t = round(t + 0.01, 10)
    np.testing.assert_allclose(c.commanded, [1.0, 1.0, 0.96])  # joint_3 at 2000 us
    pulses = []
    for i in range(46, 200):
        if c.poll(i * 0.01) is not None:
            pulses.append(c.cal.to_pulses(c.commanded))
    pulses = np.array(pulses)
    per_frame = SPEED * US_PER_RAD / SEND_RATE
    assert np.all(np.abs(np.diff(pulses, axis=0)) <= per_frame + 1e-9)
    np.testing.assert_allclose(pulses[-1], [1500.0, 1510.0, 1520.0])
    # the slowest joint (4 rad/s) takes 1 rad / 4 rad/s = 0.25 s: 25 frames
    assert len(pulses) == 25


def test_the_ssc32_gets_the_rate_limit_as_the_speed_of_each_move():
    c = ServoController(ramp_calibration(), make_protocol('ssc32'), send_rate=SEND_RATE)
    c.on_targets([0.5, 0.0, 0.0], 0.0)
    frame = c.poll(0.0).decode()
    assert frame == '#0P1550S5000#1P1510S2000#2P1520S9000\r'
    estop = c.on_estop(True, 0.005).decode()
    assert 'S' not in estop  # the e-stop alone is immediate
    off = ServoController(ramp_calibration(), make_protocol('ssc32'), board_ramp=False)
    off.on_targets([0.5, 0.0, 0.0], 0.0)
    assert 'S' not in off.poll(0.0).decode()


@pytest.mark.parametrize('protocol', ['maestro', 'ssc32'])
def test_shutdown_ramps_to_neutral_then_stops_the_pulses(protocol):
    clock = Clock()
    board = MaestroBoard(clock=clock) if protocol == 'maestro' else Ssc32Board(clock=clock)
    c = ServoController(ramp_calibration(), make_protocol(protocol), send_rate=SEND_RATE)
    c.on_targets([0.6, -0.6, 0.3], 0.0)
    for i in range(30):
        if frame := c.poll(i * 0.01):
            board.feed(frame)
    bound = c.shutdown_time()
    t0 = clock.t = 0.3
    seen = []
    frame = c.shutdown(t0)
    t = t0
    while not c.done:
        if frame:
            board.feed(frame)
            seen.append((t, board_pulses(board, protocol)))
        t = clock.t = round(t + 0.01, 10)
        assert t - t0 <= bound + 1e-9, 'shutdown took longer than shutdown_time()'
        frame = c.poll(t)
    board.feed(frame)
    assert not board_pulses(board, protocol).any()  # limp at the end
    pulses = np.array([p for _, p in seen])
    np.testing.assert_allclose(pulses[-1], [1500.0, 1510.0, 1520.0])
    assert np.all(
        np.abs(np.diff(pulses, axis=0))
        <= SPEED * US_PER_RAD / SEND_RATE + RESOLUTION[protocol] + 1e-9
    )
    # neutral held for the settle time before the pulses stop
    assert t - seen[-1][0] >= 0.1 - 1e-9
    assert c.on_targets([0.1, 0.1, 0.1], t) is True and c.poll(t + 0.1) is None


@pytest.mark.parametrize('mode', ['limp', 'hold'])
def test_shutdown_limp_or_hold(mode):
    c = ServoController(ramp_calibration(), make_protocol('ssc32'), on_shutdown=mode)
    c.on_targets([0.6, -0.6, 0.3], 0.0)
    c.poll(0.0)
    frame = c.shutdown(0.1)
    assert c.done
    if mode == 'limp':
        assert frame == b'#0P0#1P0#2P0\r'
    else:
        assert frame is None
    assert c.poll(0.2) is None


def test_after_limp_the_ramp_resumes_from_where_the_servos_were():
    c = ServoController(
        ramp_calibration(),
        make_protocol('maestro'),
        command_timeout=0.2,
        on_timeout='limp',
        send_rate=SEND_RATE,
    )
    c.on_targets([0.5, 0.5, 0.5], 0.0)
    for i in range(40):
        c.poll(i * 0.01)
    assert c.state == 'timed_out' and c.commanded is None
    c.on_targets([-0.5, -0.5, -0.5], 1.0)
    c.poll(1.0)
    # one frame's step from 0.5 rad, not a jump from neutral or to the target
    np.testing.assert_allclose(c.commanded, 0.5 - SPEED / SEND_RATE)


def test_a_read_back_beyond_the_limits_starts_the_ramp_at_the_nearest_sendable_angle():
    cal = Calibration(
        {
            'joint_1': JointCalibration(
                channel=0, us_per_rad=500.0, max_us=1800.0, max_speed_rad_s=10.0
            )
        }
    )
    c = ServoController(cal, make_protocol('maestro'))
    c.on_positions({0: 2300.0}, 0.0)  # the board holds 1.6 rad; the driver may send 0.6
    c.on_targets([0.0], 0.0)
    c.poll(0.0)
    # one step down from the limit (0.6 rad), and what is reported is what was sent
    np.testing.assert_allclose(c.commanded, [0.6 - 0.1])
    np.testing.assert_allclose(c.cal.to_pulses(c.commanded), [1750.0])


def test_the_first_ramp_waits_for_a_read_back_then_starts_from_it():
    c = ServoController(ramp_calibration(), make_protocol('maestro'), position_wait_s=0.5)
    c.expect_position(0.0)
    c.on_targets([0.0, 0.0, 0.0], 0.01)
    assert c.poll(0.01) is None and c.poll(0.2) is None  # no read-back yet: nothing moves
    c.on_positions({0: 1800.0, 1: 1510.0, 2: 1520.0}, 0.25)  # joint_1 held at 0.6 rad
    assert c.poll(0.25) is not None
    np.testing.assert_allclose(c.commanded[0], 0.6 - SPEED[0] / SEND_RATE)
    # without any read-back it gives up waiting after position_wait_s and ramps from neutral
    c = ServoController(ramp_calibration(), make_protocol('maestro'), position_wait_s=0.5)
    c.expect_position(0.0)
    c.on_targets([0.5, 0.5, 0.5], 0.0)
    assert c.poll(0.3) is None
    c.on_targets([0.5, 0.5, 0.5], 0.45)
    assert c.poll(0.49) is None and c.poll(0.5) is not None


def test_after_a_reconnect_the_ramp_starts_again_from_the_board():
    c = ServoController(ramp_calibration(), make_protocol('maestro'), position_wait_s=0.5)
    c.on_targets([0.5, 0.5, 0.5], 0.0)
    for i in range(30):
        c.poll(i * 0.01)
    c.on_reconnect(0.3)  # the board was power-cycled: it reads back no pulses
    assert c.commanded is None and c.reconnects == 1
    c.on_targets([0.5, 0.5, 0.5], 0.31)
    assert c.poll(0.31) is None  # waiting for the read-back
    c.on_positions({0: 0.0, 1: 0.0, 2: 0.0}, 0.33)  # no pulses: position unknown
    assert c.poll(0.33) is not None
    np.testing.assert_allclose(c.commanded, [0.5, 0.5, 0.5])  # from the last command


def test_a_calibration_whose_limits_exclude_neutral_is_refused():
    from fish_servo_driver.errors import CalibrationError

    with pytest.raises(CalibrationError, match='a range that holds 0 rad'):
        Calibration({'joint_1': JointCalibration(channel=0, min_rad=0.1, max_rad=1.0)})
