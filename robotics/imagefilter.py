"""ImageFilter (thesis 5.3): the RGB-to-hue conversion that cube recognition rests on.

Thesis 6.1.2 keeps only the hue of each pixel, because hue does not change with illumination
and camera orientation and the red cubes have a hue nothing else in the arena has.  Hues are
253 levels, 0..252 for 0..360 degrees, and 255 marks a pixel with no usable hue (grey, white,
black).  Chapter 8 credits part of the detector's reliability to making 'no hue' rare, so the
thresholds below only reject pixels whose hue is dominated by rounding and camera noise.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

HUE_LEVELS = 253
"""Distinct hues, 0..HUE_LEVELS-1 around the colour circle (thesis 6.1.2)."""
NO_HUE = 255
"""Hue value of a pixel that is too grey or too dark to have one (thesis 6.1.2)."""


@dataclass(frozen=True)
class ImageFilter:
    """Hue conversion with the 'no hue' thresholds of one camera.

    `min_saturation` is the least (max - min) / max of a pixel's channels and `min_value` the
    least max / 255: below either, channel noise of a few units would decide the hue.  The
    defaults keep the arena's grey floor and white walls hue-less, even with camera noise, while
    every painted colour (saturation 0.7 and more) keeps its hue.
    """

    min_saturation: float = 0.25
    min_value: float = 0.1

    def __post_init__(self) -> None:
        for name in ("min_saturation", "min_value"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise ValueError(f"ImageFilter.{name} must be in [0, 1), not {value}")

    def hue(self, rgb: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        """(H, W) uint8 hues, 0..252 or NO_HUE, of an (H, W, 3) uint8 RGB image (thesis 6.1.2)."""
        return self.hue_and_value(rgb)[0]

    def hue_and_value(
        self, rgb: npt.NDArray[np.uint8]
    ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]]:
        """The hues of `hue` and each pixel's brightest channel, which they are made from.

        A pixel's hue level depends only on its channels' differences g - r and b - r, and
        whether it has one only on its brightest channel and chroma, so both come from
        tables built once with the formula of 6.1.2.  Per pixel that leaves a few operations
        on contiguous channel planes: numpy is slow along a 3-long channel axis.
        """
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"expected an (H, W, 3) uint8 RGB image, not {rgb.shape} {rgb.dtype}")
        height, width = rgb.shape[:2]
        if rgb.size == 0:
            return np.zeros((height, width), np.uint8), np.zeros((height, width), np.uint8)
        # float32 is exact here: every term and sum is an integer below 2**18.
        keys = cv2.transform(rgb.astype(np.float32), _KEY_TRANSFORM).astype(np.intp)
        levels = _level_table().take(keys).reshape(height, width)
        r, g, b = cv2.split(np.ascontiguousarray(rgb))
        top = np.maximum(np.maximum(r, g), b)
        chroma = top - np.minimum(np.minimum(r, g), b)
        # 255 where a pixel has no hue, 0 elsewhere; NO_HUE is 255.
        grey = cv2.compare(chroma, cv2.LUT(top, self._least_chroma), cv2.CMP_LT)
        return levels | np.asarray(grey, dtype=np.uint8), top

    @functools.cached_property
    def _least_chroma(self) -> npt.NDArray[np.uint8]:
        """Entry t: the least chroma a pixel whose brightest channel is t needs for a hue.

        For a given t the thresholds reject a range of chromas from 0 up; where they reject
        all (t below min_value), 255 does, as chroma <= t < 255 there."""
        top = np.arange(256)
        chroma = top[:, np.newaxis]
        no_hue = (
            (chroma == 0) | (chroma < self.min_saturation * top) | (top < self.min_value * 255.0)
        )
        return np.minimum(no_hue.sum(axis=0), 255).astype(np.uint8)

    def hue_of_rgb(self, r: int, g: int, b: int) -> int:
        """Hue of one colour, e.g. of a paint, on the same scale as `hue`."""
        return int(self.hue(np.array([[[r, g, b]]], dtype=np.uint8))[0, 0])

    @staticmethod
    def hue_mask(hues: npt.NDArray[np.uint8], target: int, tolerance: int) -> npt.NDArray[np.bool_]:
        """Pixels whose hue is within `tolerance` levels of `target` around the hue circle.

        Circular because red, the cube colour, sits at the seam: 252 and 0 are neighbours.
        NO_HUE pixels never match (thesis 6.2.1: 'deviation from a stored hue value').
        """
        if not 0 <= target < HUE_LEVELS:
            raise ValueError(f"target hue must be in 0..{HUE_LEVELS - 1}, not {target}")
        if tolerance < 0:
            raise ValueError(f"hue tolerance must be >= 0, not {tolerance}")
        return np.asarray(cv2.LUT(hues, _near_table(target, tolerance)).view(np.bool_))


@functools.cache
def _near_table(target: int, tolerance: int) -> npt.NDArray[np.uint8]:
    """1 for each of the 256 hue values that `ImageFilter.hue_mask` matches, else 0: one
    table lookup per pixel instead of the circular distance."""
    hues = np.arange(256)
    gap = np.abs(hues - target) % HUE_LEVELS
    near = (np.minimum(gap, HUE_LEVELS - gap) <= tolerance) & (hues != NO_HUE)
    return near.astype(np.uint8)


_KEY_TRANSFORM = np.array([[-512, 511, 1, 255 * 512]], dtype=np.float32)
"""A pixel's key, r g b weighted and offset: 511 (g - r + 255) + (b - r + 255), 0..511**2-1."""


@functools.cache
def _level_table() -> npt.NDArray[np.uint8]:
    """Hue level of every (g - r, b - r), flat in the order of the pixel keys.

    Levels round the position on the colour circle in sixths, 0 = red, 2 = green, 4 = blue
    (6.1.2), computed in float64 from the exact chroma.  The entry of zero chroma does not
    matter: such pixels have no hue."""
    step = np.arange(-255, 256)
    dg, db = np.meshgrid(step, step, indexing="ij")
    r = np.maximum(0, np.maximum(-dg, -db))  # the darkest pixel with these differences
    g, b = r + dg, r + db
    top = np.maximum(np.maximum(r, g), b)
    span = np.maximum(top - np.minimum(np.minimum(r, g), b), 1).astype(np.float32)
    sixths = np.where(
        top == r, (g - b) / span, np.where(top == g, (b - r) / span + 2.0, (r - g) / span + 4.0)
    )
    levels = np.rint(sixths * (HUE_LEVELS / 6.0)).astype(np.int64) % HUE_LEVELS
    return levels.astype(np.uint8).ravel()
