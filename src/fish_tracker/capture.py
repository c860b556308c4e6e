"""The camera's capture core: a source opened, frames read and paced, a lost device retried.

``fish-camera`` (:mod:`fish_tracker.camera_node`) is a thin node around :class:`Capture`;
the core imports no ROS package, and OpenCV (``opencv-python-headless``, the ``camera``
extra) only in :func:`opencv_opener`, so that the tests drive it with a fake capture and an
injected clock.

A source is a device (``/dev/videoN`` or an index such as ``0``), a URL (``rtsp://``,
``http://``, ``https://``) or a video file:

* a device or a URL is read as fast as it delivers; each frame is stamped when its read
  returns (the capture clock). A read that fails, or a device that cannot be opened again,
  puts the capture in ``lost``: it is released and opened again after a back-off that
  doubles from ``retry_min_s`` to ``retry_max_s``; frames resume when it is back.
* a file is paced at its frame rate (or ``fps`` when given): frame ``n`` of a pass is due
  ``n / fps`` after the pass began, and is stamped with that due time, so the stamps step by
  exactly ``1 / fps`` even when a loaded machine delivers a frame late. At the end it stops
  (``ended``), or with ``loop`` starts again; a reader more than :data:`RESYNC_S` behind
  starts its schedule again from now rather than publish a burst.
"""

import dataclasses
import glob
import math
import os
import threading
import time

from fish_tracker.errors import TrackerError

#: The URL schemes read as a network stream.
URL_SCHEMES = ('rtsp://', 'rtsps://', 'http://', 'https://', 'udp://', 'tcp://')
#: A file reader this far behind its schedule starts it again from now, s.
RESYNC_S = 1.0
#: A file whose container gives no frame rate is played at this, frames/s.
DEFAULT_FILE_FPS = 30.0
#: The capture properties of OpenCV (cv2.CAP_PROP_*), by the names used here: the values
#: are OpenCV's, fixed across its versions, so the core does not import cv2.
PROP = {
    'width': 3,  # CAP_PROP_FRAME_WIDTH
    'height': 4,  # CAP_PROP_FRAME_HEIGHT
    'fps': 5,  # CAP_PROP_FPS
    'frame_count': 7,  # CAP_PROP_FRAME_COUNT
    'pos_frames': 1,  # CAP_PROP_POS_FRAMES
    'exposure': 15,  # CAP_PROP_EXPOSURE
    'auto_exposure': 21,  # CAP_PROP_AUTO_EXPOSURE
    'white_balance': 45,  # CAP_PROP_WB_TEMPERATURE
    'auto_wb': 44,  # CAP_PROP_AUTO_WB
}


class CameraError(TrackerError):
    """A camera source that cannot be opened or read, or a setting it cannot take."""


@dataclasses.dataclass(frozen=True)
class Source:
    """A parsed source: ``kind`` is ``device``, ``url`` or ``file``; ``target`` what OpenCV
    opens (an int index, a device path, a URL or a file path); ``text`` as given."""

    kind: str
    target: object
    text: str

    @property
    def live(self):
        """Whether frames come at the source's own pace (a device or a stream)."""
        return self.kind != 'file'


def available_devices():
    """The video devices of this machine (``/dev/video*``), sorted."""
    return sorted(glob.glob('/dev/video*'))


def parse_source(text):
    """The :class:`Source` of ``text``; a device path or file that does not exist is refused.

    Raises:
        CameraError: an empty source, a missing device or a missing or unreadable file.
    """
    text = str(text).strip()
    if not text:
        raise CameraError(
            'source is empty: give a device (/dev/video0 or 0), a video file or an '
            'rtsp:// or http:// URL'
        )
    if text.isdigit():
        return Source('device', int(text), text)
    if text.lower().startswith(URL_SCHEMES):
        return Source('url', text, text)
    if text.startswith('/dev/'):
        if not os.path.exists(text):
            found = ', '.join(available_devices()) or 'none'
            raise CameraError(
                f'source {text}: no such device (video devices here: {found}); plug the '
                'camera in or give another source'
            )
        return Source('device', text, text)
    if not os.path.isfile(text):
        raise CameraError(
            f'source {text!r}: no such file, and not a device (/dev/videoN, an index) or a '
            'URL (rtsp://, http://): check the path'
        )
    if not os.access(text, os.R_OK):
        raise CameraError(f'source {text}: the file is not readable (permissions?)')
    return Source('file', text, text)


@dataclasses.dataclass(frozen=True)
class Settings:
    """What is asked of the source; 0 (or a negative exposure or white balance) leaves the
    driver's own.

    Attributes:
        width, height: frame size, px (devices and streams; a file plays at its size).
        fps: frames/s asked of a device; a file's pacing rate instead of its own.
        exposure: the driver's exposure value (V4L2: units of 100 us); < 0: automatic.
        white_balance_k: white balance temperature, K; < 0: automatic.
        loop: play a file again from its start at its end.
        retry_min_s, retry_max_s: the back-off between attempts to open a lost source.
    """

    width: int = 0
    height: int = 0
    fps: float = 0.0
    exposure: float = -1.0
    white_balance_k: float = -1.0
    loop: bool = False
    retry_min_s: float = 0.5
    retry_max_s: float = 8.0

    def __post_init__(self):
        for name, low in (('width', 0), ('height', 0), ('fps', 0.0)):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= low):
                raise CameraError(f"{name} must be >= {low} (0: the driver's), received {value}")
        if not 0 < self.retry_min_s <= self.retry_max_s:
            raise CameraError(
                f'retry_min_s ({self.retry_min_s}) must be > 0 and <= retry_max_s '
                f'({self.retry_max_s})'
            )


@dataclasses.dataclass
class Frame:
    """One captured frame: ``image`` as the capture gives it (OpenCV: BGR, (H, W, 3)
    uint8), its ``stamp`` (s, the capture clock) and its ``index`` since the start."""

    image: object
    stamp: float
    index: int


def opencv_opener(source):
    """Open ``source`` (a :class:`Source`) with OpenCV's VideoCapture; None if it does not
    open. Devices through V4L2 (OpenCV's FFmpeg backend cannot open them)."""
    try:
        import cv2
    except ImportError:
        raise CameraError(
            'fish-camera needs OpenCV: pip install opencv-python-headless (or the '
            "robofish 'camera' extra)"
        ) from None
    if source.kind == 'device':
        cap = cv2.VideoCapture(source.target, cv2.CAP_V4L2)
    else:
        cap = cv2.VideoCapture(source.target)
    if not cap.isOpened():
        cap.release()
        return None
    return cap


class Capture:
    """A source opened with its settings, read frame by frame, paced and retried.

    Args:
        source: a :class:`Source` (or its text).
        settings: :class:`Settings`.
        opener: ``opener(source)`` -> an object with OpenCV's VideoCapture methods
            (``read``, ``get``, ``set``, ``release``), or None when it does not open.
        clock: seconds now, for stamps and pacing (a live source's stamp is this clock when
            the read returns).
        sleep: ``sleep(s)`` between frames of a file and before a retry; returns True to
            stop (default: waits on :attr:`stopping`).
        log: ``log(level, text)`` for what is granted, lost and back ('info', 'warn', 'error').
    """

    def __init__(
        self, source, settings=None, opener=opencv_opener, clock=time.time, sleep=None, log=None
    ):
        self.source = source if isinstance(source, Source) else parse_source(source)
        self.settings = settings or Settings()
        self._opener = opener
        self._clock = clock
        self.stopping = threading.Event()
        self._sleep = sleep or self.stopping.wait
        self._log = log or (lambda level, text: None)
        self.cap = None
        #: ``streaming``, ``lost``, ``ended`` or ``stopped`` (before :meth:`open`: ``closed``).
        self.state = 'closed'
        self.last_error = ''
        self.granted = {}
        self.frames = 0
        self.read_failures = 0
        self.open_failures = 0
        self.reconnects = 0
        self.loops = 0
        self.retry_in_s = 0.0
        self._backoff = self.settings.retry_min_s
        self._pass_start = None
        self._pass_frame = 0
        self.fps = None

    # --- opening ----------------------------------------------------------------------

    def open(self):
        """Open the source at start-up and apply the settings; return :attr:`granted`.

        Raises:
            CameraError: it does not open (an unknown or busy device, an unreadable file or
                URL), or a file gives no frame.
        """
        if not self._try_open():
            raise CameraError(self.last_error)
        return self.granted

    def _try_open(self):
        cap = self._opener(self.source)
        if cap is None:
            what = {
                'device': 'the device does not open (unplugged, or busy: another program has it?)',
                'url': 'the stream does not open (wrong URL, host unreachable, or not a video?)',
                'file': 'the file does not open as a video (not a video, or a codec OpenCV '
                'lacks?)',
            }[self.source.kind]
            self.last_error = f'source {self.source.text}: {what}'
            self.open_failures += 1
            return False
        self.cap = cap
        self._apply_settings()
        self.state = 'streaming'
        self._pass_start = None
        self._pass_frame = 0
        return True

    def _apply_settings(self):
        s, cap = self.settings, self.cap
        if self.source.live:
            if s.width and s.height:
                cap.set(PROP['width'], float(s.width))
                cap.set(PROP['height'], float(s.height))
            if s.fps:
                cap.set(PROP['fps'], float(s.fps))
            if s.exposure >= 0:
                cap.set(PROP['auto_exposure'], 1.0)  # V4L2: 1 manual, 3 aperture priority
                cap.set(PROP['exposure'], float(s.exposure))
            if s.white_balance_k >= 0:
                cap.set(PROP['auto_wb'], 0.0)
                cap.set(PROP['white_balance'], float(s.white_balance_k))
        fps = float(cap.get(PROP['fps']) or 0.0)
        fps = fps if math.isfinite(fps) and fps > 0 else 0.0
        self.granted = {
            'width': int(cap.get(PROP['width']) or 0),
            'height': int(cap.get(PROP['height']) or 0),
            'fps': fps,
        }
        if self.source.live:
            for name, asked in (('exposure', s.exposure), ('white_balance', s.white_balance_k)):
                self.granted[name] = float(cap.get(PROP[name])) if asked >= 0 else 'auto'
        if self.source.kind == 'file':
            self.fps = s.fps or fps or DEFAULT_FILE_FPS
            self.granted['frames'] = int(cap.get(PROP['frame_count']) or 0)
            self.granted['paced_fps'] = self.fps

    def mismatches(self):
        """What the device granted against what was asked, as texts (empty: all granted)."""
        s, g, out = self.settings, self.granted, []
        if not self.source.live:
            return out
        if s.width and s.height and (g.get('width'), g.get('height')) != (s.width, s.height):
            out.append(
                f'asked {s.width} x {s.height} px, granted {g.get("width")} x {g.get("height")}'
            )
        if s.fps and abs(g.get('fps', 0.0) - s.fps) > 0.01 * s.fps:
            out.append(f'asked {s.fps:g} frames/s, granted {g.get("fps", 0.0):g}')
        return out

    # --- reading ----------------------------------------------------------------------

    def stop(self):
        """Stop :meth:`frames` (from another thread) and release the source."""
        self.stopping.set()

    def close(self, state='stopped'):
        """Release the source; the capture's state becomes ``state``."""
        if self.cap is not None:
            self.cap.release()
            self.cap = None
        self.state = state

    def next_frame(self):
        """The next frame, waiting for it (pacing, retries); None once stopped or ended."""
        while not self.stopping.is_set():
            if self.cap is None:
                if self.state == 'ended':
                    return None
                if self._sleep(self.retry_in_s):
                    return None
                if self._try_open():
                    self.reconnects += 1
                    self._backoff = self.settings.retry_min_s
                    self.retry_in_s = 0.0
                    self._log('info', f'source {self.source.text} is back: {self._granted_text()}')
                else:
                    self._schedule_retry()
                continue
            if self.source.kind == 'file' and self._wait_due():
                return None
            ok, image = self.cap.read()
            if ok and image is not None:
                stamp = self._stamp()
                self.frames += 1
                self._pass_frame += 1
                return Frame(image, stamp, self.frames - 1)
            if self.source.kind == 'file':
                if self._pass_frame == 0:
                    self.last_error = f'source {self.source.text}: the file holds no frame'
                    self.close('ended')
                    return None
                if not self.settings.loop:
                    self._log(
                        'info',
                        f'{self.source.text}: end of the file after '
                        f'{self._pass_frame} frames (loop is off)',
                    )
                    self.close('ended')
                    return None
                self.loops += 1
                if not self.cap.set(PROP['pos_frames'], 0.0):
                    self.cap.release()
                    self.cap = None
                    if not self._try_open():
                        self.close('ended')
                        return None
                self._pass_start = self._pass_start + self._pass_frame / self.fps
                self._pass_frame = 0
                continue
            self.read_failures += 1
            self.last_error = (
                f'source {self.source.text}: a read failed (unplugged? the link down?)'
            )
            self.cap.release()
            self.cap = None
            self.state = 'lost'
            self._backoff = self.settings.retry_min_s
            self.retry_in_s = self._backoff
            self._log('error', f'{self.last_error}; retrying in {self.retry_in_s:g} s')
        return None

    def _schedule_retry(self):
        self.state = 'lost'
        self._backoff = min(self._backoff * 2, self.settings.retry_max_s)
        self.retry_in_s = self._backoff
        self._log('error', f'{self.last_error}; retrying in {self.retry_in_s:g} s')

    def _wait_due(self):
        """Sleep until the next frame of a file is due; True to stop."""
        now = self._clock()
        if self._pass_start is None:
            self._pass_start, self._pass_frame = now, 0
        due = self._pass_start + self._pass_frame / self.fps
        if now - due > RESYNC_S:
            self._pass_start = now - self._pass_frame / self.fps
            due = now
        if due > now:
            return bool(self._sleep(due - now))
        return False

    def _stamp(self):
        if self.source.kind == 'file':
            return self._pass_start + self._pass_frame / self.fps
        return self._clock()

    def _granted_text(self):
        return ', '.join(
            f'{k} {v:g}' if isinstance(v, float) else f'{k} {v}' for k, v in self.granted.items()
        )

    def granted_text(self):
        """What the source granted, as one line (``width 1280, height 720, fps 30, ...``)."""
        return self._granted_text()
