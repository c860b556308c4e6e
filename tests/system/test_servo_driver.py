"""The servo driver in its own process, the board emulator on a real pseudo-terminal here.

Expected pulses are computed in the tests from the calibration formula (neutral + direction
* us_per_rad * angle), not by the driver's code; arrival times come from the emulator's
record (the monotonic clock is shared by processes on one machine). No test bounds a wall
time: they assert the order of events, the bytes at the board and counts; the waits are
deadlines that only keep a test from hanging. The milliseconds are in
benchmarks/bench_servo.py.
"""

import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from fish_msgs_py import convert, qos
from fish_servo_driver.emulator import Faults, MaestroBoard, PtyEmulator, Ssc32Board

NEUTRAL = [1500.0, 1480.0, 1520.0, 1500.0, 1510.0]
DIRECTION = [1, -1, 1, 1, -1]
US_PER_RAD = [600.0, 620.0, 580.0, 640.0, 500.0]
CHANNELS = [0, 2, 4, 6, 8]


def expected_pulses(angles):
    return [
        n + d * k * a for n, d, k, a in zip(NEUTRAL, DIRECTION, US_PER_RAD, angles, strict=True)
    ]


def ros_args(port, protocol='maestro', **extra):
    params = {
        'port': port,
        'protocol': protocol,
        'channel': CHANNELS,
        'neutral_us': NEUTRAL,
        'direction': DIRECTION,
        'us_per_rad': US_PER_RAD,
        **extra,
    }
    out = []
    for name, value in params.items():
        if isinstance(value, list):
            value = '[' + ','.join(str(v) for v in value) + ']'
        out += ['-p', f'{name}:={value}']
    return out


#: The driver's default rate limit and send rate; one frame's largest step, us.
MAX_SPEED, SEND_RATE = 20.0, 100.0
STEP_US = [MAX_SPEED * k / SEND_RATE for k in US_PER_RAD]
RESOLUTION = {'maestro': 0.25, 'ssc32': 1.0}
#: A rate limit fast enough to reach any target in a few frames (30 rad/s: 194 us a frame).
FAST = [30.0] * 5


def pulses_received(board, channel, records=None):
    """(arrival time, pulse us) of every target the board took on ``channel`` (0: off)."""
    if isinstance(board, MaestroBoard):
        records = board.commands('target') if records is None else records
        return [(r.time, r.value / 4.0) for r in records if r.channel == channel]
    records = board.commands() if records is None else records
    return [
        (r.time, r.value or 0.0)
        for r in records
        if r.channel == channel and r.command in ('pulse', 'off')
    ]


def frames_at_board(board):
    """The pulses of each joint's channel, one row per command the board took, in order.
    One snapshot of the board's log, and whole frames only: the emulator's thread may be
    in the middle of a frame's channels while the test reads."""
    records = board.commands('target') if isinstance(board, MaestroBoard) else board.commands()
    columns = [[p for _, p in pulses_received(board, ch, records)] for ch in CHANNELS]
    rows = min(len(c) for c in columns)
    return np.array([c[:rows] for c in columns]).T


@pytest.fixture
def emulator(tmp_path, request):
    protocol = getattr(request, 'param', 'maestro')
    board = Ssc32Board() if protocol == 'ssc32' else MaestroBoard()
    emu = PtyEmulator(board, link=str(tmp_path / f'{protocol}-board')).start()
    emu.protocol = protocol
    yield emu
    emu.stop()


class Driver:
    """Probe-side helpers: publish targets and e-stops, watch diagnostics."""

    def __init__(self, probe):
        self.probe = probe
        self.targets = probe.node.create_publisher(JointState, '/fish/joint_targets', qos.TARGETS)
        self.estop = probe.node.create_publisher(Bool, '/fish/estop', qos.LATCHED)
        self.diagnostics = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT)
        self.states = probe.subscribe(JointState, '/fish/joint_states', qos.SENSOR)
        probe.spin_until(
            lambda: self.targets.get_subscription_count() > 0,
            20,
            'the driver to subscribe joint_targets',
        )
        # its diagnostics matched too (discovery can take seconds), so no report is missed
        probe.spin_until(lambda: self.status()[0] is not None, 10, 'the driver diagnostics')
        self.current = None
        self.published = []
        probe.node.create_timer(0.02, self._tick)

    def _tick(self):
        if self.current is not None:
            self.targets.publish(convert.joint_state(self.current))
            self.published.append((time.monotonic(), list(self.current)))

    def status(self):
        for msg in reversed(self.diagnostics):
            for s in msg.status:
                if 'servo board' in s.name:
                    return s, {kv.key: kv.value for kv in s.values}
        return None, {}


@pytest.mark.parametrize('emulator', ['maestro', 'ssc32'], indirect=True)
def test_joint_targets_arrive_as_the_calibrated_pulses(probe, emulator, launch):
    launch('servo_driver', ros_args(emulator.path, emulator.protocol, max_speed_rad_s=FAST))
    d = Driver(probe)
    rng = np.random.default_rng(3)
    sets = [rng.uniform(-0.8, 0.8, 5).round(4) for _ in range(8)]
    tol = 0.25 if emulator.protocol == 'maestro' else 1.0
    for angles in sets:
        d.targets.publish(convert.joint_state(angles))
        want = expected_pulses(angles)
        probe.spin_until(
            lambda w=want: all(
                pulses_received(emulator.board, ch)
                and abs(pulses_received(emulator.board, ch)[-1][1] - w[i]) <= tol
                for i, ch in enumerate(CHANNELS)
            ),
            5,
            f'pulses {want}',
        )
        probe.spin_for(0.03)  # more than one send period apart
    probe.spin_until(lambda: d.states, 5, 'joint_states')
    probe.spin_until(
        lambda: d.status()[1].get('joint_states_source', '').startswith('measured'),
        5,
        'diagnostics saying the states are read back',
    )
    # a read-back a moment after the last set may predate it: wait for the one after
    probe.spin_until(
        lambda: np.allclose(d.states[-1].position, sets[-1], atol=0.02),
        60,
        'the last set read back',
    )
    if emulator.protocol == 'ssc32':  # every move carries the rate limit as its speed S
        moves = [r for r in emulator.board.commands('pulse')]
        speeds = {r.channel: r.speed for r in moves}
        assert all(r.speed is not None for r in moves)
        assert speeds == {ch: round(30.0 * k) for ch, k in zip(CHANNELS, US_PER_RAD, strict=True)}


def test_clamping_and_the_rate_limit_hold(probe, emulator, launch):
    launch('servo_driver', ros_args(emulator.path, max_rad=[0.5] * 5, max_speed_rad_s=[5.0] * 5))
    d = Driver(probe)
    d.current = [0.0] * 5
    probe.spin_until(lambda: pulses_received(emulator.board, 0), 5, 'the first frame')
    d.current = [2.0, -0.2, 0.0, 0.0, 0.0]  # joint_1 far beyond its 0.5 rad limit
    want = expected_pulses([0.5, -0.2, 0, 0, 0])
    probe.spin_until(
        lambda: abs(pulses_received(emulator.board, 0)[-1][1] - want[0]) <= 0.25,
        10,
        'joint_1 at its limit',
    )
    probe.spin_for(0.2)
    times, pulses = np.array(pulses_received(emulator.board, 0)).T
    assert pulses.max() <= want[0] + 0.25  # never beyond the clamp
    # 5 rad/s * 600 us/rad / 100 Hz = 30 us between consecutive frames (+ a quarter-us)
    steps = np.diff(pulses)
    assert np.all(np.abs(steps) <= 30.0 + 0.25), steps
    # 300 us at no more than 30 us a frame: ten frames at least (a frame that comes early
    # of its period moves less)
    assert np.count_nonzero(steps > 0) >= 10, steps
    probe.spin_until(
        lambda: d.status()[1].get('clamp_events', '0').split(',')[0] != '0',
        10,
        'clamp events in diagnostics',
    )


@pytest.mark.parametrize('emulator', ['maestro', 'ssc32'], indirect=True)
def test_a_target_after_a_pause_and_the_timeout_ramp_at_the_board(probe, emulator, launch):
    # the sequence: -1.2 rad, a 0.22 s gap, +1.2 rad; then nothing: the timeout's
    # neutral; every frame parsed at the board, every step within one frame's rate limit
    # a timeout well past the ramp's 0.12 s: on a busy machine the link thread, waiting on
    # the emulator's replies (in this process), can stretch the frames of a ramp
    launch(
        'servo_driver',
        ros_args(emulator.path, emulator.protocol, on_timeout='neutral', command_timeout=2.0),
    )
    d = Driver(probe)
    d.current = [-1.2] * 5
    low, high = expected_pulses([-1.2] * 5), expected_pulses([1.2] * 5)
    probe.spin_until(
        lambda: (
            len(frames_at_board(emulator.board))
            and np.allclose(frames_at_board(emulator.board)[-1], low, atol=1.0)
        ),
        10,
        'all joints at -1.2 rad',
    )
    d.current = None
    probe.spin_for(0.22)
    d.current = [1.2] * 5  # the stream resumes at +1.2 rad, as a cpg's would
    probe.spin_until(
        lambda: np.allclose(frames_at_board(emulator.board)[-1], high, atol=1.0),
        10,
        'all joints at +1.2 rad',
    )
    d.current = None
    probe.spin_until(
        lambda: np.allclose(frames_at_board(emulator.board)[-1], NEUTRAL, atol=0.0),
        10,
        'neutral after the timeout',
    )
    frames = frames_at_board(emulator.board)
    steps = np.abs(np.diff(frames, axis=0))
    bound = np.array(STEP_US) + RESOLUTION[emulator.protocol] + 1e-6
    assert np.all(steps <= bound), (steps.max(axis=0), bound)
    # and the link never dropped a ramp frame for a newer one (that would be two steps)
    probe.spin_until(
        lambda: d.status()[1].get('frames_replaced_before_write') is not None,
        10,
        'the link figures in diagnostics',
    )
    assert d.status()[1]['frames_replaced_before_write'] == '0'
    # it did go all the way: -1.2 rad, +1.2 rad, then neutral, over many frames
    rows = [i for i, f in enumerate(frames) if np.allclose(f, high, atol=1.0)]
    assert rows, (high, frames[:, 0].tolist())
    assert rows[0] >= 2 * 1.2 / (MAX_SPEED / SEND_RATE) - 1
    if emulator.protocol == 'ssc32':  # and the board ramps between frames at that speed
        speeds = {r.speed for r in emulator.board.commands('pulse')}
        assert speeds == {round(MAX_SPEED * k) for k in US_PER_RAD}


@pytest.mark.parametrize('emulator', ['maestro', 'ssc32'], indirect=True)
def test_sigint_ramps_to_neutral_then_stops_the_pulses(probe, emulator, launch):
    import signal

    proc = launch('servo_driver', ros_args(emulator.path, emulator.protocol))
    d = Driver(probe)
    d.current = [0.9, -0.9, 0.6, -0.6, 0.3]
    want = expected_pulses(d.current)
    probe.spin_until(
        lambda: (
            len(frames_at_board(emulator.board))
            and np.allclose(frames_at_board(emulator.board)[-1], want, atol=1.0)
        ),
        10,
        'the joints bent',
    )
    proc.send_signal(signal.SIGINT)  # while targets still flow
    deadline = time.monotonic() + 20
    while proc.poll() is None and time.monotonic() < deadline:
        probe.spin_for(0.05)
    assert proc.returncode == 0
    frames = frames_at_board(emulator.board)
    assert np.all(frames[-1] == 0.0)  # the last frame: every channel's pulses off
    pulsed = frames[:-1]
    assert np.all(pulsed > 0) and np.allclose(pulsed[-1], NEUTRAL, atol=0.0)
    steps = np.abs(np.diff(pulsed, axis=0))
    assert np.all(steps <= np.array(STEP_US) + RESOLUTION[emulator.protocol] + 1e-6)
    # from 0.9 rad at 0.2 rad a frame: at least five frames of ramp after the bend
    bent = max(i for i, f in enumerate(pulsed) if np.allclose(f, want, atol=1.0))
    assert len(pulsed) - 1 - bent >= 5


def test_the_watchdog_fires_at_the_command_timeout(probe, emulator, launch):
    launch(
        'servo_driver',
        ros_args(emulator.path, on_timeout='neutral', command_timeout=0.5, max_speed_rad_s=FAST),
    )
    d = Driver(probe)
    d.current = [0.3] * 5
    probe.spin_until(lambda: pulses_received(emulator.board, 0), 10, 'frames')
    probe.spin_for(0.3)
    d.current = None  # the controller stops
    probe.spin_until(
        lambda: pulses_received(emulator.board, 0)[-1][1] == NEUTRAL[0],
        10,
        'neutral after the timeout',
    )
    last_published = d.published[-1][0]
    record = pulses_received(emulator.board, 0)
    target = expected_pulses([0.3] * 5)[0]
    leaving = [t for t, p in record if t > last_published and abs(p - target) > 0.25]
    # the driver took the last target after it was published, so the first frame towards
    # neutral cannot come sooner than command_timeout after that (targets are reliable)
    assert leaving and leaving[0] - last_published >= 0.5, leaving[0] - last_published
    probe.spin_until(
        lambda: d.status()[1].get('timeouts') == '1', 10, 'the timeout in diagnostics'
    )


def test_an_estop_sends_neutral_at_once_and_holds(probe, emulator, launch):
    launch('servo_driver', ros_args(emulator.path, send_rate=100.0, max_speed_rad_s=FAST))
    d = Driver(probe)
    d.current = [0.4] * 5
    bent = expected_pulses(d.current)
    probe.spin_until(
        lambda: (
            len(frames_at_board(emulator.board))
            and np.allclose(frames_at_board(emulator.board)[-1], bent, atol=0.25)
        ),
        10,
        'the joints bent',
    )
    d.estop.publish(Bool(data=True))
    probe.spin_until(
        lambda: np.allclose(frames_at_board(emulator.board)[-1], NEUTRAL), 10, 'neutral'
    )
    frames = frames_at_board(emulator.board)
    # the e-stop alone is not ramped: one frame from the bent shape to neutral
    assert np.allclose(frames[-2], bent, atol=0.25)
    n = len(frames)
    probe.spin_until(
        lambda: int(d.status()[1].get('targets_ignored_in_estop', 0)) >= 20,
        10,
        'targets ignored while engaged',
    )
    assert len(frames_at_board(emulator.board)) == n  # targets keep coming: nothing moves
    d.estop.publish(Bool(data=False))
    probe.spin_until(
        lambda: len(frames_at_board(emulator.board)) > n,
        10,
        'motion after the release and a new target',
    )
    probe.spin_until(
        lambda: np.allclose(frames_at_board(emulator.board)[-1], bent, atol=0.25),
        10,
        'the bent shape again',
    )
    # and the release ramps out of neutral (0.4 rad at 0.3 rad a frame: two frames)
    first, second = frames_at_board(emulator.board)[n : n + 2]
    fast_step = np.array([30.0 * k / SEND_RATE for k in US_PER_RAD]) + 0.25
    assert np.all(np.abs(first - NEUTRAL) <= fast_step) and not np.allclose(first, bent)
    assert np.allclose(second, bent, atol=0.25)


def test_unplug_is_reported_survived_and_recovered(probe, emulator, launch):
    proc = launch('servo_driver', ros_args(emulator.path, max_speed_rad_s=FAST))
    d = Driver(probe)
    d.current = [0.1] * 5
    probe.spin_until(lambda: pulses_received(emulator.board, 0), 10, 'frames')
    probe.spin_for(0.3)
    emulator.unplug(reconnect_after=2.0)
    probe.spin_until(lambda: d.status()[1].get('link') == 'lost', 10, 'a link-lost report')
    status, _ = d.status()
    assert status.level == status.ERROR and 'lost' in status.message
    d.current = [0.2] * 5
    probe.spin_until(lambda: emulator.plugged, 10, 'the board to come back')
    back = time.monotonic()
    want = expected_pulses(d.current)[0]
    probe.spin_until(
        lambda: pulses_received(emulator.board, 0)[-1][1] == want, 10, 'frames after the reconnect'
    )
    assert any(t > back for t, _ in pulses_received(emulator.board, 0))
    probe.spin_until(lambda: d.status()[1].get('link') == 'connected', 10, 'connected again')
    assert int(d.status()[1]['connects']) == 2 and proc.poll() is None


def test_garbled_replies_are_counted_in_diagnostics(probe, launch, tmp_path):
    emu = PtyEmulator(
        MaestroBoard(), link=str(tmp_path / 'noisy'), faults=Faults(garble_tx=0.2), seed=2
    ).start()
    try:
        proc = launch('servo_driver', ros_args(emu.path, link_timeout=2.0))
        d = Driver(probe)
        d.current = [0.0] * 5
        probe.spin_until(
            lambda: int(d.status()[1].get('protocol_errors', 0)) > 0,
            10,
            'protocol errors in diagnostics',
        )
        assert d.status()[1]['last_protocol_error']
        assert proc.poll() is None
    finally:
        emu.stop()


@pytest.mark.parametrize(
    'params, reason',
    [
        (['protocol:=dynamixel'], "unknown protocol 'dynamixel'; known: maestro"),
        (
            ['max_speed_rad_s:=[20.0,0.0,20.0,20.0,20.0]'],
            'calibration of joint_2: max_speed_rad_s must be > 0, received 0.0',
        ),
        (
            ['max_speed_rad_s:=[20.0,20.0,.nan,20.0,20.0]'],
            'calibration of joint_3: max_speed_rad_s must be a finite number',
        ),
        (['send_rate:=20.0'], 'send_rate 20 Hz is too low to ramp joint_1'),
        (['on_shutdown:=nap'], "on_shutdown must be one of neutral, limp, hold, received 'nap'"),
    ],
)
def test_bad_parameters_stop_the_driver_at_start_up_with_the_reason(params, reason):
    import subprocess

    from fish_bringup.processes import start_node

    args = ['-p', 'port:=/dev/null']
    for p in params:
        args += ['-p', p]
    proc = start_node('servo_driver', args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out.decode()
    assert reason in out.decode()


def test_fish_estop_from_the_command_line_reaches_the_board(probe, emulator, launch):
    import subprocess
    import sys

    launch('servo_driver', ros_args(emulator.path, max_speed_rad_s=FAST))
    d = Driver(probe)
    d.current = [0.4] * 5
    probe.spin_until(lambda: pulses_received(emulator.board, 0), 10, 'frames')
    fish = [sys.executable, '-m', 'fish_bringup.cli', 'estop']
    on = subprocess.Popen(fish + ['on'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    probe.spin_until(lambda: on.poll() is not None, 20.0, 'fish estop on to finish')
    assert on.returncode == 0, on.stdout.read().decode()
    # the command returns once its e-stop is out; the board gets neutral when the driver has
    # taken it (not a time: a busy machine runs the driver late)
    probe.spin_until(
        lambda: pulses_received(emulator.board, 0)[-1][1] == NEUTRAL[0],
        60.0,
        'neutral at the board',
    )
    probe.spin_until(
        lambda: d.status()[0] is not None and 'e-stop' in d.status()[0].message,
        3,
        'the e-stop in diagnostics',
    )
    subprocess.run(fish + ['off'], capture_output=True, timeout=30, check=True)
    want = expected_pulses(d.current)[0]
    probe.spin_until(
        lambda: pulses_received(emulator.board, 0)[-1][1] == want,
        10,
        'targets again after the release',
    )


def test_fish_estop_without_a_listener_says_so():
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, '-m', 'fish_bringup.cli', 'estop', 'on', '--timeout', '1'],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 2 and 'nobody subscribes /fish/estop' in out.stderr
