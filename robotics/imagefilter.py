"""ImageFilter (thesis 5.3): the RGB-to-hue conversion that cube recognition rests on.

Thesis 6.1.2 keeps only the hue of each pixel, because hue does not change with illumination
and camera orientation and the red cubes have a hue nothing else in the arena has.  Hues are
253 levels, 0..252 for 0..360 degrees, and 255 marks a pixel with no usable hue (grey, white,
black).  Chapter 8 credits part of the detector's reliability to making 'no hue' rare, so the
thresholds below only reject pixels whose hue is dominated by rounding and camera noise.
"""

from __future__ import annotations

from dataclasses import dataclass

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
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"expected an (H, W, 3) uint8 RGB image, not {rgb.shape} {rgb.dtype}")
        px = rgb.astype(np.int32)
        r, g, b = px[..., 0], px[..., 1], px[..., 2]
        top, chroma = px.max(axis=2), np.ptp(px, axis=2)
        span = np.maximum(chroma, 1).astype(np.float32)
        # Position on the colour circle in sixths (0 = red, 2 = green, 4 = blue).
        sixths = np.where(
            top == r, (g - b) / span, np.where(top == g, (b - r) / span + 2.0, (r - g) / span + 4.0)
        )
        levels = np.rint(sixths * (HUE_LEVELS / 6.0)).astype(np.int32) % HUE_LEVELS
        no_hue = (
            (chroma == 0) | (chroma < self.min_saturation * top) | (top < self.min_value * 255.0)
        )
        return np.where(no_hue, NO_HUE, levels).astype(np.uint8)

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
        gap = np.abs(hues.astype(np.int16) - target) % HUE_LEVELS
        near = np.minimum(gap, HUE_LEVELS - gap) <= tolerance
        return np.asarray(near & (hues != NO_HUE))
