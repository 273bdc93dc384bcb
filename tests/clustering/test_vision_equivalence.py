"""The whole-array image recognition gives exactly the results of the reference forms.

`vision_reference` holds the per-row and per-column forms the recognition is defined by.
The hue conversion is compared on every 24-bit colour; the detectors on camera frames
rendered in generated arenas (with and without camera noise), on random-noise images, and on
images built to hit the edge cases of each scan.
"""

from __future__ import annotations

import numpy as np
import pytest

from robotics.imagefilter import HUE_LEVELS, NO_HUE, ImageFilter
from tests.clustering import vision_reference as ref

FILTER = ImageFilter()
FILTERS = (FILTER, ImageFilter(0.0, 0.0), ImageFilter(0.5, 0.3), ImageFilter(0.95, 0.9))


# hue conversion ---------------------------------------------------------------------------
def test_hue_is_the_reference_on_every_colour() -> None:
    """All 2**24 colours, sixteen red levels to an image."""
    g, b = np.meshgrid(np.arange(256), np.arange(256), indexing="ij")
    for low in range(0, 256, 16):
        r = np.arange(low, low + 16)[:, np.newaxis, np.newaxis]
        image = np.stack(np.broadcast_arrays(r, g, b), axis=-1).astype(np.uint8).reshape(-1, 256, 3)
        np.testing.assert_array_equal(FILTER.hue(image), ref.hue(FILTER, image))


@pytest.mark.parametrize("image_filter", FILTERS)
def test_hue_is_the_reference_for_other_thresholds(image_filter: ImageFilter) -> None:
    rng = np.random.default_rng(1)
    images = [rng.integers(0, 256, (60, 80, 3), dtype=np.uint8) for _ in range(20)]
    greys = np.repeat(np.arange(256, dtype=np.uint8), 3).reshape(16, 16, 3)
    saturated = np.zeros((6, 256, 3), dtype=np.uint8)
    for k in range(6):  # round the colour circle at full saturation and value
        saturated[k, :, k % 3] = 255
        saturated[k, :, (k + 1) % 3] = np.arange(256) if k % 2 == 0 else 255 - np.arange(256)
    for image in (*images, greys, saturated, saturated // 3, saturated[:, ::-1]):
        hues, value = image_filter.hue_and_value(image)
        np.testing.assert_array_equal(hues, ref.hue(image_filter, image))
        np.testing.assert_array_equal(value, image.max(axis=2))


def test_hue_takes_odd_shapes_and_views() -> None:
    image = np.random.default_rng(2).integers(0, 256, (9, 7, 3), dtype=np.uint8)
    for view in (image[:1], image[:, :1], image[::2, ::-3], image.transpose(1, 0, 2), image[:0]):
        np.testing.assert_array_equal(FILTER.hue(view), ref.hue(FILTER, view))


def test_hue_mask_is_the_reference_for_every_hue() -> None:
    hues = np.arange(256, dtype=np.uint8).reshape(16, 16)
    for target in (0, 1, 5, 126, 250, HUE_LEVELS - 1):
        for tolerance in (0, 1, 3, 40, 126, 127, 300):
            np.testing.assert_array_equal(
                ImageFilter.hue_mask(hues, target, tolerance), ref.hue_mask(hues, target, tolerance)
            )
    assert not ImageFilter.hue_mask(np.full(4, NO_HUE, dtype=np.uint8), 0, 300).any()
