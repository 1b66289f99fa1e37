"""Hand-built 2-D scans for the tracker tests, independent of adapters.sim.lidar.

Beams follow the RPLIDAR A1 layout the tracker is tuned for: 360 beams, beam
``i`` at ``-pi + i * 2pi/360`` in the robot frame, ``inf`` where nothing is hit.
Circles and segments are intersected per beam in plain Python.
"""
from __future__ import annotations

import math

import numpy as np

N_BEAMS = 360
ANGLE_MIN = -math.pi
ANGLE_INC = 2.0 * math.pi / N_BEAMS
RANGE_MIN, RANGE_MAX = 0.15, 12.0
LEG_R = 0.06


def beam_angle(i: int) -> float:
    return ANGLE_MIN + i * ANGLE_INC


def beam_of(angle: float) -> int:
    """Index of the beam nearest to ``angle`` (robot frame)."""
    return int(round((math.remainder(angle, 2 * math.pi) - ANGLE_MIN) / ANGLE_INC)) % N_BEAMS


def to_robot(points_odom: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Odom points (n,2) into the frame of a robot at ``pose``."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(points_odom, dtype=float).reshape(-1, 2) - [x, y]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)


def scan(circles: list[tuple[float, float, float]] = (), segments: list[tuple[float, float, float, float]] = (),
         noise: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """Ranges (360,) of circles (cx, cy, r) and segments (x0, y0, x1, y1) in the robot frame."""
    out = np.full(N_BEAMS, np.inf)
    for i in range(N_BEAMS):
        dx, dy = math.cos(beam_angle(i)), math.sin(beam_angle(i))
        best = math.inf
        for cx, cy, r in circles:
            along = cx * dx + cy * dy
            miss2 = cx * cx + cy * cy - along * along
            if along > 0 and miss2 <= r * r:
                best = min(best, along - math.sqrt(r * r - miss2))
        for x0, y0, x1, y1 in segments:
            ex, ey = x1 - x0, y1 - y0
            den = dx * ey - dy * ex
            if abs(den) < 1e-12:
                continue
            t = (x0 * ey - y0 * ex) / den  # distance along the beam
            u = (x0 * dy - y0 * dx) / den  # position along the segment
            if t > 0 and 0.0 <= u <= 1.0:
                best = min(best, t)
        out[i] = best
    if noise > 0:
        assert rng is not None
        out = out + rng.normal(0.0, noise, N_BEAMS)
    out[(out < RANGE_MIN) | (out > RANGE_MAX)] = np.inf
    return out


def person_circles(centre: tuple[float, float], heading: float = 0.0, half_hip: float = 0.1,
                   swing: float = 0.0) -> list[tuple[float, float, float]]:
    """Two leg circles of a person at ``centre`` (robot frame) facing ``heading``."""
    fx, fy = math.cos(heading), math.sin(heading)
    lx, ly = -fy, fx
    cx, cy = centre
    return [(cx + half_hip * lx + swing * fx, cy + half_hip * ly + swing * fy, LEG_R),
            (cx - half_hip * lx - swing * fx, cy - half_hip * ly - swing * fy, LEG_R)]
