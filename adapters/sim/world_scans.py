"""LiDAR scans of many lockstep crowd worlds: the realtime simulator's sensor model, batched.

The realtime simulator (:class:`adapters.sim.robot.SimRobot`) turns each
pedestrian into two swinging legs (:mod:`adapters.sim.gait`) and renders an
RPLIDAR A1-like scan (:mod:`adapters.sim.lidar`). :class:`WorldScanner` does
the same for the B worlds of a lockstep batch: per world slot it keeps the
gait phase and heading of every pedestrian, advances them after every step
exactly as ``SimRobot`` does (phase by distance walked, heading kept below
walking speed), and renders one scan per active world with
:func:`adapters.sim.lidar.render_world_scans` (the numbers of
:func:`~adapters.sim.lidar.render_scan`, vectorised over worlds).

Per episode, not per process: a slot's gait phases and LiDAR noise come from
a generator seeded with the episode's seed (:data:`LIDAR_STREAM` keeps it
apart from the scenario's own stream), so an episode's scans do not depend on
the slot it runs in, on the other worlds of the batch or on their number.
Phases are drawn afresh and headings start at +x at each episode start (the
realtime robot, one long-lived world, draws its phases once).
"""
from __future__ import annotations

import numpy as np

from adapters.sim.gait import DEFAULT_GAIT, GaitConfig, advance_phase, initial_phase, leg_positions, walking_heading
from adapters.sim.lidar import LidarConfig, render_world_scans

LIDAR_STREAM = 0x5CA9
"""Second seed word of every episode's LiDAR generator, ``default_rng([seed, LIDAR_STREAM])``."""


class WorldScanner:
    """Gait state and LiDAR noise generators of ``num_worlds`` world slots of ``num_peds`` pedestrians."""

    def __init__(self, num_worlds: int, num_peds: int, lidar: LidarConfig | None = None, gait: GaitConfig = DEFAULT_GAIT) -> None:
        self.lidar, self.gait = lidar or LidarConfig(), gait
        self.phase = np.zeros((num_worlds, num_peds))
        self.heading = np.zeros((num_worlds, num_peds))
        self.rngs = [np.random.default_rng([0, LIDAR_STREAM]) for _ in range(num_worlds)]

    def reset(self, slot: int, seed: int, ped_vel: np.ndarray) -> None:
        """A new episode in ``slot``: fresh gait phases and noise stream from the episode's ``seed``."""
        rng = np.random.default_rng([int(seed), LIDAR_STREAM])
        self.rngs[slot] = rng
        self.phase[slot] = initial_phase(self.phase.shape[1], rng)
        self.heading[slot] = walking_heading(ped_vel)

    def advance(self, ped_vel: np.ndarray, dt: float) -> None:
        """After a step of every world: ``ped_vel`` (W, N, 2) the velocities the step produced."""
        v = np.asarray(ped_vel, dtype=float).reshape(-1, 2)
        shape = self.phase.shape
        self.phase = advance_phase(self.phase.reshape(-1), v, dt, self.gait).reshape(shape)
        self.heading = walking_heading(v, self.heading.reshape(-1), self.gait).reshape(shape)

    def legs(self, rows: np.ndarray, ped_pos: np.ndarray, ped_vel: np.ndarray) -> np.ndarray:
        """Leg centres of the worlds ``rows``, (B, 2N, 2): ``ped_pos``/``ped_vel`` (B, N, 2) of those worlds."""
        pos = np.asarray(ped_pos, dtype=float)
        b, n = pos.shape[:2]
        legs = leg_positions(pos.reshape(-1, 2), np.asarray(ped_vel, dtype=float).reshape(-1, 2),
                             self.phase[rows].reshape(-1), self.heading[rows].reshape(-1), self.gait)
        return legs.reshape(b, 2 * n, 2)

    def render(self, rows: np.ndarray, robot_pose: np.ndarray, ped_pos: np.ndarray, ped_vel: np.ndarray) -> np.ndarray:
        """(B, num_beams) float32 scans of the worlds ``rows`` with robots at ``robot_pose`` (B, 3) = (x, y, theta)."""
        legs = self.legs(rows, ped_pos, ped_vel)
        rngs = [self.rngs[int(r)] for r in rows] if self.lidar.noise_std > 0 else None
        return render_world_scans(self.lidar, robot_pose, legs, np.full(legs.shape[:2], self.gait.leg_radius), rngs)
