"""`fish analyze`'s metrics for biologists on a tracked run: the tail-beat amplitude from the
body markers, the Strouhal number and the slip ratio from the gait (issue 13, item 4).

The synthetic fish swims straight at a known speed U along a heading of 0.5 rad and sweeps
only its last joint, alpha_5 = a sin(2 pi f t); every other joint stays at 0. Its tail tip
then sits L5 sin(alpha_5) off the body's line and its centre of mass m5 (L5 / 2)
sin(alpha_5) / M off it, so the tail's peak to peak across the swimming direction relative
to the CM is 2 L5 sin(a) (1 - m5 / (2 M)), the frames being sampled at the sweep's peaks.
"""

import csv
import json
import math

import numpy as np
import pytest

from fish_bringup.cli import main
from fish_msgs_py.gait import PRESETS
from fish_msgs_py.robot import load_robot

ROBOT = load_robot(None)
U, PSI, F, SWEEP = 0.12, 0.5, 1.25, 0.4  # m/s, rad, Hz, rad
RATE, DURATION = 200.0, 8.0  # frames a second (a peak every 0.8 s / 4 falls on a frame), s
K = PRESETS['cruising_straight'].k


def synthetic(rate=RATE):
    """Times, head poses and joint angles of the fish above."""
    t = np.arange(int(DURATION * rate)) / rate
    x = 0.5 + U * t * math.cos(PSI)
    y = 0.4 + U * t * math.sin(PSI)
    angles = np.zeros((t.size, ROBOT.n_joints))
    angles[:, -1] = SWEEP * np.sin(2 * math.pi * F * t)
    return t, x, y, np.full(t.size, PSI), angles


def expected():
    lengths, masses = ROBOT.lengths_m, ROBOT.masses_kg
    amplitude = 2 * lengths[-1] * math.sin(SWEEP) * (1 - masses[-1] / (2 * sum(masses)))
    wave_speed = 2 * math.pi * F * sum(lengths[1:]) / K
    return {
        'tail_beat_amplitude_m': amplitude,
        'strouhal_number': F * amplitude / U,
        'slip_ratio': U / wave_speed,
    }


def write_track(path, joints=True, nan_every=None):
    t, x, y, yaw, angles = synthetic()
    header = ['t', 'found', 'x', 'y', 'yaw', 'vx', 'vy', 'yaw_rate', 'confidence']
    if joints:
        header += list(ROBOT.joints)
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(header)
        for i in range(t.size):
            row = [f'{t[i]:.6f}', 1, f'{x[i]:.9f}', f'{y[i]:.9f}', f'{yaw[i]:.9f}', 0, 0, 0, 1]
            if joints:
                a = angles[i].copy()
                if nan_every and i % nan_every == nan_every // 2:
                    a[2] = math.nan  # a marker missed: this frame gives no tail tip
                row += [f'{v:.12f}' for v in a]
            w.writerow(row)
    return path


def overall(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_analyze_measures_the_tail_beat_strouhal_and_slip_of_a_track_csv(tmp_path, capsys):
    # a frame in every 160 misses a joint, half-way between the sweep's peaks
    track = write_track(tmp_path / 'track.csv', nan_every=160)
    assert (
        main(
            [
                'analyze',
                str(track),
                '--gait',
                'cruising_straight',
                '--frequency',
                str(F),
                '-o',
                str(tmp_path / 'a'),
                '--json',
            ]
        )
        == 0
    )
    o = overall(capsys)
    assert o['mean_speed_m_s'] == pytest.approx(U, rel=1e-6)
    for key, value in expected().items():
        assert o[key] == pytest.approx(value, rel=1e-6), key
    assert o['tail_tip_samples'] == int(DURATION * RATE) - int(DURATION * RATE) // 160
    assert set(o['absent']) == {'cost_of_transport', 'mechanical_power_W'}
    assert 'simulation only' in o['absent']['cost_of_transport']
    assert (
        main(
            [
                'analyze',
                str(track),
                '--gait',
                'cruising_straight',
                '--frequency',
                str(F),
                '-o',
                str(tmp_path / 'b'),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert f'tail-beat amplitude: {expected()["tail_beat_amplitude_m"]:.4f} m' in text
    assert 'Strouhal number: ' in text and 'slip ratio: ' in text


def test_analyze_reports_what_the_track_lacks_as_absent_with_the_reason(tmp_path, capsys):
    track = write_track(tmp_path / 'head_only.csv', joints=False)
    assert (
        main(
            [
                'analyze',
                str(track),
                '--gait',
                'cruising_straight',
                '--frequency',
                str(F),
                '-o',
                str(tmp_path / 'a'),
                '--json',
            ]
        )
        == 0
    )
    o = overall(capsys)
    assert o['tail_beat_amplitude_m'] is None and o['strouhal_number'] is None
    assert 'fish track --body-markers' in o['absent']['tail_beat_amplitude_m']
    assert 'tail-beat amplitude' in o['absent']['strouhal_number']
    assert o['slip_ratio'] == pytest.approx(expected()['slip_ratio'], rel=1e-6)
    # without a gait the frequency and the wave number are unknown
    track = write_track(tmp_path / 'track.csv')
    assert main(['analyze', str(track), '-o', str(tmp_path / 'b'), '--json']) == 0
    o = overall(capsys)
    assert o['tail_beat_amplitude_m'] is not None
    assert o['strouhal_number'] is None and o['slip_ratio'] is None
    assert 'no gait frequency' in o['absent']['strouhal_number']
    assert 'no gait frequency' in o['absent']['slip_ratio']


def test_analyze_refuses_gait_options_that_do_not_fit(tmp_path, capsys):
    track = write_track(tmp_path / 'track.csv')
    assert (
        main(
            ['analyze', str(track), '--gait', 'c_turn', '--period', '2', '-o', str(tmp_path / 'a')]
        )
        == 2
    )
    assert '--frequency F' in capsys.readouterr().err
    assert main(['analyze', str(track), '--frequency', '2', '-o', str(tmp_path / 'a')]) == 2
    assert 'give --gait too' in capsys.readouterr().err
    assert main(['analyze', str(track), '--gait', 'no_such_gait', '-o', str(tmp_path / 'a')]) == 2
    assert 'no_such_gait' in capsys.readouterr().err


def test_analyze_of_a_bag_takes_the_tail_from_the_measured_joints_and_the_gait(tmp_path, capsys):
    pytest.importorskip('rosbags', reason='the bag is written with rosbags (the [ros] extra)')
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    t, x, y, yaw, angles = synthetic(rate=100.0)  # peaks every 0.2 s fall on a frame

    def header(s):
        stamp = T['builtin_interfaces/msg/Time'](
            sec=int(s), nanosec=int(round((s - int(s)) * 1e9))
        )
        return T['std_msgs/msg/Header'](stamp=stamp, frame_id='tank')

    bag = tmp_path / 'run'
    with Writer(bag, version=9) as w:
        gait = w.add_connection('/fish/gait', 'std_msgs/msg/String', typestore=ts)
        pose = w.add_connection('/fish/head_pose', 'geometry_msgs/msg/PoseStamped', typestore=ts)
        joints = w.add_connection(
            '/fish/measured_joint_states', 'sensor_msgs/msg/JointState', typestore=ts
        )
        w.write(
            gait,
            0,
            ts.serialize_cdr(
                T['std_msgs/msg/String'](data=f'{{frequency: {F}, k: {K!r}, M: 3.0}}'),
                'std_msgs/msg/String',
            ),
        )
        for i in range(t.size):
            ns = int(round(t[i] * 1e9)) + 1
            msg = T['geometry_msgs/msg/PoseStamped'](
                header=header(t[i]),
                pose=T['geometry_msgs/msg/Pose'](
                    position=T['geometry_msgs/msg/Point'](x=x[i], y=y[i], z=0.0),
                    orientation=T['geometry_msgs/msg/Quaternion'](
                        x=0.0, y=0.0, z=math.sin(yaw[i] / 2), w=math.cos(yaw[i] / 2)
                    ),
                ),
            )
            w.write(pose, ns, ts.serialize_cdr(msg, 'geometry_msgs/msg/PoseStamped'))
            js = T['sensor_msgs/msg/JointState'](
                header=header(t[i]),
                name=list(ROBOT.joints),
                position=angles[i],
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            w.write(joints, ns + 1, ts.serialize_cdr(js, 'sensor_msgs/msg/JointState'))
    assert main(['analyze', str(bag), '-o', str(tmp_path / 'a'), '--json']) == 0
    o = overall(capsys)
    assert o['mean_speed_m_s'] == pytest.approx(U, rel=1e-6)
    for key, value in expected().items():
        assert o[key] == pytest.approx(value, rel=1e-6), key
    assert main(['analyze', str(bag), '--gait', 'c_turn', '-o', str(tmp_path / 'b')]) == 2
    assert 'a bag records its gait' in capsys.readouterr().err
