"""PSD distance sensors (thesis 2.1): front, front-left and front-right.

Each sensor sits on the rim of the body and measures along its axis with
``segment_query_first``.  Readings are accurate from 10 to 20 cm, noisy beyond, capped at
the maximum range, and too large at very short range, where the infra-red signal bounces
more than once before it is received.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from world.model import NoiseModel, PsdModel


def true_distances(
    space: pymunk.Space, x: float, y: float, theta: float, radius: float, model: PsdModel
) -> list[float]:
    """Distance from the rim to the first obstacle along each sensor axis, capped at max range."""
    out = []
    for angle_deg in model.angles_deg:
        a = theta + math.radians(angle_deg)
        ca, sa = math.cos(a), math.sin(a)
        start = (x + ca * (radius + 1e-4), y + sa * (radius + 1e-4))
        end = (start[0] + ca * model.max_range_m, start[1] + sa * model.max_range_m)
        hit = space.segment_query_first(start, end, 0.0, pymunk.ShapeFilter())
        out.append(model.max_range_m if hit is None else hit.alpha * model.max_range_m)
    return out


def reading(true_m: float, model: PsdModel, noise: NoiseModel, rng: np.random.Generator) -> float:
    """What the sensor reports for a true distance."""
    d = true_m
    if d < model.min_range_m:
        d = model.min_range_m + model.close_overestimate * (model.min_range_m - d)
    sigma = noise.psd_sigma_m + noise.psd_sigma_rel * d
    if sigma > 0 and true_m < model.max_range_m:
        d += float(rng.normal(0.0, sigma))
    return float(min(max(d, 0.0), model.max_range_m))
