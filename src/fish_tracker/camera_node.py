"""``fish-camera``: a real camera (or a video file, or a stream) onto ``/camera/image_raw``.

A thin node around :class:`fish_tracker.capture.Capture` (OpenCV's VideoCapture; the
``camera`` extra): a thread of its own reads the source and publishes each frame at once,
``/camera/image_raw`` (rgb8 or bgr8, sensor-data QoS, stamped at capture: a live source
when its read returns, a file at its frame's due time) and, with ``camera_info_file``,
``/camera/camera_info`` with the same stamp. What the device granted (size, rate,
exposure, white balance) is logged at start-up and on ``/diagnostics``; a lost device is
ERROR there while it is retried, and frames resume when it is back.
"""

import sys
import threading

import numpy as np
from sensor_msgs.msg import CameraInfo, Image

from fish_msgs_py import contract, qos
from fish_msgs_py.diagnostics import ERROR, OK, WARN
from fish_msgs_py.params import FishNode, declare_read_only, help_text
from fish_msgs_py.params import float_range as _f
from fish_msgs_py.params import int_range as _i
from fish_msgs_py.runner import run_node
from fish_tracker.camera_info import load_calibration
from fish_tracker.capture import CameraError, Capture, Settings
from fish_tracker.errors import TrackerError

NODE_NAME = 'camera'
ENCODINGS = ('rgb8', 'bgr8')

#: name -> (default, description, descriptor extras); read-only: set them at start-up.
PARAMETERS = {
    'source': (
        '',
        'what to open: a device (/dev/video0, or an index 0), a video file (paced at its '
        'frame rate) or a URL (rtsp://, http://)',
        {},
    ),
    'encoding': ('rgb8', 'encoding of /camera/image_raw: rgb8 or bgr8', {}),
    'width': (0, "frame width asked of a device [px]; 0: the driver's", _i(0, 16384)),
    'height': (0, "frame height asked of a device [px]; 0: the driver's", _i(0, 16384)),
    'fps': (
        0.0,
        "frame rate asked of a device [Hz]; a file's pacing rate; 0: the device's or file's",
        _f(0, 1000),
    ),
    'exposure': (
        -1.0,
        "exposure, in the driver's units (V4L2: 100 us); -1: automatic",
        _f(-1, 1e6),
    ),
    'white_balance_k': (-1.0, 'white balance temperature [K]; -1: automatic', _f(-1, 20000)),
    'loop': (False, 'a file: play it again from the start at its end', {}),
    'camera_info_file': (
        '',
        'camera calibration (YAML of ROS camera_calibration, as fish calibrate camera '
        "writes it) for /camera/camera_info; '': no camera_info",
        {},
    ),
    'frame_id': (contract.FRAME_CAMERA, 'frame_id of the images and camera_info', {}),
    'retry_min_s': (0.5, 'first wait before opening a lost device again [s]', _f(0.01, 60)),
    'retry_max_s': (8.0, 'longest wait between attempts (the wait doubles) [s]', _f(0.01, 600)),
}


def settings_from_parameters(p):
    """The capture :class:`Settings` of the node's parameter values (a dict)."""
    if p['encoding'] not in ENCODINGS:
        raise CameraError(
            f'encoding must be one of {", ".join(ENCODINGS)}, received {p["encoding"]!r}'
        )
    if bool(p['width']) != bool(p['height']):
        raise CameraError(
            f'set width and height together (or neither), received {p["width"]} x {p["height"]}'
        )
    return Settings(
        width=p['width'],
        height=p['height'],
        fps=p['fps'],
        exposure=p['exposure'],
        white_balance_k=p['white_balance_k'],
        loop=p['loop'],
        retry_min_s=p['retry_min_s'],
        retry_max_s=p['retry_max_s'],
    )


def camera_info_message(calibration, frame_id):
    """A ``sensor_msgs/CameraInfo`` of a :class:`~fish_tracker.camera_info.CameraCalibration`."""
    msg = CameraInfo()
    msg.header.frame_id = frame_id
    msg.width, msg.height = calibration.width, calibration.height
    msg.distortion_model = calibration.distortion_model
    msg.d = [float(v) for v in calibration.D]
    msg.k = [float(v) for v in calibration.K.flat]
    msg.r = [float(v) for v in calibration.R.flat]
    msg.p = [float(v) for v in calibration.P.flat]
    return msg


class CameraNode(FishNode):
    """Publishes the frames of a :class:`Capture` from a thread of its own."""

    def __init__(self, capture_factory=Capture, **kwargs):
        """``capture_factory(source text, settings, log=, clock=)``: the capture (a
        :class:`~fish_tracker.capture.Capture`; the tests give a fake device's)."""
        super().__init__(NODE_NAME, namespace=contract.NAMESPACE, **kwargs)
        try:  # the camera extra (the module imports without it: --help, the docs)
            import cv2
        except ImportError:
            raise CameraError(
                'fish-camera needs OpenCV: pip install opencv-python-headless (or the '
                "robofish 'camera' extra)"
            ) from None
        self._cv2 = cv2
        p = declare_read_only(self, PARAMETERS)
        self.encoding, self.frame_id = p['encoding'], p['frame_id']
        settings = settings_from_parameters(p)
        self.calibration = (
            load_calibration(p['camera_info_file']) if p['camera_info_file'] else None
        )
        log = self.get_logger()
        self.capture = capture_factory(p['source'], settings, log=self._log, clock=self._now)
        granted = self.capture.open()
        log.info(f'{self.capture.source.text} opened; granted: {self.capture.granted_text()}')
        for text in self.capture.mismatches():
            log.warn(f'the device did not grant what was asked: {text}')
        if self.calibration is not None:
            self.calibration.check_size(
                granted['width'], granted['height'], f'camera_info_file {p["camera_info_file"]}'
            )
            self.info = camera_info_message(self.calibration, self.frame_id)
            self.pub_info = qos.publisher(self, contract.TOPIC_CAMERA_INFO)
        self.size_error = ''
        self.published = 0
        self.pub_image = qos.publisher(self, contract.TOPIC_IMAGE)
        self.pub_diag = qos.publisher(self, contract.TOPIC_DIAGNOSTICS)
        self.create_timer(1.0, self._publish_diagnostics)
        self._thread = threading.Thread(target=self._run, name='capture', daemon=True)
        self._thread.start()

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _log(self, level, text):
        # one call site per severity: rclpy refuses a call site whose severity changes
        logger = self.get_logger()
        if level == 'error':
            logger.error(text)
            self._publish_diagnostics()
        elif level == 'warn':
            logger.warn(text)
        else:
            logger.info(text)

    def _run(self):
        while True:
            frame = self.capture.next_frame()
            if frame is None:
                if self.capture.state == 'ended':
                    self._publish_diagnostics()
                return
            try:
                self._publish(frame)
            except Exception as exc:  # the context went down under the thread: stop
                if not self.context.ok():
                    return
                self.get_logger().error(f'frame not published: {exc}')

    def _publish(self, frame):
        pixels = np.asarray(frame.image)
        msg = Image()
        sec = int(frame.stamp // 1)
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, int(round((frame.stamp - sec) * 1e9))
        if msg.header.stamp.nanosec >= 1_000_000_000:
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec + 1, 0
        msg.header.frame_id = self.frame_id
        msg.height, msg.width = pixels.shape[:2]
        if pixels.ndim == 2:
            msg.encoding, msg.step = 'mono8', msg.width
        else:
            if self.encoding == 'rgb8':
                pixels = self._cv2.cvtColor(pixels, self._cv2.COLOR_BGR2RGB)
            msg.encoding, msg.step = self.encoding, 3 * msg.width
        msg.data = np.ascontiguousarray(pixels).tobytes()
        self.pub_image.publish(msg)
        self.published += 1
        if self.calibration is not None:
            if (msg.width, msg.height) != (self.calibration.width, self.calibration.height):
                if not self.size_error:
                    self.size_error = (
                        f'frames of {msg.width} x {msg.height} px, the calibration is for '
                        f'{self.calibration.width} x {self.calibration.height}: camera_info '
                        'withheld (calibrate at this size, or set width and height)'
                    )
                    self.get_logger().error(self.size_error)
                return
            self.size_error = ''
            self.info.header.stamp = msg.header.stamp
            self.pub_info.publish(self.info)

    def _publish_diagnostics(self):
        c = self.capture
        if c.state == 'lost':
            level, message = ERROR, f'{c.last_error}; retrying in {c.retry_in_s:g} s'
        elif c.state == 'ended':
            level = WARN
            message = c.last_error or f'{c.source.text}: end of the file (loop is off)'
        elif self.size_error:
            level, message = ERROR, self.size_error
        elif c.mismatches():
            level, message = WARN, 'streaming; not granted: ' + '; '.join(c.mismatches())
        else:
            level, message = OK, 'streaming'
        values = {
            'source': c.source.text,
            'kind': c.source.kind,
            **{f'granted_{k}': v for k, v in c.granted.items()},
            'encoding': self.encoding,
            'frames_published': self.published,
            'read_failures': c.read_failures,
            'open_failures': c.open_failures,
            'reconnects': c.reconnects,
            'loops': c.loops,
            'last_error': c.last_error,
            'camera_info': 'none' if self.calibration is None else 'published',
        }
        self.publish_status('camera', c.source.text, level, message, values)

    def destroy_node(self):
        self.capture.stop()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.capture.close()
        return super().destroy_node()


def _help():
    return help_text(
        [
            'usage: fish-camera --ros-args -p source:=SOURCE [-p NAME:=VALUE ...]',
            '',
            'A camera node (OpenCV VideoCapture; pip install opencv-python-headless): from a',
            'device (/dev/videoN or an index), a video file (paced at its frame rate) or a',
            'URL (rtsp://, http://); publishes /camera/image_raw, /camera/camera_info (with',
            'camera_info_file) and /diagnostics.',
        ],
        PARAMETERS,
        width=19,
    )


def main(args=None):
    """Entry point of ``fish-camera`` (takes ``--ros-args`` like any ROS node)."""
    return run_node(CameraNode, 'fish-camera', _help(), (TrackerError,), args, large_data=True)


if __name__ == '__main__':
    sys.exit(main())
