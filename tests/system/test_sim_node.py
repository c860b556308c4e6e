"""The sim node in its own process, alone and driven by the cpg node, over real DDS."""

import math

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy', reason='system tests need the [ros] extra')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from fish_msgs_py import contract, convert, qos, units  # noqa: E402

pytestmark = pytest.mark.system


def yaw_of(msg):
    return units.yaw_of(msg.pose.pose.orientation)


def test_a_c_turn_command_turns_the_simulated_fish_steadily_to_the_documented_side(launch, probe):
    launch('sim')
    launch('cpg')
    odom = probe.subscribe(Odometry, '/fish/odom', qos.RELIABLE)
    gaits = probe.subscribe(String, '/fish/gait', qos.LATCHED)
    pub = probe.node.create_publisher(String, '/fish/gait_command', qos.COMMAND)
    probe.spin_until(
        lambda: odom and gaits and pub.get_subscription_count(), 20.0, 'both nodes up'
    )
    pub.publish(String(data='c_turn'))
    probe.spin_until(lambda: 'motion_class: c_turn' in gaits[-1].data, 5.0, 'the c_turn gait')
    # 1 s for the turn to build up (b and m converge in about 1.6 s), then 4 s: by the
    # states' own stamps, which a busy machine cannot shorten
    t_gait = convert.time_seconds(odom[-1].header.stamp)
    probe.spin_until(
        lambda: convert.time_seconds(odom[-1].header.stamp) >= t_gait + 5.0, 60.0, '5 s of odom'
    )
    samples = [m for m in odom if convert.time_seconds(m.header.stamp) >= t_gait + 1.0]
    assert len(samples) > 150  # 50 Hz over 4 s of stamps
    t = np.array([convert.time_seconds(m.header.stamp) for m in samples])
    yaw = np.unwrap([yaw_of(m) for m in samples])
    per_second = [yaw[(t >= t[0] + k) & (t < t[0] + k + 1)] for k in range(3)]
    changes = [w[-1] - w[0] for w in per_second]
    expected = contract.YAW_SIGN_OF_POSITIVE_B
    assert all(np.sign(c) == expected for c in changes), changes
    assert abs(yaw[-1] - yaw[0]) > math.radians(30)
    assert all(
        m.header.frame_id == 'tank' and m.child_frame_id == 'fish_head' for m in samples[:5]
    )


def test_the_sim_publishes_states_refuses_bad_targets_and_resets(launch, probe):
    launch('sim')
    states = probe.subscribe(JointState, '/fish/joint_states', qos.SENSOR)
    odom = probe.subscribe(Odometry, '/fish/odom', qos.RELIABLE)
    diag = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT)
    pub = probe.node.create_publisher(JointState, '/fish/joint_targets', qos.TARGETS)
    probe.spin_until(lambda: states and odom and pub.get_subscription_count(), 20.0, 'sim up')
    assert list(states[-1].name) == list(contract.JOINT_NAMES)
    assert len(states[-1].effort) == 5
    assert max(abs(p) for p in states[-1].position) < 1e-9  # zero targets before the first
    first = odom[-1].pose.pose.position
    assert (first.x, first.y) == pytest.approx((1.5, 1.0), abs=1e-3)
    pub.publish(convert.joint_state([0, 0, 0, 0, 0.6]))
    probe.spin_until(lambda: states[-1].position[4] > 0.4, 5.0, 'the tail to follow')
    for bad, words in (
        (convert.joint_state([0.0, 0.0, 0.0, 0.0, math.nan]), 'non-finite'),
        (convert.joint_state([0.1, 0.2]), 'lacks joint'),
    ):
        pub.publish(bad)

        def refused(words=words):
            return any(words in s.message for d in diag for s in d.status)

        probe.spin_until(refused, 5.0, f'a refusal saying {words!r}')
    probe.spin_for(0.3)
    assert states[-1].position[4] > 0.4  # the last good target is held
    pub.publish(convert.joint_state([0, 0, 0, 0, 0.6]))  # then the targets stop coming

    def stale():
        return any(
            'no joint targets for' in s.message and s.level == s.WARN
            for d in diag[-3:]
            for s in d.status
        )

    probe.spin_until(stale, 5.0, 'the stale-targets warning')
    reset = probe.node.create_client(Trigger, '/fish/sim/reset')
    assert reset.wait_for_service(timeout_sec=10)
    future = reset.call_async(Trigger.Request())
    probe.spin_until(future.done, 10.0, 'the reset reply')
    assert future.result().success
    n = len(odom)
    probe.spin_until(lambda: len(odom) > n + 2, 5.0, 'odom after reset')
    pos = odom[-1].pose.pose.position
    assert (pos.x, pos.y) == pytest.approx((1.5, 1.0), abs=0.01)
    assert abs(states[-1].position[4]) < 0.2


def test_faster_than_real_time_the_sim_drives_the_clock_and_the_cpg_follows_it(launch, probe):
    launch('sim', ['-p', 'real_time_factor:=5.0'])
    launch('cpg', ['-p', 'use_sim_time:=true'])
    clock = probe.subscribe(Clock, '/clock', 10)
    targets = probe.subscribe(JointState, '/fish/joint_targets', qos.TARGETS)
    probe.spin_until(lambda: len(clock) > 5 and len(targets) > 5, 20.0, '/clock and targets')
    # two seconds of simulated time (the rate the sim achieves is benchmarks/bench_sim.py's)
    c0 = convert.time_seconds(clock[-1].clock)

    def newest():
        return convert.time_seconds(targets[-1].header.stamp)

    probe.spin_until(lambda: newest() > c0 + 2.0, 60, "the cpg's stamps two simulated s on")
    stamps = np.array([convert.time_seconds(m.header.stamp) for m in targets])
    # the cpg's clock is the sim's: its stamps are sim time (the sim starts at 0, wall
    # time is 1.7e9 s), and it went on with that time past the sim's clock as first read
    assert stamps.max() < 1e6 and c0 < 1e6
    later = stamps[stamps >= c0]
    assert later.size > 20
    # its 50 Hz timer runs on that time: in order, and never more ticks than 50 a second of
    # it (a loaded machine may run a tick late or skip one, so no lower bound here)
    assert np.all(np.diff(later) > 0)
    assert later.size <= (later[-1] - later[0]) / 0.02 + 2


def test_a_bad_parameter_stops_a_node_at_start_up_with_the_reason():
    import subprocess
    import sys

    out = subprocess.run(
        [
            sys.executable,
            '-m',
            'fish_dynamics_sim.node',
            '--ros-args',
            '-p',
            'masses_kg:=[1.0, 2.0]',
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert 'bad parameter: masses_kg = [1, 2] contradicts the robot file' in out.stderr
    # a whole number is a float's value now (B:=1 starts the cpg); a word is not
    out = subprocess.run(
        [sys.executable, '-m', 'fish_cpg.node', '--ros-args', '-p', 'B:=fast'],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert "parameter 'B'" in out.stderr and 'a whole 2' in out.stderr


def test_fish_estop_holds_the_simulated_joints_at_zero_until_released(launch, probe):
    import subprocess
    import sys

    launch('sim')
    states = probe.subscribe(JointState, '/fish/joint_states', qos.SENSOR)
    pub = probe.node.create_publisher(JointState, '/fish/joint_targets', qos.TARGETS)
    probe.spin_until(lambda: states and pub.get_subscription_count(), 20.0, 'sim up')
    probe.node.create_timer(0.02, lambda: pub.publish(convert.joint_state([0, 0, 0, 0, 0.6])))
    probe.spin_until(lambda: states[-1].position[4] > 0.4, 5.0, 'the tail to follow')
    fish = [sys.executable, '-m', 'fish_bringup.cli', 'estop']
    on = subprocess.Popen(fish + ['on'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    probe.spin_until(lambda: on.poll() is not None, 20.0, 'fish estop on to finish')
    assert on.returncode == 0, on.stdout.read().decode()
    assert 'e-stop engaged' in on.stdout.read().decode()
    probe.spin_until(lambda: abs(states[-1].position[4]) < 0.05, 5.0, 'the tail back at 0')
    probe.spin_for(0.5)  # targets of 0.6 rad keep coming and are ignored
    assert abs(states[-1].position[4]) < 0.05
    off = subprocess.run(fish + ['off'], capture_output=True, text=True, timeout=30)
    assert off.returncode == 0, off.stderr
    probe.spin_until(lambda: states[-1].position[4] > 0.4, 5.0, 'the tail following again')


def test_the_sim_s_walls_stop_a_cruising_fish_and_diagnostics_count_the_contact(launch, probe):
    # fish_head 0.2 m from the wall x = 3 (its nose's surface about 0.1 m), cruising at it
    launch('sim', ['-p', 'initial_x:=2.7'])
    launch('cpg')  # cruising_straight from the start
    odom = probe.subscribe(Odometry, '/fish/odom', qos.RELIABLE)
    diag = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT)
    probe.spin_until(lambda: odom, 20.0, 'odom')

    def values():
        for d in reversed(diag):
            for s in d.status:
                if s.name.endswith('sim: dynamics'):
                    return {kv.key: kv.value for kv in s.values}
        return {}

    probe.spin_until(
        lambda: int(values().get('wall_contacts', 0)) >= 1,
        30.0,
        'a wall contact counted on /diagnostics',
    )
    # pushing against the wall
    probe.spin_until(
        lambda: float(values().get('wall_clearance_m', 'inf')) < 0.1,
        60.0,
        'the head against the wall',
    )
    probe.spin_for(2.0)  # and on pushing
    assert values()['walls'] == '3 x 2 m'
    assert float(values()['wall_clearance_m']) < 0.1
    # fish_head is the head's centre: whichever way the head lies against the wall (nose
    # first, 0.0975 m, or turned sideways by the push, its half-width 0.04 m), its surface
    # keeps the centre that far off, less the contact's few millimetres
    assert max(m.pose.pose.position.x for m in odom) < 3.0 - 0.04 + 0.005
