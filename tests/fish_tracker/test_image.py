"""Image message fields -> arrays."""

import numpy as np
import pytest

from fish_tracker.errors import TrackerError
from fish_tracker.image import decode, encode_rgb8


def test_rgb8_bgr8_and_mono8_decode_with_padded_rows():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    padded = np.zeros((2, 12), dtype=np.uint8)
    padded[:, :9] = rgb.reshape(2, 9)
    out, kind = decode('rgb8', 2, 3, 12, padded.tobytes())
    assert kind == 'colour' and np.array_equal(out, rgb)
    out, _ = decode('bgr8', 2, 3, 12, padded.tobytes())
    assert np.array_equal(out, rgb[:, :, ::-1])
    grey = np.array([[1, 2, 3, 0], [4, 5, 6, 0]], dtype=np.uint8)
    out, kind = decode('mono8', 2, 3, 4, grey.tobytes())
    assert kind == 'mono' and out.tolist() == [[1, 2, 3], [4, 5, 6]]


def test_encode_then_decode_is_the_identity():
    rgb = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    h, w, step, data = encode_rgb8(rgb)
    assert np.array_equal(decode('rgb8', h, w, step, data)[0], rgb)


@pytest.mark.parametrize(
    'args, match',
    [
        (
            ('yuv422', 2, 2, 4, bytes(8)),
            "encoding 'yuv422' is not supported: publish one of rgb8, bgr8, mono8",
        ),
        (
            ('rgb8', 2, 2, 6, bytes(11)),
            'holds 11 bytes, 2 rows of 6 need 12: the message is truncated',
        ),
        (('rgb8', 2, 2, 5, bytes(12)), 'step 5 is less than width x channels = 6'),
        (('mono8', 0, 2, 2, b''), 'nothing to track'),
    ],
)
def test_bad_images_are_refused_with_the_reason(args, match):
    with pytest.raises(TrackerError, match=match):
        decode(*args)
