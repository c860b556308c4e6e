"""The servo driver in its own process, the board emulator on a real pseudo-terminal here.

Expected pulses are computed in the tests from the calibration formula (neutral + direction
* us_per_rad * angle), not by the driver's code; arrival times come from the emulator's
record (the monotonic clock is shared by processes on one machine).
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
    return [n + d * k * a for n, d, k, a in zip(NEUTRAL, DIRECTION, US_PER_RAD, angles,
                                                strict=True)]


def ros_args(port, protocol='maestro', **extra):
    params = {'port': port, 'protocol': protocol, 'channel': CHANNELS, 'neutral_us': NEUTRAL,
              'direction': DIRECTION, 'us_per_rad': US_PER_RAD, **extra}
    out = []
    for name, value in params.items():
        if isinstance(value, list):
            value = '[' + ','.join(str(v) for v in value) + ']'
        out += ['-p', f'{name}:={value}']
    return out


def pulses_received(board, channel):
    """(arrival time, pulse us) of every target the board took on ``channel``."""
    if isinstance(board, MaestroBoard):
        return [(r.time, r.value / 4.0) for r in board.commands('target') if r.channel == channel]
    return [(r.time, r.value) for r in board.commands('pulse') if r.channel == channel]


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
        self.targets = probe.node.create_publisher(JointState, '/fish/joint_targets',
                                                   qos.TARGETS)
        self.estop = probe.node.create_publisher(Bool, '/fish/estop', qos.LATCHED)
        self.diagnostics = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT)
        self.states = probe.subscribe(JointState, '/fish/joint_states', qos.SENSOR)
        probe.spin_until(lambda: self.targets.get_subscription_count() > 0, 20,
                         'the driver to subscribe joint_targets')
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
def test_joint_targets_arrive_as_the_calibrated_pulses(probe, launch, emulator):
    launch('servo_driver', ros_args(emulator.path, emulator.protocol,
                                    max_speed_rad_s=[100.0] * 5))
    d = Driver(probe)
    rng = np.random.default_rng(3)
    sets = [rng.uniform(-0.8, 0.8, 5).round(4) for _ in range(8)]
    tol = 0.25 if emulator.protocol == 'maestro' else 1.0
    for angles in sets:
        d.targets.publish(convert.joint_state(angles))
        want = expected_pulses(angles)
        probe.spin_until(lambda w=want: all(
            pulses_received(emulator.board, ch) and abs(pulses_received(
                emulator.board, ch)[-1][1] - w[i]) <= tol for i, ch in enumerate(CHANNELS)),
            5, f'pulses {want}')
        probe.spin_for(0.03)  # more than one send period apart
    probe.spin_until(lambda: d.states, 5, 'joint_states')
    probe.spin_until(lambda: d.status()[1].get('joint_states_source', '').startswith(
        'measured'), 5, 'diagnostics saying the states are read back')
    np.testing.assert_allclose(d.states[-1].position, sets[-1], atol=0.02)


def test_clamping_and_the_rate_limit_hold(probe, launch, emulator):
    launch('servo_driver', ros_args(emulator.path, max_rad=[0.5] * 5,
                                    max_speed_rad_s=[5.0] * 5))
    d = Driver(probe)
    d.current = [0.0] * 5
    probe.spin_until(lambda: pulses_received(emulator.board, 0), 5, 'the first frame')
    d.current = [2.0, -0.2, 0.0, 0.0, 0.0]  # joint_1 far beyond its 0.5 rad limit
    want = expected_pulses([0.5, -0.2, 0, 0, 0])
    probe.spin_until(lambda: abs(pulses_received(emulator.board, 0)[-1][1] - want[0]) <= 0.25,
                     5, 'joint_1 at its limit')
    probe.spin_for(0.2)
    times, pulses = np.array(pulses_received(emulator.board, 0)).T
    assert pulses.max() <= want[0] + 0.25  # never beyond the clamp
    # 5 rad/s * 600 us/rad = 3000 us/s between consecutive frames (+ a quarter-us)
    steps, gaps = np.diff(pulses), np.diff(times)
    assert np.all(np.abs(steps) <= 3000.0 * (gaps + 0.003) + 0.25), (steps, gaps)
    moving = np.flatnonzero(steps > 0)
    # 300 us at 3000 us/s: about 0.1 s, over several frames
    assert times[moving[-1] + 1] - times[moving[0]] >= 0.1 - 0.025 and moving.size >= 4
    probe.spin_until(lambda: d.status()[1].get('clamp_events', '0').split(',')[0] != '0', 3,
                     'clamp events in diagnostics')


def test_the_watchdog_fires_at_the_command_timeout(probe, launch, emulator):
    launch('servo_driver', ros_args(emulator.path, on_timeout='neutral', command_timeout=0.5,
                                    max_speed_rad_s=[100.0] * 5))
    d = Driver(probe)
    d.current = [0.3] * 5
    target = expected_pulses(d.current)[0]
    probe.spin_until(lambda: pulses_received(emulator.board, 0), 5, 'frames')
    probe.spin_for(0.3)
    d.current = None  # the controller stops
    probe.spin_until(lambda: pulses_received(emulator.board, 0)[-1][1] == NEUTRAL[0], 3,
                     'neutral after the timeout')
    record = pulses_received(emulator.board, 0)
    last_target = max(t for t, p in record if abs(p - target) <= 0.25)
    first_neutral = min(t for t, p in record if t > last_target)
    assert abs((first_neutral - last_target) - 0.5) <= 0.05, first_neutral - last_target


def test_an_estop_reaches_neutral_within_one_send_period_and_holds(probe, launch, emulator):
    launch('servo_driver', ros_args(emulator.path, send_rate=100.0,
                                    max_speed_rad_s=[100.0] * 5))
    d = Driver(probe)
    d.current = [0.4] * 5
    probe.spin_until(lambda: pulses_received(emulator.board, 0), 5, 'frames')
    probe.spin_for(0.2)
    published = time.monotonic()
    d.estop.publish(Bool(data=True))
    probe.spin_until(lambda: pulses_received(emulator.board, 0)[-1][1] == NEUTRAL[0], 2,
                     'neutral')
    arrived = pulses_received(emulator.board, 0)[-1][0]
    assert arrived - published <= 0.010, arrived - published
    n = len(pulses_received(emulator.board, 0))
    probe.spin_for(0.5)  # targets keep coming: nothing moves
    assert len(pulses_received(emulator.board, 0)) == n
    d.estop.publish(Bool(data=False))
    probe.spin_for(0.1)
    probe.spin_until(lambda: len(pulses_received(emulator.board, 0)) > n, 2,
                     'motion after the release and a new target')
    probe.spin_until(lambda: int(d.status()[1].get('targets_ignored_in_estop', 0)) >= 20, 3,
                     'the ignored targets in diagnostics')


def test_unplug_is_reported_survived_and_recovered(probe, launch, emulator):
    proc = launch('servo_driver', ros_args(emulator.path, max_speed_rad_s=[100.0] * 5))
    d = Driver(probe)
    d.current = [0.1] * 5
    probe.spin_until(lambda: pulses_received(emulator.board, 0), 5, 'frames')
    probe.spin_for(0.3)
    unplugged = time.monotonic()
    emulator.unplug(reconnect_after=2.0)
    probe.spin_until(lambda: (d.status()[1].get('link') == 'lost'), 2, 'a link-lost report')
    assert time.monotonic() - unplugged <= 0.5
    status, _ = d.status()
    assert status.level == status.ERROR and 'lost' in status.message
    d.current = [0.2] * 5
    probe.spin_until(lambda: emulator.plugged, 4, 'the board to come back')
    back = time.monotonic()
    want = expected_pulses(d.current)[0]
    probe.spin_until(lambda: pulses_received(emulator.board, 0)[-1][1] == want, 2,
                     'frames after the reconnect')
    assert pulses_received(emulator.board, 0)[-1][0] - back <= 1.0
    assert proc.poll() is None


def test_garbled_replies_are_counted_in_diagnostics(probe, launch, tmp_path):
    emu = PtyEmulator(MaestroBoard(), link=str(tmp_path / 'noisy'),
                      faults=Faults(garble_tx=0.2), seed=2).start()
    try:
        proc = launch('servo_driver', ros_args(emu.path, link_timeout=2.0))
        d = Driver(probe)
        d.current = [0.0] * 5
        probe.spin_until(lambda: int(d.status()[1].get('protocol_errors', 0)) > 0, 10,
                         'protocol errors in diagnostics')
        assert d.status()[1]['last_protocol_error']
        assert proc.poll() is None
    finally:
        emu.stop()


def test_a_bad_protocol_stops_the_driver_at_start_up_with_the_reason(tmp_path):
    import subprocess

    from fish_bringup.processes import start_node
    proc = start_node('servo_driver', ['-p', 'protocol:=dynamixel', '-p', 'port:=/dev/null'],
                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "unknown protocol 'dynamixel'; known: maestro" in out.decode()


def test_fish_estop_from_the_command_line_reaches_the_board(probe, launch, emulator):
    import subprocess
    import sys

    launch('servo_driver', ros_args(emulator.path, max_speed_rad_s=[100.0] * 5))
    d = Driver(probe)
    d.current = [0.4] * 5
    probe.spin_until(lambda: pulses_received(emulator.board, 0), 5, 'frames')
    fish = [sys.executable, '-m', 'fish_bringup.cli', 'estop']
    on = subprocess.Popen(fish + ['on'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    probe.spin_until(lambda: on.poll() is not None, 20.0, 'fish estop on to finish')
    assert on.returncode == 0, on.stdout.read().decode()
    assert pulses_received(emulator.board, 0)[-1][1] == NEUTRAL[0]
    probe.spin_until(lambda: d.status()[0] is not None and 'e-stop' in d.status()[0].message,
                     3, 'the e-stop in diagnostics')
    subprocess.run(fish + ['off'], capture_output=True, timeout=30, check=True)
    want = expected_pulses(d.current)[0]
    probe.spin_until(lambda: pulses_received(emulator.board, 0)[-1][1] == want, 3,
                     'targets again after the release')


def test_fish_estop_without_a_listener_says_so():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, '-m', 'fish_bringup.cli', 'estop', 'on',
                          '--timeout', '1'], capture_output=True, text=True, timeout=30)
    assert out.returncode == 2 and 'nobody subscribes /fish/estop' in out.stderr
