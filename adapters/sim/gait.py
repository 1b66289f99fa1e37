"""Pedestrian legs for the simulated LiDAR: two swinging circles per pedestrian.

A 2-D LiDAR mounted low on a robot (RPLIDAR A1 on a TurtleBot 4) sees people
as two leg cross-sections, and leg detectors cluster exactly those. The crowd
simulation only knows a body centre and a velocity, so this module turns
``(position, velocity, gait phase)`` into two leg centres:

* the legs sit ``hip_half_width`` either side of the centre, perpendicular to
  the walking direction (``legs[:, 0]`` on the left of the heading, ``legs[:, 1]``
  on the right);
* each swings fore/aft along the heading by ``amplitude * sin(phase)``, the
  right leg in anti-phase (``-amplitude * sin(phase)``);
* the amplitude grows in proportion to speed and saturates at
  ``max_amplitude`` once the speed reaches ``full_amplitude_speed``, so a
  standing pedestrian has both legs side by side;
* the phase advances with distance walked, ``2*pi`` per ``stride_length`` (one
  full gait cycle: the same leg back to the same place relative to the body).

Heading is the direction of the velocity. Below ``min_heading_speed`` the
velocity direction is noise, so the previous heading is kept (the caller stores
it between steps, see :func:`walking_heading`).

Pure numpy, no simulator state: all functions work on arrays of N pedestrians.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class GaitConfig:
    """Leg model parameters, all in metres / seconds."""

    leg_diameter: float = 0.12
    hip_half_width: float = 0.1
    stride_length: float = 0.7
    max_amplitude: float = 0.25
    full_amplitude_speed: float = 1.3
    min_heading_speed: float = 0.05

    def __post_init__(self) -> None:
        for name in ("leg_diameter", "stride_length", "full_amplitude_speed"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        for name in ("hip_half_width", "max_amplitude", "min_heading_speed"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")

    @property
    def leg_radius(self) -> float:
        return self.leg_diameter / 2.0


DEFAULT_GAIT = GaitConfig()


def walking_heading(
    ped_vel: np.ndarray, prev_heading: np.ndarray | None = None, config: GaitConfig = DEFAULT_GAIT
) -> np.ndarray:
    """Heading (rad, world frame, atan2(vy, vx)) of N pedestrians, shape (N,).

    Pedestrians slower than ``min_heading_speed`` keep ``prev_heading``; with no
    previous heading they face +x (heading 0). Store the result and pass it
    back next step so that a pedestrian who stops keeps facing the same way.
    """
    v = np.asarray(ped_vel, dtype=float).reshape(-1, 2)
    heading = np.arctan2(v[:, 1], v[:, 0])
    slow = np.hypot(v[:, 0], v[:, 1]) < config.min_heading_speed
    fallback = np.zeros(len(v)) if prev_heading is None else np.asarray(prev_heading, dtype=float)
    return np.where(slow, fallback, heading)


def swing_amplitude(ped_vel: np.ndarray, config: GaitConfig = DEFAULT_GAIT) -> np.ndarray:
    """Fore/aft swing amplitude (m) of each pedestrian, shape (N,)."""
    v = np.asarray(ped_vel, dtype=float).reshape(-1, 2)
    speed = np.hypot(v[:, 0], v[:, 1])
    return config.max_amplitude * np.minimum(speed / config.full_amplitude_speed, 1.0)


def advance_phase(
    phase: np.ndarray, ped_vel: np.ndarray, dt: float, config: GaitConfig = DEFAULT_GAIT
) -> np.ndarray:
    """Gait phase after walking ``|v| * dt``: ``phase + 2*pi*|v|*dt/stride_length``, wrapped to [0, 2*pi).

    Tying the phase to distance rather than time makes a slow walker swing
    slowly and a standing one not at all.
    """
    v = np.asarray(ped_vel, dtype=float).reshape(-1, 2)
    distance = np.hypot(v[:, 0], v[:, 1]) * dt
    return np.mod(np.asarray(phase, dtype=float) + TWO_PI * distance / config.stride_length, TWO_PI)


def initial_phase(n: int, rng: np.random.Generator) -> np.ndarray:
    """Random phases in [0, 2*pi), so that a crowd does not walk in lockstep."""
    return rng.uniform(0.0, TWO_PI, size=n)


def leg_positions(
    ped_pos: np.ndarray,
    ped_vel: np.ndarray,
    phase: np.ndarray,
    prev_heading: np.ndarray | None = None,
    config: GaitConfig = DEFAULT_GAIT,
) -> np.ndarray:
    """Leg centres of N pedestrians, shape (N, 2 legs, 2 xy), world frame.

    ``legs[:, 0]`` is the left leg (``+hip_half_width`` along the heading's left
    normal), ``legs[:, 1]`` the right. ``prev_heading`` (N,) is used for
    pedestrians too slow to have a heading of their own (see
    :func:`walking_heading`).
    """
    pos = np.asarray(ped_pos, dtype=float).reshape(-1, 2)
    heading = walking_heading(ped_vel, prev_heading, config)
    fwd = np.stack([np.cos(heading), np.sin(heading)], axis=1)  # (N,2)
    left = np.stack([-fwd[:, 1], fwd[:, 0]], axis=1)  # fwd rotated by +90 deg
    swing = swing_amplitude(ped_vel, config) * np.sin(np.asarray(phase, dtype=float))  # (N,)
    side = np.array([1.0, -1.0])  # left leg, right leg; also the anti-phase sign
    # (N,1,2) + (N,2,1)*(N,1,2): lateral hip offset plus opposite fore/aft swing.
    return (
        pos[:, None, :]
        + config.hip_half_width * side[None, :, None] * left[:, None, :]
        + (swing[:, None] * side[None, :])[:, :, None] * fwd[:, None, :]
    )


def leg_circles(legs: np.ndarray, config: GaitConfig = DEFAULT_GAIT) -> tuple[np.ndarray, np.ndarray]:
    """Flatten (N,2,2) leg centres into LiDAR circles: centres (2N,2) and radii (2N,)."""
    xy = np.asarray(legs, dtype=float).reshape(-1, 2)
    return xy, np.full(len(xy), config.leg_radius)
