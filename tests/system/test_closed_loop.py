"""The closed loop over real DDS: `fish up` with the sim, its virtual camera, the tracker and the
pilot on head_pose, every node in its own process and on the sim's /clock. Every figure is
taken from the odom stamps (sim time), never from a wall clock; the deadlines are generous
waits, not bounds.
"""

import math
import subprocess
import sys

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from std_msgs.msg import String

from fish_msgs_py import qos
from fish_msgs_py.units import wrap_angle

#: Sim seconds per wall second asked of the sim; on a loaded machine it runs slower, which
#: changes nothing here (everything is in sim time).
RTF = '1.0'
CORNERS = [(0.7, 0.6), (2.3, 0.6), (2.3, 1.4), (0.7, 1.4)]  # 1.6 x 0.8 m, tank centred
FREQUENCY = 0.4  # Hz, of the heading step


def start(fish_up, pose, *extra):
    """`fish up` on sim time, the fish at rest at ``pose`` until the pilot commands."""
    x, y, yaw = pose
    run = fish_up(
        '--real-time-factor',
        RTF,
        '--ready-timeout',
        '120',
        '--set',
        'cpg.M=0.0',
        '--set',
        f'sim.initial_x={x!r}',
        '--set',
        f'sim.initial_y={y!r}',
        '--set',
        f'sim.initial_yaw={yaw!r}',
        *extra,
    )
    run.wait_for('[fish up] ready', 90)
    return run


def pilot(probe, *args, timeout=60):
    """`fish pilot ARGS` in a process, the probe spinning meanwhile (so no odom is lost)."""
    proc = subprocess.Popen(
        [sys.executable, '-m', 'fish_bringup.cli', 'pilot', *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    probe.spin_until(lambda: proc.poll() is not None, timeout, f'fish pilot {" ".join(args)}')
    out, err = proc.communicate()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


class Track:
    """Odom (ground truth, sim time) and the pilot's states, as they arrive."""

    def __init__(self, probe):
        self.probe = probe
        self.odom = probe.subscribe(Odometry, '/fish/odom', qos.RELIABLE)
        self.states = probe.subscribe(String, '/fish/pilot/state', qos.LATCHED)
        self.diagnostics = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT)
        probe.spin_until(lambda: self.odom and self.states, 30, 'odom and the pilot state')

    def wall_contacts(self):
        """The sim's count of wall contacts, from a /diagnostics sent after this call."""
        seen = len(self.diagnostics)

        def sim_status():
            for msg in self.diagnostics[seen:]:
                for status in msg.status:
                    values = {kv.key: kv.value for kv in status.values}
                    if status.name.startswith('/fish/sim') and 'wall_contacts' in values:
                        return int(values['wall_contacts'])
            return None

        self.probe.spin_until(lambda: sim_status() is not None, 30, "the sim's diagnostics")
        return sim_status()

    def now(self):
        s = self.odom[-1].header.stamp
        return s.sec + s.nanosec * 1e-9

    def wait_sim(self, seconds, what, wall=None):
        """Spin until ``seconds`` more of sim time have passed."""
        end = self.now() + seconds
        self.probe.spin_until(lambda: self.now() >= end, wall or 30 + 3 * seconds, what)

    def state(self):
        return yaml.safe_load(self.states[-1].data)

    def wait_state(self, predicate, sim_seconds, what):
        end = self.now() + sim_seconds

        def done():
            return predicate(self.state()) or self.now() >= end

        self.probe.spin_until(done, 30 + 3 * sim_seconds, what)
        return predicate(self.state())

    def array(self, since=-math.inf):
        """(t, x, y, yaw) rows of odom from sim time ``since`` on."""
        rows = []
        for m in self.odom:
            t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            if t >= since:
                q = m.pose.pose.orientation
                rows.append(
                    (t, m.pose.pose.position.x, m.pose.pose.position.y, 2.0 * math.atan2(q.z, q.w))
                )
        a = np.array(rows)
        a[:, 3] = np.unwrap(a[:, 3])
        return a


def per_cycle(a, period):
    """Centred moving average over one period of the odom rows (t, x, y, yaw): the
    per-cycle position and swimming direction, free of the head's side-to-side swing."""
    t = a[:, 0]
    step = float(np.median(np.diff(t)))
    w = max(1, int(round(period / step)))
    kernel = np.ones(w) / w
    out = np.column_stack([np.convolve(a[:, j], kernel, mode='valid') for j in range(4)])
    return out


def set_parameter(probe, node, name, value):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = probe.node.create_client(SetParameters, f'{node}/set_parameters')
    assert client.wait_for_service(timeout_sec=30), f'no parameter service on {node}'
    future = client.call_async(
        SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    )
    probe.spin_until(future.done, 30, f'{node} to set {name}')
    result = future.result().results[0]
    assert result.successful, result.reason


@pytest.mark.long
def test_a_90_degree_heading_step_is_held_within_10_degrees(fish_up, probe):
    """`make long`, not CI: 50-60 s of wall time for its 42 s of sim time. Its offline
    counterpart on a late, noisy camera is in CI (tests/fish_pilot/test_fly.py); the live
    loop is flown in CI by the line in a cross-current and the lost fish below."""
    # the diagonal of what keep-in-tank leaves of the 3 x 2 m tank (its 0.5 m margin: 2 x 1 m,
    # 26.6 deg) is the longest straight swim there: 2.2 m from the corner, where the tank's
    # own diagonal (33.7 deg) met the margin after 1.7 m, and a loaded run's fence turned the
    # fish back at 38 s; the fish starts 90 deg off it in the corner, and swims slowly
    # (0.4 Hz) so 40 s fit
    goal = math.degrees(math.atan2(2.0 - 2 * 0.5, 3.0 - 2 * 0.5))
    run = start(
        fish_up,
        (0.55, 0.55, math.radians(goal - 90.0)),
        '--set',
        f'pilot.cruise_frequency={FREQUENCY!r}',
    )
    track = Track(probe)
    t0 = track.now()
    out = pilot(probe, 'heading', f'{goal:.6f}')
    assert out.returncode == 0, out.stderr + run.text()[-2000:]
    assert 'accepted' in out.stdout
    track.wait_sim(42.0, '42 s of the heading step')
    a = track.array(since=t0)
    pc = per_cycle(a, 1.0 / FREQUENCY)
    error = np.degrees(wrap_angle(pc[:, 3] - math.radians(goal)))
    # within 10 deg by 20 s after the step, and all of the next 20 s
    window = (pc[:, 0] >= t0 + 20.0) & (pc[:, 0] <= t0 + 40.0)
    assert pc[window, 0][-1] - pc[window, 0][0] >= 19.5  # the whole window is there
    worst = np.abs(error[window]).max()
    assert worst < 10.0, f'{worst:.1f} deg off in 20..40 s: {error[window][::60].round(1)}'
    state = track.state()
    assert state['mode'] == 'heading' and state['pose'] == 'ok'


@pytest.mark.long
def test_a_rectangle_lap_reaches_every_corner_without_touching_a_wall(fish_up, probe, tmp_path):
    """`make long`, not CI: 150-250 s of wall time, and on a busy machine the camera, the
    tracker and the pilot fall behind the sim's clock, and the lap took 245 s of sim time in
    one CI run (50-70 s offline). tests/fish_pilot/test_fly.py laps the same rectangle offline,
    with a clean and a late, noisy camera, and bounds the lap there."""
    path = tmp_path / 'lap.yaml'
    path.write_text(yaml.safe_dump({'waypoints': [list(c) for c in CORNERS], 'loop': True}))
    start(fish_up, (1.5, 1.0, 0.0))
    track = Track(probe)
    t0 = track.now()
    out = pilot(probe, 'path', str(path), '--wait', '--wait-timeout', '600', timeout=700)
    assert out.returncode == 0, out.stdout + out.stderr
    a = track.array(since=t0)
    # one lap: from the first pass of the first corner to the next
    d = [np.hypot(a[:, 1] - cx, a[:, 2] - cy) for cx, cy in CORNERS]
    first = np.argmax(d[0] <= 0.15)
    assert d[0][first] <= 0.15, f'first corner missed by {d[0].min():.3f} m'
    later = np.nonzero((d[0] <= 0.15) & (a[:, 0] > a[first, 0] + 10.0))[0]
    assert later.size, 'the first corner was not reached a second time'
    lap = slice(first, later[0] + 1)
    misses = [float(di[lap].min()) for di in d]
    assert max(misses) <= 0.15, f'closest approach to each corner: {misses}'
    assert a[later[0], 0] - a[first, 0] < 120.0
    assert track.state()['laps'] >= 1
    assert track.wall_contacts() == 0


def test_integral_los_holds_a_line_in_a_cross_current_set_at_run_time(fish_up, probe):
    # The comparison with plain LOS is made offline, where it is deterministic
    # (tests/fish_pilot/test_fly.py); here the live system: the current is switched on with
    # the command (the fish would drift off the line while the rest starts up), the pilot's
    # gain is set at run time, and the fish crabs into the current and holds the line.
    # (the pose is the head's: the body trails 0.49 m behind it, inside the walls)
    start(fish_up, (0.6, 1.0, 0.0))
    track = Track(probe)
    set_parameter(probe, '/fish/pilot', 'los_sigma', 6.0)
    set_parameter(probe, '/fish/sim', 'current_y', 0.02)
    t0 = track.now()
    seen = len(track.states)
    send = String(data='path 0.6 1.0 2.3 1.0')
    pub = probe.node.create_publisher(String, '/fish/pilot/command', qos.COMMAND)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 30, 'the pilot')
    pub.publish(send)
    ok = track.wait_state(
        lambda s: s['request']['text'] == send.data and s['status'] == 'reached',
        80.0,
        'the end of the line',
    )
    assert ok, track.state()
    a = track.array(since=t0)
    pc = per_cycle(a, 1.0)
    keep = (pc[:, 1] >= 1.1) & (pc[:, 1] <= 2.3)
    assert keep.sum() > 100
    rms = float(np.sqrt(np.mean((pc[keep, 2] - 1.0) ** 2)))
    # measured 0.04-0.05 m live (0.026 m offline); plain LOS drifts 0.13 m offline
    assert rms < 0.1, (rms, np.column_stack([pc[keep, 1], pc[keep, 2] - 1.0])[::25].round(3))
    crab = [yaml.safe_load(m.data)['los_integral_m'] for m in track.states[seen:]]
    assert max(crab) > 0.1, crab[::10]  # into the current (from the right: it pushes +y)
    assert track.wall_contacts() == 0


@pytest.fixture(scope='module')
def shared_loop(module_fish_up):
    """One `fish up` for the three tests below (each would bring up the whole loop, 8-10 s
    of a two-core machine): the fish starts at rest at (0.8, 1.0), facing +x; each test
    takes it over where the one before left it (pytest runs them in this order; run alone,
    each finds a fresh loop)."""
    return start(module_fish_up, (0.8, 1.0, 0.0))


def test_bad_requests_are_refused_with_the_reason_and_change_nothing(shared_loop, probe):
    track = Track(probe)
    assert pilot(probe, 'heading', '45').returncode == 0
    before = track.state()
    out = pilot(probe, 'goto', '3.5', '1.0')
    assert out.returncode == 1 and 'outside the tank' in out.stderr
    out = pilot(probe, 'goto', '2.9', '1.0')
    assert out.returncode == 1 and 'margin' in out.stderr
    pub = probe.node.create_publisher(String, '/fish/pilot/command', qos.COMMAND)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 30, 'the pilot')
    for text, reason in (
        ('jump 3', 'unknown pilot command'),
        ('heading north', 'number'),
        ('path 1 1 nan 1', 'finite'),
        ('path', 'at least one waypoint'),
    ):
        count = track.state()['request']['count']
        pub.publish(String(data=text))
        assert track.wait_state(lambda s, c=count: s['request']['count'] > c, 10.0, text)
        s = track.state()
        assert s['request']['result'] == 'refused' and reason in s['request']['reason'], s
        assert s['mode'] == 'heading' and s['heading_goal_deg'] == before['heading_goal_deg']
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path

    goal = probe.node.create_publisher(PoseStamped, '/fish/pilot/goal', qos.COMMAND)
    waypoints = probe.node.create_publisher(Path, '/fish/pilot/waypoints', qos.COMMAND)
    probe.spin_until(
        lambda: goal.get_subscription_count() > 0 and waypoints.get_subscription_count() > 0,
        30,
        'the pilot',
    )
    far = PoseStamped()
    far.header.frame_id = 'tank'
    far.pose.position.x, far.pose.position.y = 1.0, -0.5
    elsewhere = PoseStamped()
    elsewhere.header.frame_id = 'camera'
    elsewhere.pose.position.x, elsewhere.pose.position.y = 1.0, 1.0
    empty = Path()
    empty.header.frame_id = 'tank'
    for pub, msg, reason in (
        (goal, far, 'outside the tank'),
        (goal, elsewhere, "frame 'camera'"),
        (waypoints, empty, 'at least one waypoint'),
    ):
        count = track.state()['request']['count']
        pub.publish(msg)
        assert track.wait_state(lambda s, c=count: s['request']['count'] > c, 10.0, reason)
        s = track.state()
        assert s['request']['result'] == 'refused' and reason in s['request']['reason'], s
        assert s['mode'] == 'heading'
    # a good goal on the standard message is taken
    near = PoseStamped()
    near.header.frame_id = 'tank'
    near.pose.position.x, near.pose.position.y = 1.0, 1.2
    goal.publish(near)
    assert track.wait_state(
        lambda s: s['mode'] == 'goto' and s['goal'] == [1.0, 1.2], 10.0, 'the goal taken'
    )


def test_a_lost_fish_makes_the_pilot_safe_and_it_picks_up_again(shared_loop, probe):
    # wherever the test before left the fish (from the start pose: 1.6 m off the goal)
    track = Track(probe)
    out = pilot(probe, 'goto', '2.4', '1.0')
    assert out.returncode == 0, out.stderr
    assert track.wait_state(
        lambda s: s['status'] == 'swimming' and s['command'], 20.0, 'the pilot swimming'
    )
    track.wait_sim(3.0, 'a few seconds of swimming')
    seen = len(track.states)
    set_parameter(probe, '/fish/sim_camera', 'camera_occlude', 'both')
    assert track.wait_state(lambda s: s['status'] == 'lost_pose', 10.0, 'lost_pose')
    states = [yaml.safe_load(m.data) for m in track.states[seen:]]
    lost = next(s for s in states if s['status'] == 'lost_pose')
    # safe once pose_timeout (0.5 s) has passed since the last pose, on the pilot's clock
    # (/clock). That it is within one control period of it is tests/fish_pilot's, on an
    # injected clock: here a pilot the machine starves runs its control tick late, and the
    # clock it then reads has moved on; 2 s of sim time is a stall, not a late tick
    assert 0.5 <= lost['time'] - lost['last_pose_time'] <= 0.5 + 2.0, lost
    assert lost['command'] == {'motion': 'cruising_straight', 'B': 0.0, 'M': 0.0}
    track.wait_sim(3.0, '3 s hidden')
    assert track.state()['status'] == 'lost_pose'
    set_parameter(probe, '/fish/sim_camera', 'camera_occlude', '')
    assert track.wait_state(
        lambda s: s['status'] in ('swimming', 'reached') and s['pose'] == 'ok',
        20.0,
        'the pilot back on the goal',
    )
    assert track.wait_state(lambda s: s['status'] == 'reached', 60.0, 'the goal')


def test_the_learned_pilot_switched_on_at_run_time_reaches_a_goal(shared_loop, probe):
    # the shipped goto policy (fish_pilot/data), the same safety; from wherever the test
    # before left the fish (at its goal, 2.4 1.0) back across the tank
    from fish_pilot.learned import shipped_policy_path

    if not shipped_policy_path().is_file():
        pytest.skip('no trained policy is shipped (make learn trains one)')
    track = Track(probe)
    contacts = track.wall_contacts()
    set_parameter(probe, '/fish/pilot', 'controller', 'learned')
    out = pilot(probe, 'goto', '1.2', '1.2')
    assert out.returncode == 0, out.stderr
    assert track.wait_state(
        lambda s: (
            s['controller'] == 'learned' and s['goal'] == [1.2, 1.2] and s['status'] == 'reached'
        ),
        90.0,
        'the goal',
    ), track.state()
    a = track.array()
    assert math.dist(a[-1, 1:3], (1.2, 1.2)) < 0.3  # the head, within the body's sway
    assert track.wall_contacts() == contacts
    assert track.state()['policy_faults'] == 0
