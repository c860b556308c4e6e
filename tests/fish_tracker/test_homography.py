"""The pixel <-> tank homography."""

import numpy as np
import pytest

from fish_tracker.errors import TrackerError
from fish_tracker.homography import Homography


def test_the_default_maps_image_corners_onto_tank_corners():
    H = Homography.default(1280, 720)
    np.testing.assert_allclose(
        H.to_tank([[0, 0], [1280, 0], [1280, 720], [0, 720]]),
        [[0, 2], [3, 2], [3, 0], [0, 0]],
        atol=1e-12,
    )
    # the image centre is the tank centre; x grows to the right, y up the image
    np.testing.assert_allclose(H.to_tank([640, 360]), [1.5, 1.0], atol=1e-12)
    np.testing.assert_allclose(H.to_tank([640 + 128, 360 - 36]), [1.8, 1.1], atol=1e-12)


def test_a_projective_homography_is_recovered_from_points():
    truth = np.array([[2.1e-3, 1.5e-4, -0.05], [-2.0e-4, -2.6e-3, 1.9], [3e-5, -4e-5, 1.0]])
    rng = np.random.default_rng(1)
    uv = rng.uniform([0, 0], [1280, 720], (12, 2))
    q = np.column_stack([uv, np.ones(12)]) @ truth.T
    xy = q[:, :2] / q[:, 2:]
    H = Homography.from_points(uv, xy)
    test = rng.uniform([0, 0], [1280, 720], (50, 2))
    q = np.column_stack([test, np.ones(50)]) @ truth.T
    np.testing.assert_allclose(H.to_tank(test), q[:, :2] / q[:, 2:], atol=1e-9)
    np.testing.assert_allclose(H.to_image(H.to_tank(test)), test, atol=1e-7)


def test_pixels_per_metre_of_the_default():
    H = Homography.default(1280, 720)
    assert H.pixels_per_metre([1.5, 1.0]) == pytest.approx(0.5 * (1280 / 3 + 720 / 2))


@pytest.mark.parametrize(
    'image, tank, match',
    [
        ([(0, 0), (1, 0), (1, 1)], [(0, 0), (1, 0), (1, 1)], 'at least 4 point pairs'),
        ([(0, 0), (1, 0), (2, 0), (3, 0)], [(0, 0), (1, 0), (2, 0), (3, 0)], 'collinear'),
        ([(0, 0), (1, 0), (1, 1), (0, 1)], [(0, 0), (1, 0), (1, 1)], '4 image points for 3'),
        ([(0, 0), (1, 0), (1, 1), (0, np.nan)], [(0, 0), (1, 0), (1, 1), (0, 1)], 'finite'),
    ],
)
def test_bad_calibrations_say_what_is_wrong(image, tank, match):
    with pytest.raises(TrackerError, match=match):
        Homography.from_points(image, tank)
