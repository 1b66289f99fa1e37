"""Geometry the governor's stop radius needs."""
from __future__ import annotations

import math

import numpy as np


def nearest_clearance(robot_xy: np.ndarray | tuple[float, float], robot_radius: float, peds_xy: np.ndarray,
                      peds_radius: np.ndarray | float) -> float:
    """Smallest gap between the robot's disc and any pedestrian's, m (negative: overlap; +inf: nobody).

    Every pedestrian counts, whatever its direction (a circle, fail-safe);
    a non-finite position or radius gives NaN, which the governor treats as
    inside the stop radius.
    """
    pos = np.asarray(peds_xy, dtype=np.float64).reshape(-1, 2)
    if len(pos) == 0:
        return math.inf
    rad = np.broadcast_to(np.asarray(peds_radius, dtype=np.float64), (len(pos),))
    gaps = np.hypot(pos[:, 0] - float(robot_xy[0]), pos[:, 1] - float(robot_xy[1])) - rad - float(robot_radius)
    if not np.isfinite(gaps).all():
        return math.nan
    return float(gaps.min())
