"""The cpg node in its own process, driven over real DDS."""

import math
import os
import random
import subprocess
import sys

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip('rclpy', reason='system tests need the [ros] extra')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PolygonStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from fish_msgs_py import contract, convert, qos  # noqa: E402

pytestmark = pytest.mark.system

NS = contract.NAMESPACE


def topic(name):
    return f'{NS}/{name}'


def attach(probe):
    """Subscribe to the cpg's outputs and wait until it is up and listening for commands."""
    seen = {
        'gait': probe.subscribe(String, topic('gait'), qos.LATCHED),
        'targets': probe.subscribe(JointState, topic('joint_targets'), qos.TARGETS),
        'diag': probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT),
    }
    pub = probe.node.create_publisher(String, topic('gait_command'), qos.COMMAND)
    probe.spin_until(
        lambda: seen['gait'] and seen['targets'] and pub.get_subscription_count(),
        15.0,
        'the cpg node to come up',
    )
    return pub, seen


def gait_of(msg):
    return yaml.safe_load(msg.data)


def test_a_c_turn_command_changes_the_gait_and_the_joint_targets(cpg_node, probe):
    pub, seen = attach(probe)
    assert gait_of(seen['gait'][-1])['motion_class'] == 'cruising_straight'
    pub.publish(String(data='{motion: c_turn}'))
    probe.spin_until(
        lambda: gait_of(seen['gait'][-1])['motion_class'] == 'c_turn', 5.0, 'the c_turn gait'
    )
    gait = gait_of(seen['gait'][-1])
    assert (gait['B'], gait['M'], gait['R'], gait['driven_joints']) == (5, 5, 10, 2)
    n = len(seen['targets'])
    # the shape change (k, driven_joints) is blended over shape_transition_s = 0.5 s
    probe.spin_until(lambda: len(seen['targets']) > n + 60, 5.0, 'over a second of targets')
    for msg in seen['targets'][-20:]:
        assert list(msg.name) == list(contract.JOINT_NAMES)
        assert list(msg.position[:3]) == [0.0, 0.0, 0.0]  # only the last two driven
    assert max(abs(m.position[3]) for m in seen['targets'][-20:]) > 0.2


def test_all_outputs_are_published_with_the_contract_types(cpg_node, probe):
    _, seen = attach(probe)
    state = probe.subscribe(Float64MultiArray, topic('cpg_state'), qos.SENSOR)
    curve = probe.subscribe(PolygonStamped, topic('body_curve'), qos.SENSOR)
    marker = probe.subscribe(Marker, topic('body_curve_marker'), qos.SENSOR)
    probe.spin_until(lambda: state and curve and marker, 10.0, 'cpg_state, body_curve, marker')
    assert set(convert.labelled_array_dict(state[-1])) == {'b', 'm', 'phi', 'h_tail'}
    assert curve[-1].header.frame_id == contract.FRAME_FISH_HEAD
    points = convert.polygon_points(curve[-1])
    assert points.shape[0] >= 10 and points[0, 0] > 0 > points[-1, 0]
    assert marker[-1].type == Marker.LINE_STRIP
    # 50 Hz control rate, from the targets' own stamps (a loaded machine may delay or skip
    # a tick, so the median spacing, not a count per wall second)
    probe.spin_until(lambda: len(seen['targets']) > 60, 30, 'sixty targets')
    stamps = [convert.time_seconds(m.header.stamp) for m in seen['targets']]
    gaps = np.diff(stamps)
    assert np.all(gaps > 0)  # in order, never twice the same
    assert np.median(gaps) == pytest.approx(0.02, abs=0.003)


def test_fish_gait_applies_a_preset_and_prints_the_resolved_gait(cpg_node, probe):
    _, seen = attach(probe)
    out = subprocess.run(
        [sys.executable, '-m', 'fish_bringup.cli', 'gait', 's_turn', '--timeout', '20'],
        capture_output=True,
        text=True,
        timeout=60,
        env=os.environ.copy(),
    )
    assert out.returncode == 0, out.stderr
    printed = yaml.safe_load(out.stdout)
    assert printed['motion_class'] == 's_turn'
    assert (printed['B'], printed['M'], printed['R']) == (3.0, 3.0, 0.5)
    probe.spin_until(
        lambda: gait_of(seen['gait'][-1])['motion_class'] == 's_turn',
        5.0,
        'the latched gait to show s_turn',
    )


def test_fish_gait_prints_the_refusal_and_exits_1(cpg_node, probe):
    attach(probe)
    # R = -1 fails the gait's own rule; driven_joints = 9 the range the descriptor states
    # (the robot's five joints), checked by rclpy with its own words
    for text, field in (
        ('{R: -1}', "'R'"),
        ('{driven_joints: 9}', 'driven_joints out of range. Min: 0, Max: 5'),
    ):
        out = subprocess.run(
            [sys.executable, '-m', 'fish_bringup.cli', 'gait', text, '--timeout', '20'],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert out.returncode == 1
        assert 'refused' in out.stderr and field in out.stderr


def test_fish_gait_without_a_node_says_so_and_exits_2():
    out = subprocess.run(
        [
            sys.executable,
            '-m',
            'fish_bringup.cli',
            'gait',
            'c_turn',
            '--timeout',
            '1',
            '--node',
            '/nobody/cpg',
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert 'no cpg node answered at /nobody/cpg' in out.stderr


BAD_COMMANDS = [
    ('{B: .nan}', "'B'"),
    ('{R: -1}', "'R'"),
    ('{motion: flip}', 'unknown motion preset'),
    ('{X: 1}', "'X'"),
    ('not yaml: [', 'not valid YAML'),
    (
        bytes(random.Random(7).getrandbits(8) for _ in range(10240)).decode('latin-1'),
        'gait command',
    ),
]


def test_bad_commands_are_refused_with_a_reason_and_the_gait_goes_on(cpg_node, probe, node_log):
    pub, seen = attach(probe)
    pub.publish(String(data='c_turn'))
    probe.spin_until(lambda: gait_of(seen['gait'][-1])['motion_class'] == 'c_turn', 5.0, 'c_turn')
    n_gaits = len(seen['gait'])
    for text, reason in BAD_COMMANDS:
        pub.publish(String(data=text))

        def refused(reason=reason):
            return any(
                s.level == s.WARN and 'refused' in s.message and reason in s.message
                for d in seen['diag']
                for s in d.status
            )

        probe.spin_until(refused, 5.0, f'the refusal naming {reason}')
    # the diagnostics from the last refusal on (checked below, after the waits between)
    after_refusals = len(seen['diag'])
    # nothing changed: no new gait, targets keep flowing, a late joiner gets c_turn
    n = len(seen['targets'])
    probe.spin_until(lambda: len(seen['targets']) > n + 10, 5.0, 'targets after the refusals')
    assert len(seen['gait']) == n_gaits
    late = probe.subscribe(String, topic('gait'), qos.LATCHED)
    probe.spin_until(lambda: late, 5.0, 'the latched gait for a late subscriber')
    assert gait_of(late[-1])['motion_class'] == 'c_turn'
    assert cpg_node.poll() is None
    log = node_log.read_text(errors='replace')
    assert log.count('gait command refused') == len(BAD_COMMANDS)
    # the last refusal stays WARN on the 1 Hz diagnostics for a while (REFUSAL_WARN_S; the
    # return to OK is tests/fish_msgs_py/test_diagnostics.py's, on a made-up clock)
    # the two that came next after it was seen, so the waits above cannot use that up
    n = after_refusals
    probe.spin_until(lambda: len(seen['diag']) >= n + 2, 10.0, 'two more diagnostics')
    assert all(
        s.level == s.WARN and BAD_COMMANDS[-1][1] in s.message
        for d in seen['diag'][n : n + 2]
        for s in d.status
    )


def test_parameters_carry_descriptors_and_go_through_the_same_validation(cpg_node, probe):
    from rcl_interfaces.srv import DescribeParameters, SetParameters
    from rclpy.parameter import Parameter

    _, topics = attach(probe)
    describe = probe.node.create_client(DescribeParameters, f'{NS}/cpg/describe_parameters')
    setter = probe.node.create_client(SetParameters, f'{NS}/cpg/set_parameters')
    assert describe.wait_for_service(timeout_sec=10) and setter.wait_for_service(timeout_sec=10)

    def call(client, request):
        future = client.call_async(request)
        probe.spin_until(future.done, 10.0, 'a service reply')
        return future.result()

    names = ['B', 'R', 'frequency', 'driven_joints', 'link_lengths', 'control_rate']
    reply = call(describe, DescribeParameters.Request(names=names))
    by_name = {d.name: d for d in reply.descriptors}
    assert by_name['frequency'].floating_point_range[0].to_value == 10.0
    assert 'Hz' in by_name['frequency'].description
    assert by_name['driven_joints'].integer_range[0].from_value == 0
    assert by_name['link_lengths'].read_only
    # the gait's rule R > 0: its range starts at the smallest value accepted, so rclpy
    # refuses R = 0 itself (`ros2 param describe` shows that minimum)
    assert by_name['R'].floating_point_range[0].from_value == math.nextafter(0.0, 1.0)
    reply = call(
        setter, SetParameters.Request(parameters=[Parameter('R', value=0.0).to_parameter_msg()])
    )
    assert not reply.results[0].successful
    assert 'Parameter R out of range' in reply.results[0].reason
    reply = call(
        setter,
        SetParameters.Request(parameters=[Parameter('frequency', value=20.0).to_parameter_msg()]),
    )
    assert not reply.results[0].successful
    reply = call(
        setter,
        SetParameters.Request(parameters=[Parameter('frequency', value=2.0).to_parameter_msg()]),
    )
    assert reply.results[0].successful
    # a whole number for a float (`ros2 param set /fish/cpg frequency 1`) is taken as 1.0,
    # then checked as any value: the range still refuses 20
    reply = call(
        setter,
        SetParameters.Request(parameters=[Parameter('frequency', value=1).to_parameter_msg()]),
    )
    assert reply.results[0].successful, reply.results[0].reason
    reply = call(
        setter,
        SetParameters.Request(parameters=[Parameter('frequency', value=20).to_parameter_msg()]),
    )
    assert not reply.results[0].successful
    from rcl_interfaces.srv import GetParameters

    getter = probe.node.create_client(GetParameters, f'{NS}/cpg/get_parameters')
    assert getter.wait_for_service(timeout_sec=10)
    value = call(getter, GetParameters.Request(names=['frequency'])).values[0]
    assert (value.type, value.double_value) == (Parameter.Type.DOUBLE.value, 1.0)
    # the descriptors state the real limits: R's open end, driven_joints up to the robot's
    reply = call(describe, DescribeParameters.Request(names=['R', 'driven_joints']))
    r, driven = reply.descriptors
    assert '> 0' in r.additional_constraints
    assert driven.integer_range[0].to_value == 5  # the prototype's joints
    # the refusals keep the cpg's /diagnostics at WARN, with the last one's reason
    probe.spin_until(
        lambda: any(
            s.level == b'\x01'
            and 'parameter refused' in s.message
            and 'frequency = 20' in s.message
            for m in topics['diag']
            for s in m.status
            if s.name.startswith(f'{NS}/cpg')
        ),
        60,
        'the cpg at WARN for the refused parameter',
    )


def test_the_motion_parameter_sets_the_start_up_preset_and_explicit_fields_win(launch, probe):
    from std_msgs.msg import String as Str

    from fish_msgs_py import qos as q

    # frequency:=2, a whole number, is taken for the float 2.0 (rclpy alone refuses it)
    launch('cpg', ['-p', 'motion:=c_turn', '-p', 'frequency:=2'])
    gaits = probe.subscribe(Str, '/fish/gait', q.LATCHED)
    probe.spin_until(lambda: gaits, 20, 'the latched gait')
    text = gaits[-1].data
    assert 'motion_class: c_turn' in text and 'frequency: 2.0' in text
    assert 'driven_joints: 2' in text


def test_an_unknown_start_up_motion_stops_the_cpg_with_the_reason():
    import subprocess

    from fish_bringup.processes import start_node

    proc = start_node(
        'cpg', ['-p', 'motion:=backflip'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "parameter 'motion' must be a preset" in out.decode()


def test_a_best_gait_file_starts_the_cpg_and_fish_gait_file_applies_it(launch, probe, tmp_path):
    # best_gait.yaml as fish optimize writes it: a ROS parameter file of every gait field
    best = tmp_path / 'best_gait.yaml'
    best.write_text(
        yaml.safe_dump(
            {
                '/**': {
                    'ros__parameters': {
                        'B': 0.0,
                        'M': 4.5,
                        'R': 1.0,
                        'k': 1.6,
                        'frequency': 1.2,
                        'k_b': 10.0,
                        'k_m': 10.0,
                        'c0': 0.0,
                        'c1': 0.19,
                        'c2': 0.2,
                        'driven_joints': 0,
                    }
                }
            }
        )
    )
    launch('cpg', ['--params-file', str(best)])
    gaits = probe.subscribe(String, topic('gait'), qos.LATCHED)
    probe.spin_until(lambda: gaits, 20, 'the latched gait')
    g = gait_of(gaits[-1])
    assert (g['M'], g['k'], g['frequency'], g['c1']) == (4.5, 1.6, 1.2, 0.19)
    # and fish gait --file of a plain mapping, while it runs
    turn = tmp_path / 'turn.yaml'
    turn.write_text('motion: c_turn\nfrequency: 0.8\n')
    out = subprocess.run(
        [sys.executable, '-m', 'fish_bringup.cli', 'gait', '--file', str(turn), '--timeout', '20'],
        capture_output=True,
        text=True,
        timeout=60,
        env=os.environ.copy(),
    )
    assert out.returncode == 0, out.stderr
    probe.spin_until(
        lambda: (
            gait_of(gaits[-1])['motion_class'] == 'c_turn'
            and gait_of(gaits[-1])['frequency'] == 0.8
        ),
        10,
        'the c_turn from the file',
    )
