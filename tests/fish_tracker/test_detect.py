"""Colour segmentation and blobs, against the standard library's HSV and hand-made masks."""

import colorsys

import numpy as np
import pytest

from fish_tracker.detect import (
    GREEN,
    RED,
    BlobLimits,
    MarkerColour,
    colour_mask,
    find_blobs,
    hue_saturation_value,
)
from fish_tracker.errors import TrackerError


def test_hue_saturation_value_agree_with_colorsys():
    rng = np.random.default_rng(2)
    pixels = rng.integers(0, 256, (2000, 3), dtype=np.uint8)
    hue, sat, val = hue_saturation_value(pixels)
    for p, h, s, v in zip(pixels, hue, sat, val, strict=True):
        eh, es, ev = colorsys.rgb_to_hsv(*(p / 255.0))
        assert v == pytest.approx(ev, abs=1e-6) and s == pytest.approx(es, abs=1e-5)
        if es > 0:
            assert min(abs(h - 360 * eh), 360 - abs(h - 360 * eh)) < 1e-3


def test_masks_follow_the_hsv_ranges_including_red_wrapping_through_zero():
    pixels = np.array(
        [
            [
                [230, 30, 60],
                [230, 60, 30],
                [30, 200, 60],
                [95, 115, 130],
                [120, 40, 40],
                [40, 15, 15],
            ]
        ],
        dtype=np.uint8,
    )
    # hue of (230, 30, 60) is 351 deg, of (230, 60, 30) 9 deg: both red; the last is too dark
    assert colour_mask(pixels, RED).tolist() == [[True, True, False, False, True, False]]
    assert colour_mask(pixels, GREEN).tolist() == [[False, False, True, False, False, False]]


def test_a_blob_centroid_is_the_coverage_weighted_centre():
    # a 4 x 4 square of marker colour with a half-covered column on its right
    image = np.full((20, 20, 3), (95, 115, 130), dtype=np.uint8)
    image[5:9, 5:9] = (225, 45, 40)
    image[5:9, 9] = (160, 80, 85)  # half way from the water to the marker
    blobs = find_blobs(image, colour_mask(image, RED), BlobLimits(min_area=4))
    assert len(blobs) == 1
    # weights: 16 full pixels centred on u = 7.0 and four halves at pixel centre u = 9.5
    assert blobs[0].u == pytest.approx((16 * 7.0 + 4 * 0.5 * 9.5) / 18, abs=0.02)
    assert blobs[0].v == pytest.approx(7.0, abs=0.02)
    assert blobs[0].area == pytest.approx(18.0, abs=0.5)


def test_shapes_that_are_not_markers_are_rejected():
    image = np.full((40, 40, 3), (95, 115, 130), dtype=np.uint8)
    image[10, 2:38] = (225, 45, 40)  # a red line
    image[20:23, 20:23] = (225, 45, 40)  # a 9 px dot
    blobs = find_blobs(image, colour_mask(image, RED), BlobLimits(min_area=6))
    assert [(round(b.u, 1), round(b.v, 1)) for b in blobs] == [(21.5, 21.5)]


def test_a_bad_colour_range_is_named():
    with pytest.raises(TrackerError, match='front marker: sat_min must be 0..1'):
        MarkerColour(0, 10, sat_min=2).check('front marker')
