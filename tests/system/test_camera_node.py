"""fish-camera in its own process, publishing a video file OpenCV wrote (no camera exists on
this machine: a device's failures are the capture core's tests, tests/fish_tracker/
test_capture.py, with a fake capture)."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import CameraInfo, Image

from fish_msgs_py import qos
from fish_tracker.camera_info import CameraCalibration, write_calibration
from fish_tracker.capture import RESYNC_S

cv2 = pytest.importorskip('cv2', reason='fish-camera needs the camera extra')

FPS = 30.0
K = [[1000.0, 0.0, 640.0], [0.0, 1002.0, 359.0], [0.0, 0.0, 1.0]]
D = [-0.25, 0.08, 0.0005, -0.0003, -0.01]


def stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_a_looped_video_file_is_published_one_period_apart_in_stamp_time(launch, probe, tmp_path):
    clip = tmp_path / 'clip.avi'
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*'MJPG'), FPS, (1280, 720))
    for i in range(60):  # 2 s; grey level 4 i, so a frame says which it is
        writer.write(np.full((720, 1280, 3), 4 * i, np.uint8))
    writer.release()
    info_file = write_calibration(
        CameraCalibration(1280, 720, K, D, camera_name='test'), tmp_path / 'camera.yaml'
    )
    images = probe.subscribe(Image, '/camera/image_raw', qos.SENSOR)
    infos = probe.subscribe(CameraInfo, '/camera/camera_info', qos.SENSOR)
    diag = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT)
    launch(
        'camera',
        [
            '-p', f'source:={clip}', '-p', 'loop:=true', '-p', 'encoding:=rgb8',
            '-p', f'camera_info_file:={info_file}',
        ],
    )  # fmt: skip
    probe.spin_until(lambda: len(images) > 5, 60, 'the first frames')
    n0 = len(images)
    # best effort at 2.7 MB a frame: a loaded machine drops some, so a count, not a rate
    probe.spin_until(lambda: len(images) - n0 >= 100, 120, '100 more frames (past a loop)')
    window = images[n0:]
    stamps = np.array([stamp(m) for m in window])
    steps = np.diff(stamps) * FPS
    # a file's frames are stamped at their due times, 1 / fps apart (a frame dropped on the
    # way is a whole number of periods), across the loop's seam too
    assert np.all(steps > 0.5)
    # but where the reader fell more than RESYNC_S behind (a stalled, loaded machine) and
    # began its schedule again from then: that step is over RESYNC_S and anything
    on_schedule = steps < RESYNC_S * FPS
    assert np.allclose(steps[on_schedule], np.round(steps[on_schedule]), atol=1e-3)
    assert on_schedule.sum() >= 0.9 * steps.size
    assert np.median(steps) == pytest.approx(1.0, abs=1e-3)
    first = window[0]
    assert (first.width, first.height, first.encoding, first.step) == (1280, 720, 'rgb8', 3840)
    assert first.header.frame_id == 'camera'
    # the grey levels go 0, 4, 8, ... and start again at the loop (MJPG: +-2 levels)
    levels = [int(np.frombuffer(m.data, np.uint8)[::997].mean().round()) for m in window]
    assert any(b < a for a, b in zip(levels, levels[1:], strict=False))  # a loop seen
    probe.spin_until(lambda: infos, 60, 'camera_info')
    info = infos[-1]
    assert (info.width, info.height, info.distortion_model) == (1280, 720, 'plumb_bob')
    assert np.allclose(info.k, np.ravel(K)) and np.allclose(info.d, D)
    assert np.allclose(info.p, np.column_stack([K, np.zeros(3)]).ravel())
    image_stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in images}
    assert (info.header.stamp.sec, info.header.stamp.nanosec) in image_stamps

    def camera_status():
        for array in diag:
            for s in array.status:
                if s.name.endswith('/fish/camera: camera'):
                    return s
        return None

    probe.spin_until(camera_status, 60, "the camera's /diagnostics")
    status = camera_status()
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == b'\x00', status.message
    assert (values['granted_width'], values['granted_height']) == ('1280', '720')
    assert float(values['granted_fps']) == FPS and values['kind'] == 'file'


class FlakyDevice:
    """A device as OpenCV shows it: 5 frames, then a read fails (unplugged); the next two
    opens fail, the third gives it back (at ``back_size``), streaming at about 30 frames/s."""

    def __init__(self, back_size=(64, 48)):
        self.opens = 0
        self.back_size = back_size

    def open(self, source):
        self.opens += 1
        if self.opens in (2, 3):
            return None
        if self.opens == 1:
            return _FakeCap(5)
        return _FakeCap(10**6, self.back_size)


class _FakeCap:
    def __init__(self, frames, size=(64, 48)):
        self.left = frames
        self.size = size

    def read(self):
        import time

        time.sleep(1 / 30)  # a device's read blocks until its frame
        if self.left <= 0:
            return False, None
        self.left -= 1
        return True, np.zeros((self.size[1], self.size[0], 3), np.uint8)

    def get(self, prop):
        return {3: float(self.size[0]), 4: float(self.size[1]), 5: 30.0}.get(prop, 0.0)

    def set(self, prop, value):
        return True

    def release(self):
        pass


def _fake_camera_node(probe, device, *extra):
    from rclpy.parameter import Parameter

    from fish_tracker.camera_node import CameraNode
    from fish_tracker.capture import Capture, Source

    def factory(text, settings, **kw):
        return Capture(Source('device', 0, text), settings, opener=device.open, **kw)

    node = CameraNode(
        capture_factory=factory,
        context=probe.context,
        parameter_overrides=[
            Parameter('source', value='0'),
            Parameter('retry_min_s', value=0.2),
            Parameter('retry_max_s', value=1.0),
            *extra,
        ],
    )
    probe.executor.add_node(node)
    return node


def _statuses(diag):
    return [s for a in diag for s in a.status if s.name.endswith('/fish/camera: camera')]


def test_a_device_lost_is_error_on_diagnostics_and_its_frames_resume(probe):
    device = FlakyDevice()
    images = probe.subscribe(Image, '/camera/image_raw', qos.SENSOR)
    diag = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT)
    node = _fake_camera_node(probe, device)
    try:

        def statuses():
            return _statuses(diag)

        probe.spin_until(
            lambda: any(s.level == b'\x02' for s in statuses()), 60, 'ERROR on /diagnostics'
        )
        error = next(s for s in statuses() if s.level == b'\x02')
        assert error.message.startswith('source 0: a read failed (unplugged? the link down?)')
        n_lost = len(images)
        probe.spin_until(lambda: len(images) > n_lost + 10, 60, 'frames after the device is back')
        probe.spin_until(
            lambda: statuses()[-1].level == b'\x00', 60, 'OK on /diagnostics once it is back'
        )
        values = {kv.key: kv.value for kv in statuses()[-1].values}
        assert (values['read_failures'], values['open_failures'], values['reconnects']) == (
            '1',
            '2',
            '1',
        )
        assert device.opens == 4
    finally:
        probe.executor.remove_node(node)
        node.destroy_node()


def test_a_device_back_at_another_size_than_its_calibration_is_error_and_keeps_streaming(
    probe, tmp_path
):
    from rclpy.parameter import Parameter

    info_file = write_calibration(
        CameraCalibration(64, 48, [[60.0, 0, 32], [0, 60.0, 24], [0, 0, 1]], [0.0] * 5),
        tmp_path / 'camera.yaml',
    )
    images = probe.subscribe(Image, '/camera/image_raw', qos.SENSOR)
    infos = probe.subscribe(CameraInfo, '/camera/camera_info', qos.SENSOR)
    diag = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DEFAULT)
    node = _fake_camera_node(
        probe, FlakyDevice(back_size=(32, 24)), Parameter('camera_info_file', value=str(info_file))
    )
    try:
        expected = (
            'frames of 32 x 24 px, the calibration is for 64 x 48: camera_info withheld '
            '(calibrate at this size, or set width and height)'
        )
        probe.spin_until(
            lambda: any(s.message == expected for s in _statuses(diag)), 60, 'the size ERROR'
        )
        assert next(s for s in _statuses(diag) if s.message == expected).level == b'\x02'
        n_images = len(images)
        probe.spin_until(lambda: len(images) > n_images + 10, 60, 'frames at the new size')
        assert all(m.width == 32 for m in images[n_images:])
        # camera_info came with the frames it describes only, none with the new size's
        first = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in images if m.width == 64}
        assert all(i.width == 64 for i in infos)
        assert {(i.header.stamp.sec, i.header.stamp.nanosec) for i in infos} <= first
    finally:
        probe.executor.remove_node(node)
        node.destroy_node()
