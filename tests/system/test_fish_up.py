"""`fish up` over real DDS: ready, commanded, swapped to hardware, respawning, stopping."""

import math
import os
import signal
import subprocess
import sys
import time

import pytest
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from fish_msgs_py import qos, units

NO_CAMERA = ['--without', 'sim_camera']


def yaw_of(msg):
    return units.yaw_of(msg.pose.pose.orientation)


def stamp_of(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def fish(*args, timeout=120):
    if args[0] == 'gait' and '--timeout' not in args:  # its 10 s is short for a busy machine
        args = (*args, '--timeout', '60')
    return subprocess.run(
        [sys.executable, '-m', 'fish_bringup.cli', *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_the_hardware_backend_with_the_emulator_needs_no_other_change(fish_up, probe):
    run = fish_up('--backend', 'hardware', '--port', 'emulator')
    run.wait_for('[fish up] ready', 30)
    assert run.pids('fish_dynamics_sim') == [] and run.pids('fish_servo_driver.node')
    assert run.pids('fish_servo_driver.emulator')
    states = probe.subscribe(JointState, '/fish/joint_states', qos.SENSOR)
    probe.spin_until(lambda: len(states) > 20, 15, 'joint states from the servo driver')
    positions = [max(abs(p) for p in s.position) for s in states[-20:]]
    assert max(positions) > 0.05  # the fish is beating its tail on the emulated board
    out = fish('gait', 's_turn')
    assert out.returncode == 0, out.stderr
    run.stop()
    assert 'servo link connected: ' in run.text()
    assert run.pids() == []


def test_ctrl_c_of_fish_up_leaves_the_servo_board_limp(fish_up, tmp_path):
    import numpy as np

    from fish_servo_driver.emulator import MaestroBoard, PtyEmulator

    with PtyEmulator(MaestroBoard(), link=str(tmp_path / 'board')) as emu:
        run = fish_up('--backend', 'hardware', '--port', emu.path)
        run.wait_for('[fish up] ready', 60)
        deadline = time.monotonic() + 30
        while len(emu.board.commands('target')) < 200 and time.monotonic() < deadline:
            time.sleep(0.05)  # the fish swims on the board for a while
        assert run.stop() == 0, run.text()
        assert 'stopped: servos ramped to neutral, then pulses off' in run.text()
        targets = emu.board.commands('target')
        frames = np.array(
            [[r.value / 4.0 for r in targets if r.channel == ch] for ch in range(5)]
        ).T
    assert np.all(frames[-1] == 0.0)  # pulses off on every channel
    assert np.all(frames[-2] == 1500.0)  # after neutral (the default calibration)
    # 20 rad/s * 2000/pi us/rad / 100 Hz: one frame's largest step, us
    assert np.all(np.abs(np.diff(frames[:-1], axis=0)) <= 20.0 * 2000.0 / np.pi / 100.0 + 0.25)


@pytest.fixture(scope='module')
def swimming(module_fish_up):
    """One `fish up` (no camera) for the two tests below, in their order: the respawn test
    leaves it swimming with a respawned cpg, and the last test stops it with SIGINT."""
    run = module_fish_up(*NO_CAMERA)
    run.wait_for('[fish up] ready', 60)  # how soon: the note's figures, not a bound here
    return run


def test_a_killed_node_is_respawned_and_the_fish_swims_on(swimming, probe):
    run = swimming
    assert len(run.pids('fish_')) == 4  # cpg, tracker, pilot, sim
    targets = probe.subscribe(JointState, '/fish/joint_targets', qos.TARGETS)
    gaits = probe.subscribe(String, '/fish/gait', qos.LATCHED)
    probe.spin_until(lambda: targets and gaits, 10, 'joint targets and the gait')
    assert 'motion_class: cruising_straight' in gaits[-1].data  # the start-up gait
    assert fish('gait', '{motion: s_turn, frequency: 1.5}').returncode == 0
    probe.spin_until(lambda: gaits and 'frequency: 1.5' in gaits[-1].data, 10, 'the new gait')
    gaits_before = len(gaits)
    (old,) = run.pids('fish_cpg.node')
    os.kill(old, signal.SIGKILL)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        new = [p for p in run.pids('fish_cpg.node') if p != old]
        if new:
            break
        time.sleep(0.02)
    assert new, run.text()
    n = len(targets)
    probe.spin_until(lambda: len(targets) > n + 10, 10, 'joint targets from the new cpg')
    probe.spin_until(lambda: len(gaits) > gaits_before, 10, "the respawned cpg's gait")
    assert 'frequency: 1.5' in gaits[-1].data and 'motion_class: s_turn' in gaits[-1].data
    assert 'cpg exited with -9: restarting' in run.text()


def test_commanded_from_another_process_and_all_gone_after_sigint(swimming, probe):
    run = swimming  # after the respawn test: its cpg is the respawned one
    assert len(run.pids('fish_')) == 4  # cpg, tracker, pilot, sim
    odom = probe.subscribe(Odometry, '/fish/odom', qos.RELIABLE)
    gaits = probe.subscribe(String, '/fish/gait', qos.LATCHED)
    probe.spin_until(lambda: odom and gaits, 10, 'odom and the gait')
    out = fish('gait', 'c_turn')
    assert out.returncode == 0, out.stderr
    probe.spin_until(lambda: 'motion_class: c_turn' in gaits[-1].data, 30, 'the c_turn gait')
    # the turn over 2 s of the sim's stamps, from 2 s after the gait came: on a busy machine
    # the sim runs slower than the wall clock, and a wall-clock window saw less of the turn
    t0 = stamp_of(odom[-1])
    probe.spin_until(lambda: stamp_of(odom[-1]) >= t0 + 4.0, 120, '4 s of sim time')
    at = [stamp_of(m) for m in odom]
    a = odom[next(i for i, t in enumerate(at) if t >= t0 + 2.0)]
    b = odom[next(i for i, t in enumerate(at) if t >= t0 + 4.0)]
    assert stamp_of(b) - stamp_of(a) == pytest.approx(2.0, abs=0.05)
    turn = units.wrap_angle(yaw_of(b) - yaw_of(a))
    assert turn < -math.radians(20)  # clockwise: the c_turn has B > 0
    run.proc.send_signal(signal.SIGINT)
    run.proc.wait(30)
    # fish up returns after its children are gone: none is left, none had to be killed
    assert run.pids() == []
    assert run.proc.returncode == 0
    assert 'sim exit 0' in run.text() and 'cpg exit 0' in run.text()


def test_a_node_that_keeps_dying_makes_fish_up_give_up_loudly(fish_up, tmp_path):
    bad = tmp_path / 'system.yaml'
    broken = tmp_path / 'broken.yaml'
    broken.write_text('/**:\n  ros__parameters:\n    dt: -1.0\n')  # refused at start-up
    bad.write_text(
        f'namespace: /fish\nnodes: {{}}\nbackends:\n  sim:\n    sim: '
        f'{{params: {broken}}}\n  hardware: {{}}\n'
    )
    run = fish_up('--params', bad, '--ready-timeout', '60')
    run.proc.wait(60)
    assert run.proc.returncode == 1
    assert 'restarted 5 times in the last 60 s: giving up' in run.text()
    assert run.pids() == []


def test_bad_options_are_refused_before_anything_starts(tmp_path):
    out = fish('up', '--nodes', 'cpg,camera')
    assert out.returncode == 2 and "--nodes names ['camera']" in out.stderr
    out = fish('up', '--port', 'emulator')
    assert out.returncode == 2 and '--port is for --backend hardware' in out.stderr
    out = fish('up', '--params', str(tmp_path / 'none.yaml'))
    assert out.returncode == 2 and 'No such file' in out.stderr


def test_a_recorded_run_replays_through_the_sim_onto_its_own_path(fish_up, tmp_path):
    import json

    bag = tmp_path / 'run'
    # at rest and straight (M = 0, B = 0) until the gait command: the replay starts from
    # rest too, so the two runs start alike
    # open water, live and replayed: a run that lasts long (a loaded machine stretched one to
    # 28 s) reaches a wall, and a contact parts two runs that differ by a millimetre
    run = fish_up(
        '--record',
        bag,
        '--record-exclude',
        '/camera/image_raw',
        '--set',
        'cpg.M=0.0',
        '--set',
        'sim.walls=false',
    )
    run.wait_for('[fish up] ready', 30)
    time.sleep(2.0)  # at rest, recorded
    assert fish('gait', 'cruising_turn').returncode == 0
    time.sleep(6.0)
    assert run.stop() == 0
    assert 'bag closed' in run.text()
    out = fish(
        'simulate',
        '--from-bag',
        str(bag),
        '--output',
        str(tmp_path / 'replay'),
        '--set',
        'walls=false',
        '--json',
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)['replay']
    assert report['compared_with'] == '/fish/head_pose'
    assert report['targets'] > 100  # 50 Hz for 8 s, less what a busy machine skips
    # the same model from the same start: the paths agree to a few millimetres (measured:
    # rms 7 mm, final 20 mm after 28 s recorded on a loaded machine, where the live sim's
    # steps meet the targets less evenly); the final gap grows with the run
    assert report['gap_rms_m'] < 0.015, report
    assert report['gap_final_m'] < 0.01 + 0.001 * report['duration_s'], report
    assert (tmp_path / 'replay' / 'replay.png').exists()
