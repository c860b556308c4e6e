"""`fish analyze --midline` on recorded sim runs: bags written here (no DDS) from the offline
simulator fed 50 Hz joint targets through the sim node's own TargetRamp, with the stamps a
`fish up --record` bag has. The lag is the ramp's one interval; a servo speed limit lowers
the amplitude ratio as a brute-force rate limiter of the same targets predicts."""

import json
import math

import numpy as np
import pytest

from fish_bringup.cli import main
from fish_dynamics_sim.model import build_model
from fish_dynamics_sim.realtime import TargetRamp
from fish_dynamics_sim.simulator import Simulator
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py.gait import PRESETS

pytest.importorskip('rosbags', reason='bags are written with rosbags (the [ros] extra)')
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
RATE_HZ = 50.0  # the cpg's control_rate
START = 1000.0  # ROS time of the run's start, s
DURATION = 7.0
NAMES = [f'joint_{i + 1}' for i in range(5)]


def stamp(t):
    sec = int(math.floor(t))
    return T['builtin_interfaces/msg/Time'](sec=sec, nanosec=int(round((t - sec) * 1e9)))


def joint_state(t, positions, names=NAMES):
    return TS.serialize_cdr(
        T['sensor_msgs/msg/JointState'](
            header=T['std_msgs/msg/Header'](stamp=stamp(t), frame_id=''),
            name=list(names),
            position=np.asarray(positions, dtype=float),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        ),
        'sensor_msgs/msg/JointState',
    )


def sim_run(servo_speed=0.0, gait='cruising_straight'):
    """(target times, targets, ramp series, trajectory) of a run from rest: targets sampled at
    50 Hz from the generator, each placed by the sim's TargetRamp (linear interpolation: the
    value reached one interval after its stamp)."""
    times, table = gait_targets(PRESETS[gait], DURATION, rate_hz=RATE_HZ)
    ramp = TargetRamp(5, t=0.0, interval=1.0 / RATE_HZ, keep=times.size + 1)
    for t, row in zip(times, table, strict=True):
        ramp.add(t, row)
    ramp_t, ramp_v = ramp.series()
    sim = Simulator(build_model({'walls': 0.0, 'servo_max_speed_rad_s': servo_speed}))
    traj = sim.run(ramp_t, ramp_v, DURATION, record_dt=1.0 / RATE_HZ)
    return times, table, (ramp_t, ramp_v), traj


def write_bag(
    path, times, table, traj=None, gait='cruising_straight', states_topic=None, states=None
):
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c_gait = w.add_connection('/fish/gait', 'std_msgs/msg/String', typestore=TS)
        w.write(
            c_gait,
            int(START * 1e9),
            TS.serialize_cdr(
                T['std_msgs/msg/String'](
                    data=f'{{motion: {gait}, frequency: {PRESETS[gait].frequency}, motion_class: '
                    f'{gait}}}'
                ),
                'std_msgs/msg/String',
            ),
        )
        c_t = w.add_connection('/fish/joint_targets', 'sensor_msgs/msg/JointState', typestore=TS)
        for t, row in zip(times, table, strict=True):
            w.write(c_t, int((START + t) * 1e9) + 1, joint_state(START + t, row))
        if traj is not None:
            c_s = w.add_connection(
                '/fish/joint_states', 'sensor_msgs/msg/JointState', typestore=TS
            )
            for t, row in zip(traj.t, traj.joint_angles()[0], strict=True):
                w.write(c_s, int((START + t) * 1e9) + 2, joint_state(START + t, row))
        if states is not None:
            c_m = w.add_connection(states_topic, 'sensor_msgs/msg/JointState', typestore=TS)
            for t, row in zip(*states, strict=True):
                w.write(c_m, int((START + t) * 1e9) + 3, joint_state(START + t, row))
    return path


def run_midline(bag, out, *extra):
    assert main(['analyze', str(bag), '--midline', '-o', str(out), *extra]) == 0
    return json.loads((out / 'midline.json').read_text())


def test_the_lag_is_the_one_interval_of_the_sims_linear_ramp(tmp_path, capsys):
    times, table, _, traj = sim_run()
    bag = write_bag(tmp_path / 'run', times, table, traj)
    report = run_midline(bag, tmp_path / 'out')
    (motion,) = report['motions']
    assert report['measured'] == '/fish/joint_states'
    assert motion['motion'] == 'cruising_straight' and motion['cycles'] == 3
    assert motion['window_s'][1] - motion['window_s'][0] == pytest.approx(3.0)
    for j in motion['joints']:
        assert j['lag_s'] == pytest.approx(1.0 / RATE_HZ, abs=0.005), j
        assert j['amplitude_ratio'] == pytest.approx(1.0, abs=0.02), j
        # the error of a 20 ms lag is about the angle's rate times 20 ms
        assert j['rms_error_rad'] < 0.2 * j['commanded_amplitude_rad']
    assert len(motion['phases']) == 8
    assert (tmp_path / 'out' / 'midline.png').stat().st_size > 10_000
    text = capsys.readouterr().out
    assert 'lag (ms)' in text and 'joint_5' in text


def fundamental_amplitude(t, x, f):
    """|2 mean(x e^(-i w t))| over samples evenly spread over whole cycles."""
    return 2 * abs(np.mean((x - x.mean()) * np.exp(-2j * math.pi * f * t)))


def test_a_servo_speed_limit_lowers_the_amplitude_ratio_as_the_limit_predicts(tmp_path):
    v = 2.0  # rad/s: joint_1 stays under it (1.5 rad/s at most), joint_5 needs 8.7
    times, table, (ramp_t, ramp_v), traj = sim_run(servo_speed=v)
    report = run_midline(write_bag(tmp_path / 'run', times, table, traj), tmp_path / 'out')
    (motion,) = report['motions']
    t0, t1 = (w - START for w in motion['window_s'])  # the bag's stamps start at START
    # the prediction: the ramped targets through a brute-force rate limiter at 0.1 ms
    dt = 1e-4
    t = np.arange(0.0, DURATION + dt / 2, dt)
    target = np.column_stack([np.interp(t, ramp_t, ramp_v[:, j]) for j in range(5)])
    out = np.empty_like(target)
    out[0] = target[0]
    for i in range(1, t.size):
        out[i] = out[i - 1] + np.clip(target[i] - out[i - 1], -v * dt, v * dt)
    keep = (t >= t0) & (t < t1 - dt / 2)
    keep_c = (times >= t0 - 1e-9) & (times < t1 - 1e-9)
    ratios = []
    for j, got in enumerate(motion['joints']):
        predicted = fundamental_amplitude(t[keep], out[keep, j], 1.0) / fundamental_amplitude(
            times[keep_c], table[keep_c, j], 1.0
        )
        ratios.append(got['amplitude_ratio'])
        print(f'{got["joint"]}: ratio {got["amplitude_ratio"]:.4f}, predicted {predicted:.4f}')
        assert got['amplitude_ratio'] == pytest.approx(predicted, abs=0.01), (j, predicted)
    assert ratios[0] > 0.97 and ratios[-1] < 0.7  # the limit bites where the rate is high
    assert all(np.diff(ratios) < 0)


def test_measured_joint_states_are_preferred_and_joints_not_seen_are_skipped(tmp_path):
    times, table, _, traj = sim_run()
    seen = traj.joint_angles()[0].copy()
    seen[::3, 2] = np.nan  # joint_3's marker hidden in every third frame
    seen[:, 4] = np.nan  # the tail never seen
    bag = write_bag(
        tmp_path / 'run',
        times,
        table,
        traj,
        states_topic='/fish/measured_joint_states',
        states=(traj.t, seen),
    )
    report = run_midline(bag, tmp_path / 'out')
    assert report['measured'] == '/fish/measured_joint_states'
    joints = report['motions'][0]['joints']
    assert joints[2]['lag_s'] == pytest.approx(0.02, abs=0.005)
    assert joints[4]['lag_s'] is None and joints[4]['measured_samples'] == 0
    # --measured picks the other topic
    other = run_midline(bag, tmp_path / 'out2', '--measured', '/fish/joint_states')
    assert other['measured'] == '/fish/joint_states'
    assert other['motions'][0]['joints'][4]['lag_s'] == pytest.approx(0.02, abs=0.005)


def test_a_bag_without_joint_targets_is_refused_with_the_reason(tmp_path, capsys):
    _, _, _, traj = sim_run()
    path = tmp_path / 'no_targets'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection('/fish/joint_states', 'sensor_msgs/msg/JointState', typestore=TS)
        for t, row in zip(traj.t, traj.joint_angles()[0], strict=True):
            w.write(c, int((START + t) * 1e9), joint_state(START + t, row))
    assert main(['analyze', str(path), '--midline', '-o', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert 'has no /fish/joint_targets' in err and 'commanded joint angles' in err
    assert not (tmp_path / 'o' / 'midline.json').exists()


def test_a_bag_without_measured_angles_or_a_whole_cycle_is_refused(tmp_path, capsys):
    times, table, _, _ = sim_run()
    bag = write_bag(tmp_path / 'targets_only', times, table)
    assert main(['analyze', str(bag), '--midline', '-o', str(tmp_path / 'o')]) == 2
    assert 'has no /fish/joint_states' in capsys.readouterr().err
    short = times < 0.5
    _, _, _, traj = sim_run()
    bag = write_bag(tmp_path / 'short', times[short], table[short], traj)
    assert main(['analyze', str(bag), '--midline', '-o', str(tmp_path / 'o')]) == 2
    assert 'no motion lasted a whole period' in capsys.readouterr().err


def test_each_motion_of_a_run_is_compared_on_its_own(tmp_path):
    schedule = [(0.0, PRESETS['cruising_straight']), (4.0, PRESETS['c_turn'])]
    duration = 9.0
    times, table = gait_targets(schedule, duration, rate_hz=RATE_HZ)
    ramp = TargetRamp(5, t=0.0, interval=1.0 / RATE_HZ, keep=times.size + 1)
    for t, row in zip(times, table, strict=True):
        ramp.add(t, row)
    sim = Simulator(build_model({'walls': 0.0}))
    traj = sim.run(*ramp.series(), duration, record_dt=1.0 / RATE_HZ)
    path = tmp_path / 'two'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c_gait = w.add_connection('/fish/gait', 'std_msgs/msg/String', typestore=TS)
        for start, name in ((0.0, 'cruising_straight'), (4.0, 'c_turn')):
            w.write(
                c_gait,
                int((START + start) * 1e9),
                TS.serialize_cdr(
                    T['std_msgs/msg/String'](data=f'{{frequency: 1.0, motion_class: {name}}}'),
                    'std_msgs/msg/String',
                ),
            )
        c_t = w.add_connection('/fish/joint_targets', 'sensor_msgs/msg/JointState', typestore=TS)
        for t, row in zip(times, table, strict=True):
            w.write(c_t, int((START + t) * 1e9) + 1, joint_state(START + t, row))
        c_s = w.add_connection('/fish/joint_states', 'sensor_msgs/msg/JointState', typestore=TS)
        for t, row in zip(traj.t, traj.joint_angles()[0], strict=True):
            w.write(c_s, int((START + t) * 1e9) + 2, joint_state(START + t, row))
    report = run_midline(path, tmp_path / 'out')
    first, second = report['motions']
    assert (first['motion'], second['motion']) == ('cruising_straight', 'c_turn')
    assert first['window_s'][1] == pytest.approx(START + 4.0)
    assert second['window_s'][1] <= START + duration + 1e-9
    assert all(j['lag_s'] == pytest.approx(0.02, abs=0.005) for j in first['joints'])
    # the c_turn drives only the last two joints: the others have no lag to report
    assert [j['lag_s'] is None for j in second['joints']] == [True, True, True, False, False]
    for j in second['joints'][3:]:
        assert j['lag_s'] == pytest.approx(0.02, abs=0.005)
        assert j['amplitude_ratio'] == pytest.approx(1.0, abs=0.02)
    assert (tmp_path / 'out' / 'midline.png').stat().st_size > 10_000
