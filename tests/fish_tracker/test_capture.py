"""fish-camera's capture core: sources, a file's pacing and stamps, a device lost and back.

No camera exists on this machine: a device's failures are played by a fake capture (open
fails, a read fails mid-run, the device comes back), and a file by a clip OpenCV writes.
The clock is injected: stamps and waits are checked exactly, never against wall time.
"""

import numpy as np
import pytest

from fish_msgs_py.lens import Lens, LensError
from fish_tracker.camera_info import (
    CalibrationFileError,
    CameraCalibration,
    load_calibration,
    write_calibration,
)
from fish_tracker.capture import PROP, CameraError, Capture, Settings, Source, parse_source


class FakeClock:
    """A clock that only moves when slept on; records the sleeps."""

    def __init__(self, t=1000.0):
        self.t = t
        self.sleeps = []

    def __call__(self):
        return self.t

    def sleep(self, dt):
        self.sleeps.append(dt)
        self.t += max(dt, 0.0)
        return False


class FakeCap:
    """OpenCV's VideoCapture as a device or a file plays it: ``frames`` reads succeed, then
    reads fail; ``props`` answer get(), set() grants ``grant`` (or what is asked)."""

    def __init__(self, frames, props=None, grant=None, clock=None, read_s=0.0):
        self.left = frames
        self.props = dict(props or {})
        self.grant = grant or {}
        self.released = False
        self.clock, self.read_s = clock, read_s
        self.read_count = 0

    def read(self):
        if self.clock is not None:
            self.clock.t += self.read_s  # a device's read blocks until its frame
        if self.left <= 0:
            return False, None
        self.left -= 1
        self.read_count += 1
        return True, np.full((4, 6, 3), self.read_count, np.uint8)

    def get(self, prop):
        return self.props.get(prop, 0.0)

    def set(self, prop, value):
        self.props[prop] = self.grant.get(prop, value)
        return True

    def release(self):
        self.released = True


def test_sources_are_told_apart_and_a_missing_one_is_refused(tmp_path):
    assert parse_source('0') == Source('device', 0, '0')
    assert parse_source('rtsp://10.0.0.2/stream').kind == 'url'
    assert parse_source('http://cam.local/video.mjpg').kind == 'url'
    clip = tmp_path / 'run.avi'
    clip.write_bytes(b'x')
    assert parse_source(str(clip)) == Source('file', str(clip), str(clip))
    with pytest.raises(CameraError, match=r'/dev/video97: no such device \(video devices here'):
        parse_source('/dev/video97')
    with pytest.raises(CameraError, match='no such file, and not a device'):
        parse_source(str(tmp_path / 'none.avi'))
    with pytest.raises(CameraError, match='source is empty'):
        parse_source('')


def test_a_file_is_paced_at_its_rate_and_stamped_at_its_due_times():
    clock = FakeClock()
    cap = FakeCap(5, props={PROP['fps']: 25.0, PROP['width']: 6, PROP['height']: 4})
    capture = Capture(
        Source('file', 'clip.avi', 'clip.avi'),
        Settings(),
        opener=lambda s: cap,
        clock=clock,
        sleep=clock.sleep,
    )
    assert capture.open()['paced_fps'] == 25.0
    frames = [capture.next_frame() for _ in range(5)]
    # frame n of the pass is due n / 25 s after its start: stamped so, and waited for
    assert [f.stamp - 1000.0 for f in frames] == pytest.approx([0, 0.04, 0.08, 0.12, 0.16])
    assert [int(f.image[0, 0, 0]) for f in frames] == [1, 2, 3, 4, 5]
    assert clock.sleeps == pytest.approx([0.04] * 4)
    assert capture.next_frame() is None and capture.state == 'ended'
    assert cap.released


def test_a_looped_file_goes_on_stamping_one_period_apart_and_a_late_reader_resyncs():
    clock = FakeClock()
    caps = FakeCap(3, props={PROP['fps']: 10.0})

    def set_rewinds(prop, value):  # rewinding gives the clip's 3 frames again
        caps.left = 3
        return True

    caps.set = set_rewinds
    capture = Capture(
        Source('file', 'c', 'c'),
        Settings(loop=True),
        opener=lambda s: caps,
        clock=clock,
        sleep=clock.sleep,
    )
    capture.open()
    stamps = [capture.next_frame().stamp - 1000.0 for _ in range(7)]
    assert stamps == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    assert capture.loops == 2
    clock.t += 5.0  # the machine stalled: 5 s late, far more than RESYNC_S
    late = capture.next_frame().stamp
    assert late == pytest.approx(clock.t)  # the schedule starts again from now
    assert capture.next_frame().stamp == pytest.approx(late + 0.1)


def test_a_device_that_does_not_open_is_refused_at_start_up():
    capture = Capture(Source('device', 3, '3'), Settings(), opener=lambda s: None)
    with pytest.raises(CameraError, match=r'source 3: the device does not open .*busy'):
        capture.open()


def test_a_lost_device_is_retried_with_backoff_and_frames_resume_when_it_is_back():
    clock = FakeClock()
    first = FakeCap(3, clock=clock, read_s=1 / 30)
    back = FakeCap(2, clock=clock, read_s=1 / 30)
    answers = [first, None, None, None, back]  # open, then three failed attempts, then back
    logs = []
    capture = Capture(
        Source('device', '/dev/video0', '/dev/video0'),
        Settings(retry_min_s=0.5, retry_max_s=1.5),
        opener=lambda s: answers.pop(0),
        clock=clock,
        sleep=clock.sleep,
        log=lambda level, text: logs.append((level, text)),
    )
    capture.open()
    stamps = [capture.next_frame().stamp for _ in range(3)]
    assert np.diff(stamps) == pytest.approx([1 / 30] * 2)  # a live frame: when read returns
    resumed = capture.next_frame()  # the 4th read fails: lost, retried, back
    assert first.released and capture.read_failures == 1
    # waits before each attempt: 0.5 s, then doubling, held at retry_max_s
    assert clock.sleeps == pytest.approx([0.5, 1.0, 1.5, 1.5])
    assert capture.open_failures == 3 and capture.reconnects == 1
    assert capture.state == 'streaming'
    assert resumed.index == 3 and int(resumed.image[0, 0, 0]) == 1  # the new capture's first
    errors = [text for level, text in logs if level == 'error']
    assert errors[0] == (
        'source /dev/video0: a read failed (unplugged? the link down?); retrying in 0.5 s'
    )
    assert len(errors) == 4 and logs[-1][0] == 'info' and 'is back' in logs[-1][1]


def test_what_a_device_did_not_grant_is_said():
    cap = FakeCap(1, grant={PROP['width']: 640.0, PROP['height']: 480.0, PROP['fps']: 15.0})
    capture = Capture(
        Source('device', 0, '0'),
        Settings(width=1280, height=720, fps=30, exposure=120),
        opener=lambda s: cap,
    )
    granted = capture.open()
    assert (granted['width'], granted['height'], granted['fps']) == (640, 480, 15.0)
    assert granted['exposure'] == 120.0 and granted['white_balance'] == 'auto'
    assert cap.props[PROP['auto_exposure']] == 1.0  # manual exposure asked of V4L2
    assert capture.mismatches() == [
        'asked 1280 x 720 px, granted 640 x 480',
        'asked 30 frames/s, granted 15',
    ]


def _clip(path, frames=45, size=(1280, 720), fps=30.0):
    cv2 = pytest.importorskip('cv2', reason='video files need the camera extra (OpenCV)')
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), fps, size)
    assert writer.isOpened()
    for i in range(frames):
        writer.write(np.full((size[1], size[0], 3), 4 * i, np.uint8))
    writer.release()
    return path


def test_a_video_file_written_by_opencv_is_read_whole_at_its_rate(tmp_path):
    clip = _clip(tmp_path / 'clip.avi')
    clock = FakeClock()
    capture = Capture(parse_source(str(clip)), Settings(), clock=clock, sleep=clock.sleep)
    granted = capture.open()
    assert (granted['width'], granted['height'], granted['fps']) == (1280, 720, 30.0)
    frames = []
    while (frame := capture.next_frame()) is not None:
        frames.append(frame)
    assert len(frames) == 45 and frames[0].image.shape == (720, 1280, 3)
    assert np.diff([f.stamp for f in frames]) == pytest.approx([1 / 30] * 44)
    # each frame is the one written (grey level 4 i; MJPG is lossy by a level or two)
    assert [round(float(f.image.mean()) / 4) for f in frames] == list(range(45))


def test_a_file_that_is_no_video_is_refused(tmp_path):
    pytest.importorskip('cv2', reason='video files need the camera extra (OpenCV)')
    bad = tmp_path / 'notes.avi'
    bad.write_text('not a video\n' * 100)
    with pytest.raises(CameraError, match='notes.avi: the file does not open as a video'):
        Capture(parse_source(str(bad))).open()


def _calibration(**kw):
    values = dict(
        width=1280,
        height=720,
        K=[[900.0, 0, 640.5], [0, 905.0, 360.5], [0, 0, 1]],
        D=[-0.25, 0.07, 0.001, -0.002, 0.0],
    )
    values.update(kw)
    return CameraCalibration(**values)


def test_a_calibration_file_reads_back_as_written_in_ros_camera_calibration_keys(tmp_path):
    path = write_calibration(_calibration(camera_name='overhead'), tmp_path / 'camera.yaml')
    import yaml

    data = yaml.safe_load(path.read_text())
    assert list(data) == [
        'image_width',
        'image_height',
        'camera_name',
        'camera_matrix',
        'distortion_model',
        'distortion_coefficients',
        'rectification_matrix',
        'projection_matrix',
    ]
    assert data['camera_matrix'] == {
        'rows': 3,
        'cols': 3,
        'data': [900.0, 0.0, 640.5, 0.0, 905.0, 360.5, 0.0, 0.0, 1.0],
    }
    assert data['distortion_coefficients']['cols'] == 5
    assert data['projection_matrix']['data'][:4] == [900.0, 0.0, 640.5, 0.0]
    back = load_calibration(path)
    assert (back.width, back.height, back.camera_name) == (1280, 720, 'overhead')
    assert back.D.tolist() == [-0.25, 0.07, 0.001, -0.002, 0.0]


def test_a_zero_focal_length_or_another_size_is_refused_with_the_reason(tmp_path):
    with pytest.raises(CalibrationFileError, match=r'fx = 0, fy = 905; both must be > 0 px'):
        _calibration(K=[[0.0, 0, 640], [0, 905.0, 360], [0, 0, 1]])
    with pytest.raises(
        CalibrationFileError,
        match=r'is for 1280 x 720 px, the camera gives 640 x 480: calibrate at this size',
    ):
        _calibration().check_size(640, 480)
    path = tmp_path / 'c.yaml'
    path.write_text('image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3}\n')
    with pytest.raises(CalibrationFileError, match='camera_matrix is missing'):
        load_calibration(path)
    with pytest.raises(CalibrationFileError, match='No such file'):
        load_calibration(tmp_path / 'none.yaml')


def test_the_tracker_reads_a_calibration_file_through_the_lens_one_reader(tmp_path):
    """fish-camera's calibration and the tracker's lens come from one reader: the same file
    gives the same numbers, and the same bad file the same one-line error."""
    path = tmp_path / 'camera.yaml'
    path.write_text(
        'image_width: 640\nimage_height: 480\n'
        'camera_matrix: [500, 0, 319.5, 0, 510, 239.5, 0, 0, 1]\n'
        'distortion_coefficients: [-0.2, 0.03, 0.001, -0.002, 0]\n'
    )
    c, lens = load_calibration(path), Lens.from_file(path)
    assert c.K.tolist() == [[500, 0, 319.5], [0, 510, 239.5], [0, 0, 1]]
    assert c.K.tolist() == lens.camera_matrix.tolist()
    assert c.D.tolist() == list(lens.coefficients) == [-0.2, 0.03, 0.001, -0.002, 0]
    assert c.P.tolist() == [[500, 0, 319.5, 0], [0, 510, 239.5, 0], [0, 0, 1, 0]]
    path.write_text(
        'image_width: 640\nimage_height: 480\n'
        'camera_matrix: {rows: 3, cols: 2, data: [500, 0, 319.5, 0, 510, 239.5, 0, 0, 1]}\n'
        'distortion_coefficients: [-0.2, 0.03, 0.001, -0.002, 0]\n'
    )
    with pytest.raises(CalibrationFileError) as info:
        load_calibration(path)
    with pytest.raises(LensError) as again:
        Lens.from_file(path)
    assert (
        str(info.value)
        == str(again.value)
        == (
            f'camera calibration {path}: camera_matrix is 3 x 2, a camera_matrix is 3 x 3: write '
            "it with fish calibrate camera (or ROS's camera_calibration)"
        )
    )
