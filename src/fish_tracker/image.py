"""Image messages to numpy arrays, without cv_bridge (which is not on PyPI).

:func:`decode` takes the fields of a ``sensor_msgs/Image`` (so it needs no message
package): rgb8 and bgr8 give an (H, W, 3) RGB view, mono8 an (H, W) view; rows padded to
``step`` are handled without a copy.
"""

import numpy as np

from fish_tracker.errors import TrackerError

ENCODINGS = ('rgb8', 'bgr8', 'mono8')
_CHANNELS = {'rgb8': 3, 'bgr8': 3, 'mono8': 1}


def decode(encoding, height, width, step, data):
    """The pixels of an image message as a numpy array (a view of ``data`` where possible).

    Returns:
        (array, kind): an (H, W, 3) uint8 RGB array and ``'colour'``, or an (H, W) uint8
        array and ``'mono'``.

    Raises:
        TrackerError: an unsupported encoding, or data that does not hold height x step bytes.
    """
    encoding = str(encoding).lower()
    if encoding not in _CHANNELS:
        raise TrackerError(
            f'image encoding {encoding!r} is not supported: publish one of '
            f'{", ".join(ENCODINGS)} (e.g. set your camera driver to rgb8)'
        )
    channels = _CHANNELS[encoding]
    height, width, step = int(height), int(width), int(step)
    if height <= 0 or width <= 0:
        raise TrackerError(f'image of {width} x {height} pixels: nothing to track')
    if step < width * channels:
        raise TrackerError(
            f'image step {step} is less than width x channels = {width * channels} bytes'
        )
    buf = (
        np.frombuffer(data, dtype=np.uint8)
        if not isinstance(data, np.ndarray)
        else (data.reshape(-1).view(np.uint8))
    )
    if buf.size < height * step:
        raise TrackerError(
            f'image data holds {buf.size} bytes, {height} rows of {step} need {height * step}:'
            ' the message is truncated'
        )
    rows = buf[: height * step].reshape(height, step)[:, : width * channels]
    if channels == 1:
        return rows, 'mono'
    pixels = rows.reshape(height, width, 3)
    if encoding == 'bgr8':
        pixels = pixels[:, :, ::-1]
    return pixels, 'colour'


def encode_rgb8(rgb):
    """(H, W, 3) uint8 -> (height, width, step, bytes) of an rgb8 image."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise TrackerError(f'an rgb8 image is (H, W, 3), received shape {rgb.shape}')
    h, w, _ = rgb.shape
    return h, w, 3 * w, rgb.tobytes()
