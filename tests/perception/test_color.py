"""The HSV colour histogram (OpenCV)."""

import numpy as np
import pytest

from graspling.errors import EmptyCloud, InvalidInput
from graspling.perception.color import color_histogram


def test_pure_colours_fall_in_their_hue_bins():
    rgb = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    for colour, hue_bin in zip(rgb, (0, 2, 4)):  # 0, 120, 240 degrees with 6 hue bins
        h = color_histogram(colour[None], bins=(6, 2, 2)).reshape(6, 2, 2)
        assert h[hue_bin, 1, 1] == 1.0


def test_histogram_is_normalised_and_sized_by_bins(rng):
    h = color_histogram(rng.random((500, 3)), bins=(8, 4, 4))
    assert h.shape == (128,) and h.sum() == pytest.approx(1.0) and h.min() >= 0


def test_grey_has_zero_saturation():
    h = color_histogram(np.full((10, 3), 0.5), bins=4).reshape(4, 4, 4)
    assert h[:, 0, :].sum() == 1.0 and h[:, :, 1].sum() == 1.0  # V = 0.5 just below 2/4


def test_bad_colours_raise():
    with pytest.raises(EmptyCloud):
        color_histogram(np.zeros((0, 3)))
    with pytest.raises(InvalidInput):
        color_histogram(np.zeros((4, 4)))
    with pytest.raises(InvalidInput):
        color_histogram(np.array([[np.nan, 0, 0]]))
    with pytest.raises(InvalidInput):
        color_histogram(np.zeros((4, 3)), bins=(0, 1, 1))


def test_lab_gives_the_cie_values_and_white_is_neutral():
    from graspling.perception.color import rgb_to_lab

    # the sRGB primaries' CIE L*a*b* (D65), as published for the sRGB space
    primaries = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(rgb_to_lab(primaries), [[53.24, 80.09, 67.20], [87.73, -86.18, 83.18],
                                                       [32.30, 79.19, -107.86]], atol=0.05)
    np.testing.assert_allclose(rgb_to_lab(np.array([[1.0, 1.0, 1.0]])), [[100.0, 0.0, 0.0]], atol=1e-3)
    # out-of-range values are clipped, as the colours of a noisy sensor may be
    np.testing.assert_allclose(rgb_to_lab(np.array([[1.5, -0.2, 0.0]])),
                               rgb_to_lab(np.array([[1.0, 0.0, 0.0]])))
