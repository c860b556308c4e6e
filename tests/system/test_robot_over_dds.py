"""One robot description over DDS: the eel's eight joints from the cpg to the board."""

import subprocess
import sys

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from fish_msgs_py import qos
from fish_servo_driver.emulator import MaestroBoard, PtyEmulator


def test_the_eel_s_eight_joint_targets_reach_eight_channels_of_the_board(probe, launch, tmp_path):
    with PtyEmulator(MaestroBoard(), link=str(tmp_path / 'board')) as emu:
        launch('cpg', ['-p', 'robot:=eel'])
        launch('servo_driver', ['-p', 'robot:=eel', '-p', f'port:={emu.path}'])
        targets = probe.subscribe(JointState, '/fish/joint_targets', qos.TARGETS)
        probe.spin_until(lambda: len(targets) > 20, 30, 'joint targets of the eel')
        assert list(targets[-1].name) == [f'joint_{i}' for i in range(1, 9)]
        probe.spin_until(
            lambda: {r.channel for r in emu.board.commands('target')} == set(range(8)),
            30,
            'targets on channels 0-7',
        )

        # every channel beats (the wave runs down all eight joints)
        def beating():
            return [
                ch
                for ch in range(8)
                if np.ptp([r.value for r in emu.board.commands('target') if r.channel == ch]) > 0
            ]

        probe.spin_until(lambda: beating() == list(range(8)), 60, 'all eight channels beating')
        assert not [r for r in emu.board.commands('target') if r.channel >= 8]


@pytest.mark.parametrize(
    'node, params, reason',
    [
        ('sim', ['lengths_m:=[0.1, 0.1]'], 'lengths_m = [0.1, 0.1] contradicts the robot file'),
        (
            'cpg',
            ['robot:=eel', 'head_length:=0.115'],
            'head_length = 0.115 contradicts the robot file',
        ),
        ('tracker', ['marker_distance_m:=0.05'], 'marker_distance_m = 0.05 contradicts'),
        (
            'servo_driver',
            ['robot:=eel', 'channel:=[0, 1, 2, 3, 4]', 'port:=/dev/null'],
            'calibration: channel has 5 values for 8 joints',
        ),
        ('sim', ['robot:=/no/such/robot.yaml'], 'robot file /no/such/robot.yaml'),
    ],
)
def test_a_node_whose_parameters_contradict_the_robot_file_refuses_to_start(node, params, reason):
    from fish_bringup.processes import start_node

    args = []
    for p in params:
        args += ['-p', p]
    proc = start_node(node, args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out.decode()
    assert reason in out.decode()


def test_fish_up_passes_one_robot_to_every_node(fish_up, probe):
    run = fish_up('--robot', 'eel', '--without', 'sim_camera')
    run.wait_for('[fish up] ready', 60)
    assert 'robot eel' in run.text()
    states = probe.subscribe(JointState, '/fish/joint_states', qos.SENSOR)
    targets = probe.subscribe(JointState, '/fish/joint_targets', qos.TARGETS)
    probe.spin_until(lambda: states and targets, 30, 'joint states and targets')
    assert len(states[-1].name) == len(targets[-1].name) == 8  # the sim and the cpg: the eel
    assert run.stop() == 0
    out = subprocess.run(
        [sys.executable, '-m', 'fish_bringup.cli', 'up', '--robot', 'whale'],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 2 and 'robot file whale' in out.stderr
