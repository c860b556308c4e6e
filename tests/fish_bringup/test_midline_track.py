"""`fish track --body-markers` and `fish analyze --midline TRACK.csv --gait`, end to end, no DDS.

The frames are drawn here by the virtual camera (noise and blur on) with the body markers at
the joint angles of a known gait: the steady S-turn at 1.25 Hz, sampled at 25 frames a second
from the generator (`gait_targets`, settled: phi = 0 at its t = 0), starting OFFSET_S into the
cycle, while the video's own clock reads START_S at its first frame. They are written into an
image bag with rosbags, tracked by `fish track` into a CSV and compared by `fish analyze
--midline` with the gait's steady cycle, whose phase it fits: the fitted offset must be the
one the frames were drawn with, modulo the period.
"""

import contextlib
import csv
import io
import json
import math

import numpy as np
import pytest

from fish_bringup.cli import main
from fish_dynamics_sim.camera import CameraConfig, VirtualCamera
from fish_dynamics_sim.targets import gait_targets
from fish_msgs_py.gait import PRESETS
from fish_msgs_py.robot import PROTOTYPE
from fish_tracker.trajectory import CSV_COLUMNS

pytest.importorskip('rosbags', reason='bags are written and read with rosbags (the [ros] extra)')
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
W, H = 1280, 720  # a 5 mm body marker is 2 px across at 3 m over 1280 px: no smaller
RATE_HZ = 25.0
FREQUENCY_HZ = 1.25  # not the preset's 1 Hz: --frequency is used
PERIOD_S = 1.0 / FREQUENCY_HZ
FRAMES = 72  # 2.88 s: three whole periods and a bit
SHIFT = 8  # the first frame is the generator's sample 8
OFFSET_S = SHIFT / RATE_HZ  # the generator's time at the video's t = 0
START_S = 1000.1  # the video clock at its first frame
NAMES = list(PROTOTYPE.joints)


def stamp(t):
    sec = int(math.floor(t))
    return T['builtin_interfaces/msg/Time'](sec=sec, nanosec=int(round((t - sec) * 1e9)))


def truth():
    """(stamps s, joint angles (FRAMES, 5) rad) of the frames."""
    gait = PRESETS['s_turn'].replace(frequency=FREQUENCY_HZ)
    _, table = gait_targets(gait, (FRAMES + SHIFT) / RATE_HZ, rate_hz=RATE_HZ, settled=True)
    return START_S + np.arange(FRAMES) / RATE_HZ, table[SHIFT : SHIFT + FRAMES]


def write_image_bag(path, stamps, angles):
    """A bag of /camera/image_raw frames of a fish gliding slowly along x, body markers on:
    blurred by the camera, with sensor noise (sigma 3) from a pool of three noise frames (the
    camera's own noise costs 0.1 s a frame at this size)."""
    cam = VirtualCamera(
        CameraConfig(
            width=W, height=H, body_points=PROTOTYPE.body_markers.points, blur_sigma_px=0.8
        )
    )
    noise = np.rint(np.random.default_rng(5).normal(0.0, 3.0, (3, H, W, 3))).astype(np.int16)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/camera/image_raw', 'sensor_msgs/msg/Image', typestore=TS)
        for i, (t, alphas) in enumerate(zip(stamps, angles, strict=True)):
            frame = np.clip(
                cam.render(1.6 + 0.02 * (t - START_S), 1.0, 0.3, alphas) + noise[i % 3], 0, 255
            ).astype(np.uint8)
            msg = T['sensor_msgs/msg/Image'](
                header=T['std_msgs/msg/Header'](stamp=stamp(t), frame_id='camera'),
                height=H,
                width=W,
                encoding='rgb8',
                is_bigendian=0,
                step=W * 3,
                data=np.frombuffer(frame.tobytes(), np.uint8),
            )
            w.write(conn, int(t * 1e9), TS.serialize_cdr(msg, 'sensor_msgs/msg/Image'))
    return path


@pytest.fixture(scope='module')
def tracked(tmp_path_factory):
    """(bag, track CSV, fish track's output, stamps, true angles), tracked once."""
    root = tmp_path_factory.mktemp('midline_track')
    stamps, angles = truth()
    bag = write_image_bag(root / 'run', stamps, angles)
    out = root / 'track.csv'
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(['track', str(bag), '--body-markers', '6', '--output', str(out)]) == 0
    return bag, out, text.getvalue(), stamps, angles


def read_rows(path):
    with open(path, newline='') as f:
        reader = csv.DictReader(f)
        return reader.fieldnames, list(reader)


def test_fish_track_writes_each_joint_s_measured_angle_within_1_degree(tracked):
    _, out, text, stamps, angles = tracked
    header, rows = read_rows(out)
    assert header == [*CSV_COLUMNS, *NAMES]
    assert len(rows) == FRAMES and all(r['found'] == '1' for r in rows)
    assert f'body markers (6): joints measured in {FRAMES} frames' in text
    got = np.array([[float(r[n]) for n in NAMES] for r in rows])
    assert np.allclose([float(r['t']) for r in rows], stamps, atol=1e-6)
    worst = np.degrees(np.max(np.abs(got - angles)))
    print(f'worst joint angle error {worst:.2f} deg')
    assert worst <= 1.0


def run_midline(csv_path, out, *extra):
    assert main(['analyze', str(csv_path), '--midline', '-o', str(out), *extra]) == 0
    return json.loads((out / 'midline.json').read_text())


def circular_distance(a, b, period):
    d = (a - b) % period
    return min(d, period - d)


def test_the_phase_fit_recovers_the_offset_and_the_tracked_body_matches_its_gait(
    tracked, tmp_path, capsys
):
    _, out, _, _, _ = tracked
    report = run_midline(out, tmp_path / 'm', '--gait', 's_turn', '--frequency', str(FREQUENCY_HZ))
    # the video's t is the generator's t - START_S + OFFSET_S
    expected = (OFFSET_S - START_S) % PERIOD_S
    (motion,) = report['motions']
    print(f'fitted offset {report["time_offset_s"]:.4f} s, expected {expected:.4f} s')
    assert circular_distance(report['time_offset_s'], expected, PERIOD_S) <= 1.0 / RATE_HZ
    assert motion['time_offset_s'] == report['time_offset_s']
    assert 0.0 <= report['time_offset_s'] < PERIOD_S
    assert motion['motion'] == 's_turn' and motion['gait']['frequency'] == FREQUENCY_HZ
    assert motion['cycles'] == 3 and motion['period_s'] == pytest.approx(PERIOD_S)
    for j in motion['joints']:
        print(j['joint'], j['amplitude_ratio'], j['rms_error_rad'], j['lag_from_least_s'])
        assert j['amplitude_ratio'] == pytest.approx(1.0, abs=0.02), j
        assert j['rms_error_rad'] < math.radians(1.0), j
        assert 0.0 <= j['lag_from_least_s'] < 0.004, j  # a few ms: a tenth of a frame
    assert min(j['lag_from_least_s'] for j in motion['joints']) == 0.0
    assert motion['midline_rms_distance'] < 0.01
    assert 'lag_from_least_s' in report['lag'] and 'offset absorbs' in report['lag']
    assert (tmp_path / 'm' / 'midline.png').stat().st_size > 10_000
    text = capsys.readouterr().out
    assert 'phase fit: time offset' in text and 'lags are from the joint that lags least' in text


def test_a_joint_measured_at_0_8_of_its_angle_has_an_amplitude_ratio_of_0_8(tracked, tmp_path):
    _, out, _, _, _ = tracked
    header, rows = read_rows(out)
    scaled = tmp_path / 'scaled.csv'
    with open(scaled, 'w', newline='') as f:
        writer = csv.DictWriter(f, header)
        writer.writeheader()
        for r in rows:
            writer.writerow({**r, 'joint_3': f'{0.8 * float(r["joint_3"]):.6f}'})
    gait_file = tmp_path / 'gait.yaml'  # the gait as a file, as fish gait --file takes it
    gait_file.write_text(f'motion: s_turn\nfrequency: {FREQUENCY_HZ}\n')
    report = run_midline(scaled, tmp_path / 'm', '--gait', str(gait_file))
    joints = {j['joint']: j for j in report['motions'][0]['joints']}
    assert joints['joint_3']['amplitude_ratio'] == pytest.approx(0.8, rel=0.03)
    for name in ('joint_1', 'joint_2', 'joint_4', 'joint_5'):
        assert joints[name]['amplitude_ratio'] == pytest.approx(1.0, abs=0.02), name
    expected = (OFFSET_S - START_S) % PERIOD_S
    assert circular_distance(report['time_offset_s'], expected, PERIOD_S) <= 1.0 / RATE_HZ


def test_without_body_markers_the_track_csv_is_the_head_s_only(tracked, tmp_path, capsys):
    bag, _, _, _, _ = tracked
    out = tmp_path / 'head.csv'
    assert main(['track', str(bag), '--output', str(out)]) == 0
    header, rows = read_rows(out)
    assert header == list(CSV_COLUMNS) and len(rows) == FRAMES
    assert 'body markers' not in capsys.readouterr().out
    # and --midline refuses it, saying how to track the joints
    assert (
        main(['analyze', str(out), '--midline', '--gait', 's_turn', '-o', str(tmp_path / 'm')])
        == 2
    )
    err = capsys.readouterr().err
    assert 'no measured joint angle columns' in err
    assert 'track with body markers: fish track --body-markers N' in err
    assert not (tmp_path / 'm' / 'midline.json').exists()


def test_bad_midline_inputs_are_refused_with_the_reason(tracked, tmp_path, capsys):
    bag, out, _, _, _ = tracked

    def refused(*argv):
        assert main(['analyze', *argv, '--midline', '-o', str(tmp_path / 'm')]) == 2
        return capsys.readouterr().err

    err = refused(str(out))
    assert 'holds the measured joint angles only' in err and 'give --gait' in err
    err = refused(str(out), '--gait', 'wiggle')
    assert "--gait wiggle: unknown motion preset 'wiggle'" in err and 's_turn' in err
    err = refused(str(out), '--gait', '{B: 3, R: -1}')
    assert "'R'" in err
    err = refused(str(out), '--gait', 's_turn', '--frequency', '0')
    assert 'frequency' in err
    err = refused(str(out), '--gait', 's_turn', '--period', '0.8')
    assert "a track CSV's period is the gait's" in err
    # (--gait without --midline sets a CSV's period and wave number: test_analyze_biology)
    assert (
        main(['analyze', str(out), '--measured', '/fish/joint_states', '-o', str(tmp_path / 'a')])
        == 2
    )
    assert '--measured: only with --midline' in capsys.readouterr().err
    err = refused(str(bag), '--gait', 's_turn')
    assert '--gait is not needed for a bag' in err and '/fish/joint_targets' in err
    err = refused(str(tmp_path / 'run.mp4'))
    assert 'no such bag or track CSV' in err
    video = tmp_path / 'run.mp4'
    video.write_bytes(b'\x00' * 64)
    err = refused(str(video), '--gait', 's_turn')
    assert 'track the video first: fish track' in err and '--body-markers' in err
    # too short for one period of the gait
    header, rows = read_rows(out)
    short = tmp_path / 'short.csv'
    with open(short, 'w', newline='') as f:
        writer = csv.DictWriter(f, header)
        writer.writeheader()
        writer.writerows(rows[:20])
    err = refused(str(short), '--gait', 's_turn', '--frequency', str(FREQUENCY_HZ))
    assert 'less than one period of the gait (0.8 s)' in err
    assert not (tmp_path / 'm' / 'midline.json').exists()


def test_fish_track_refuses_body_settings_that_do_not_fit(tracked, tmp_path, capsys):
    bag, _, _, _, _ = tracked
    out = str(tmp_path / 'x.csv')
    assert main(['track', str(bag), '--output', out, '--body-markers', '3']) == 2
    assert 'body_markers = 3 does not fit the robot prototype' in capsys.readouterr().err
    assert main(['track', str(bag), '--output', out, '--body-hue-min', '200']) == 2
    assert 'give --body-markers N too' in capsys.readouterr().err
    assert (
        main(
            [
                'track',
                str(bag),
                '--output',
                out,
                '--body-markers',
                '6',
                '--body-spacing-tolerance',
                '0.6',
            ]
        )
        == 2
    )
    assert '--body-spacing-tolerance must be 0.01 .. 0.49, received 0.6' in (
        capsys.readouterr().err
    )
    assert (
        main(
            [
                'track',
                str(bag),
                '--output',
                out,
                '--body-markers',
                '6',
                '--body-hue-min',
                '350',
                '--body-hue-max',
                '10',
            ]
        )
        == 2
    )
    assert 'overlaps the front head marker' in capsys.readouterr().err
