"""`fish fit` from the command line: a metrics table, a bag and a track CSV, all measured on
the simulator with known coefficients; the outputs; and bad input refused before any work."""

import csv
import json
import math

import numpy as np
import pytest

from fish_bringup.cli import main
from fish_bringup.fit_cli import load_measurements
from fish_dynamics_sim import fit as F
from fish_dynamics_sim.simulator import Simulator
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py.gait import PRESETS

pytest.importorskip('rosbags', reason='bags are written with rosbags (the [ros] extra)')
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)
TRUE_C_D = 0.5  # the default is 0.2


def measured_table(path):
    """A metrics CSV of four swims simulated with C_D = 0.5 (no noise)."""
    gaits = [
        ('c_turn', 1.0),
        ('cruising_turn', 1.2),
        ('small_radius_turn', 0.8),
        ('cruising_straight', 1.0),
    ]
    cases = [
        F.Case(f'{g}@{f}', {}, gait=PRESETS[g].replace(frequency=f), duration=10.0, period=1 / f)
        for g, f in gaits
    ]
    got = F.Evaluator(cases, ['C_D']).metrics([[TRUE_C_D]])[0]
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(
            [
                'gait',
                'frequency',
                'mean_speed_m_s',
                'mean_yaw_rate_deg_s',
                'turning_radius_m',
                'duration_s',
            ]
        )
        for (g, freq), m in zip(gaits, got, strict=True):
            straight = g == 'cruising_straight'
            w.writerow(
                [
                    g,
                    freq,
                    m['mean_speed_m_s'],
                    '' if straight else m['mean_yaw_rate_deg_s'],
                    '' if straight else m['turning_radius_m'],
                    10.0,
                ]
            )
    return path


def test_fish_fit_recovers_c_d_from_a_table_and_writes_its_files(tmp_path, capsys):
    table = measured_table(tmp_path / 'runs.csv')
    out = tmp_path / 'fit'
    assert main(['fit', str(table), '--free', 'C_D', '--set', 'K_p=100', '-o', str(out)]) == 0
    text = capsys.readouterr()
    assert 'C_D  0.2 ->' in text.out and 'RMS relative error' in text.out
    assert 'fit: ' in text.err  # progress
    report = json.loads((out / 'fit.json').read_text())
    (c_d,) = report['parameters']
    assert c_d['fitted'] == pytest.approx(TRUE_C_D, rel=0.02)
    assert c_d['lower'] == pytest.approx(0.02) and c_d['upper'] == pytest.approx(2.0)
    assert report['rms_relative_error_after'] < 0.01 < report['rms_relative_error_before']
    assert len(report['measurements']) == 4
    assert report['fixed'] == {'K_p': 100.0, 'walls': 0.0}
    assert (out / 'fit.png').stat().st_size > 10000
    # model.yaml: what fish simulate --model and fish-sim --params-file take
    model = F.read_model_file(out / 'model.yaml')
    assert model == {'K_p': 100.0, 'C_D': c_d['fitted']}
    a, b = tmp_path / 'a', tmp_path / 'b'
    assert (
        main(
            [
                'simulate',
                '--gait',
                'c_turn',
                '--duration',
                '6',
                '--model',
                str(out / 'model.yaml'),
                '--json',
                '-o',
                str(a),
            ]
        )
        == 0
    )
    via_model = json.loads(capsys.readouterr().out)
    assert (
        main(
            [
                'simulate',
                '--gait',
                'c_turn',
                '--duration',
                '6',
                '--set',
                f'C_D={c_d["fitted"]!r}',
                '--json',
                '-o',
                str(b),
            ]
        )
        == 0
    )
    via_set = json.loads(capsys.readouterr().out)
    assert via_model['mean_speed_m_s'] == via_set['mean_speed_m_s']


def test_a_fitted_link_value_goes_to_a_robot_file_that_fish_simulate_takes(tmp_path, capsys):
    table = measured_table(tmp_path / 'runs.csv')
    out = tmp_path / 'fit'
    assert (
        main(
            [
                'fit',
                str(table),
                '--free',
                'width_m.tail',
                '--set',
                'mass_kg.head=0.25',
                '--evaluations',
                '4',
                '-o',
                str(out),
            ]
        )
        == 0
    )
    report = json.loads((out / 'fit.json').read_text())
    (width,) = report['parameters']
    assert width['name'] == 'width_m.tail'
    assert width['start'] == pytest.approx(0.005, rel=1e-12)
    # the link values live in robot.yaml only: the sim node refuses link arrays that
    # contradict its robot file
    model = (out / 'model.yaml').read_text()
    assert 'width_m' not in model and 'mass_kg' not in model
    assert F.read_model_file(out / 'model.yaml') == {}
    robot = out / 'robot.yaml'
    assert str(robot) in capsys.readouterr().out
    a, b = tmp_path / 'a', tmp_path / 'b'
    assert (
        main(
            [
                'simulate',
                '--gait',
                'c_turn',
                '--duration',
                '4',
                '--robot',
                str(robot),
                '--json',
                '-o',
                str(a),
            ]
        )
        == 0
    )
    via_robot = json.loads(capsys.readouterr().out)
    assert (
        main(
            [
                'simulate',
                '--gait',
                'c_turn',
                '--duration',
                '4',
                '--set',
                f'width_m.tail={width["fitted"]!r}',
                '--set',
                'mass_kg.head=0.25',
                '--json',
                '-o',
                str(b),
            ]
        )
        == 0
    )
    via_set = json.loads(capsys.readouterr().out)
    assert via_robot['mean_speed_m_s'] == via_set['mean_speed_m_s']


def stamp(t):
    return TS.types['builtin_interfaces/msg/Time'](
        sec=int(t), nanosec=int(round((t - int(t)) * 1e9))
    )


def recorded_swim(tmp_path, start=100.0):
    """A bag as `fish up --record` writes it of a c_turn swum by a fish with C_D = 0.5:
    the cpg's joint targets at 50 Hz, the gait, and the head pose at 30 Hz."""
    gait = PRESETS['c_turn']
    times, table = gait_targets(gait, 12.0)
    interval = float(times[1] - times[0])
    sim_times = np.concatenate([[0.0], times + interval])
    sim_table = np.vstack([np.zeros((1, table.shape[1])), table])
    pose = (1.2, 0.9, 0.3)
    case = F.Case(
        'truth', {}, targets=(sim_times, sim_table), duration=12.0, period=gait.period, pose=pose
    )
    ev = F.Evaluator([case], ['C_D'])
    sim = Simulator(ev.models([[TRUE_C_D]]), poses=np.array([pose]))
    traj = sim.run(ev.times, ev.tables, 12.0, record_dt=1 / 30)
    head = traj.head_pose()[0]
    T = TS.types
    path = tmp_path / 'swim'
    names = [f'joint_{i + 1}' for i in range(table.shape[1])]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c_gait = w.add_connection('/fish/gait', 'std_msgs/msg/String', typestore=TS)
        c_targets = w.add_connection(
            '/fish/joint_targets', 'sensor_msgs/msg/JointState', typestore=TS
        )
        c_pose = w.add_connection('/fish/head_pose', 'geometry_msgs/msg/PoseStamped', typestore=TS)
        w.write(
            c_gait,
            int(start * 1e9),
            TS.serialize_cdr(
                T['std_msgs/msg/String'](data='{motion: c_turn, frequency: 1.0}'),
                'std_msgs/msg/String',
            ),
        )
        for t, row in zip(times, table, strict=True):
            msg = T['sensor_msgs/msg/JointState'](
                header=T['std_msgs/msg/Header'](stamp=stamp(start + t), frame_id=''),
                name=names,
                position=row.astype(float),
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            w.write(
                c_targets,
                int((start + t) * 1e9) + 1,
                TS.serialize_cdr(msg, 'sensor_msgs/msg/JointState'),
            )
        for t, (x, y, yaw) in zip(traj.t, head, strict=True):
            msg = T['geometry_msgs/msg/PoseStamped'](
                header=T['std_msgs/msg/Header'](stamp=stamp(start + t), frame_id='tank'),
                pose=T['geometry_msgs/msg/Pose'](
                    position=T['geometry_msgs/msg/Point'](x=float(x), y=float(y), z=0.0),
                    orientation=T['geometry_msgs/msg/Quaternion'](
                        x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
                    ),
                ),
            )
            w.write(
                c_pose,
                int((start + t) * 1e9) + 2,
                TS.serialize_cdr(msg, 'geometry_msgs/msg/PoseStamped'),
            )
    return path, traj, head


def test_a_recorded_bag_is_one_measurement_and_c_d_comes_back_from_it(tmp_path):
    bag, _, head = recorded_swim(tmp_path)
    (case,) = load_measurements([str(bag)])
    assert case.targets is not None and case.gait is None
    assert case.pose == pytest.approx(tuple(head[0]), abs=1e-6)
    assert case.period == pytest.approx(1.0)
    assert set(case.measured) == set(F.METRICS)  # a C-turn: speed, yaw rate and radius
    assert case.measured['mean_yaw_rate_deg_s'] < 0  # positive B turns clockwise
    result = F.fit([case], [F.parse_free('C_D', F.build_model({}))], max_evaluations=40)
    assert result.fitted[0] == pytest.approx(TRUE_C_D, rel=0.03)


def test_a_track_csv_with_its_gait_is_one_measurement(tmp_path):
    _, traj, head = recorded_swim(tmp_path)
    path = tmp_path / 'track.csv'
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['t', 'x', 'y', 'yaw', 'found'])
        for t, (x, y, yaw) in zip(traj.t, head, strict=True):
            w.writerow([5.0 + t, x, y, yaw, 1])
    (case,) = load_measurements([f'{path}=c_turn'])
    assert case.gait == PRESETS['c_turn'] and case.targets is None
    assert case.duration == pytest.approx(12.0, abs=0.05)
    with pytest.raises(F.FitError, match='say which gait it swam'):
        load_measurements([str(path)])


@pytest.mark.parametrize(
    'args, message',
    [
        (['--free', 'C_Q'], "'C_Q' cannot be fitted"),
        (['--free', 'C_D=2:1'], 'LO must be below HI'),
        (['--free', 'C_D', '--free', 'C_D=0.1:1'], 'named twice'),
        (['--free', 'C_D', '--evaluations', '0'], 'at least 1'),
        (['--free', 'C_D', '--set', 'C_Z=1'], 'unknown model parameter'),
    ],
)
def test_bad_options_are_refused_with_what_is_valid(tmp_path, capsys, args, message):
    table = tmp_path / 'runs.csv'
    table.write_text('gait,frequency,mean_speed_m_s\nc_turn,1,0.03\n')
    assert main(['fit', str(table), *args, '-o', str(tmp_path / 'o')]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()  # nothing written


def test_bad_measurements_are_refused_before_any_work(tmp_path, capsys):
    other = tmp_path / 'other.csv'
    other.write_text('a,b\n1,2\n')
    empty_bag = tmp_path / 'bag'
    with Writer(empty_bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.add_connection('/fish/odom', 'nav_msgs/msg/Odometry', typestore=TS)
    for source, message in (
        (str(tmp_path / 'nope.csv'), 'no such file'),
        (str(other), 'neither a metrics table'),
        (str(empty_bag), 'has no /fish/joint_targets'),
    ):
        assert main(['fit', source, '--free', 'C_D', '-o', str(tmp_path / 'o')]) == 2
        assert message in capsys.readouterr().err, source


def test_a_fit_mixes_a_metrics_table_with_a_track_csv(tmp_path, capsys):
    table = measured_table(tmp_path / 'runs.csv')
    _, traj, head = recorded_swim(tmp_path)  # a c_turn swum with C_D = 0.5
    track = tmp_path / 'track.csv'
    with open(track, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['t', 'found', 'x', 'y', 'yaw'])
        for t, (x, y, yaw) in zip(traj.t, head, strict=True):
            w.writerow([t, 1, x, y, yaw])
    out = tmp_path / 'fit'
    assert main(['fit', str(table), f'{track}=c_turn', '--free', 'C_D', '-o', str(out)]) == 0
    report = json.loads((out / 'fit.json').read_text())
    labels = [m['label'] for m in report['measurements']]
    assert len(labels) == 5 and str(track) in labels
    from_track = report['measurements'][labels.index(str(track))]
    assert set(from_track['measured']) == set(F.METRICS)  # speed, yaw rate and radius
    (c_d,) = report['parameters']
    assert c_d['fitted'] == pytest.approx(TRUE_C_D, rel=0.05)
    assert report['rms_relative_error_after'] < 0.05 < report['rms_relative_error_before']
