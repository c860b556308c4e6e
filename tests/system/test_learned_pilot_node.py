"""The pilot node with ``controller: learned`` over real DDS: a policy file of another shape
is refused at start with both shapes; the shipped policy flies (gait commands published on
odom poses the test sends). One node process at a time; deadlines are waits, not bounds."""

import subprocess
import sys

import numpy as np
import pytest
import yaml
from nav_msgs.msg import Odometry
from std_msgs.msg import String

from fish_bringup.processes import start_node, stop_node
from fish_msgs_py import qos
from fish_msgs_py.units import yaw_quaternion
from fish_pilot.learned import ACTION_LIMITS, MlpPolicy, shipped_policy_path


def test_the_learned_pilot_node_refuses_a_wrong_policy_and_flies_the_shipped_one(probe, tmp_path):
    bad = MlpPolicy(
        [(np.zeros((4, 20)), np.zeros(4))], np.zeros(20), np.ones(20), meta={'task': 'goto'}
    ).save(tmp_path / 'bad.npz')
    refused = subprocess.run(
        [
            sys.executable,
            '-m',
            'fish_pilot.node',
            '--ros-args',
            '-p',
            'controller:=learned',
            '-p',
            f'policy_file:={bad}',
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert refused.returncode != 0
    assert 'maps 20 observations to 4 actions; this pilot gives 16' in refused.stderr

    if not shipped_policy_path().is_file():
        pytest.skip('no trained policy is shipped (make learn trains one)')
    log_path = tmp_path / 'pilot.log'
    with open(log_path, 'wb') as log:
        proc = start_node(
            'pilot',
            ros_args=['-p', 'pose_source:=odom', '-p', 'controller:=learned'],
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        try:
            node = probe.node
            commands = probe.subscribe(String, '/fish/gait_command', qos.for_topic('gait_command'))
            states = probe.subscribe(String, '/fish/pilot/state', qos.for_topic('pilot/state'))
            odom = node.create_publisher(Odometry, '/fish/odom', qos.for_topic('odom'))
            ask = node.create_publisher(
                String, '/fish/pilot/command', qos.for_topic('pilot/command')
            )

            def send_pose():
                msg = Odometry()
                msg.header.stamp = node.get_clock().now().to_msg()
                msg.header.frame_id = 'tank'
                msg.pose.pose.position.x, msg.pose.pose.position.y = 1.0, 1.0
                q = yaw_quaternion(0.0)
                o = msg.pose.pose.orientation
                o.x, o.y, o.z, o.w = q
                odom.publish(msg)

            node.create_timer(1 / 30, send_pose)
            probe.spin_until(
                lambda: any('mode: idle' in s.data for s in states), 120, 'the pilot up'
            )
            # a command sent before the pilot's subscription is matched is lost: wait for
            # the match, and send it again until the pilot's state shows it taken
            probe.spin_until(lambda: ask.get_subscription_count() > 0, 120, 'the pilot')

            def taken():
                return any('mode: goto' in s.data for s in states)

            for _ in range(24):
                ask.publish(String(data='goto 2.2 1.3'))
                probe.spin_for(5.0)
                if taken() or commands:
                    break
            probe.spin_until(lambda: commands, 120, 'a gait command of the learned pilot')
            sent = yaml.safe_load(commands[0].data)
            assert sent['motion'] == 'cruising_straight'
            for name, (lo, hi) in ACTION_LIMITS.items():
                assert lo - 1e-3 <= sent[name] <= hi + 1e-3, (name, sent)
            probe.spin_until(
                lambda: any('controller: learned' in s.data for s in states), 60, 'the state'
            )
        finally:
            code = stop_node(proc)
    assert code == 0, log_path.read_text()
