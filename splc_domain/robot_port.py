"""The robot port: what a navigation stack needs from a robot, simulated or real.

The simulator adapter (``adapters.sim.robot.SimRobot``) and the TurtleBot 4
adapter implement it; services only see this interface, so switching between
them is a configuration change. Frames follow REP-103/105: poses in ``odom``
(x, y m, yaw rad counter-clockwise), twists in the base frame (x forward, y left).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OdometryReading:
    stamp_s: float
    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    wz: float


@dataclass(frozen=True)
class ScanReading:
    """Ranges in m for beams at angle_min + i * angle_increment (+inf: no return)."""

    stamp_s: float
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    scan_time: float
    ranges: np.ndarray


@dataclass(frozen=True)
class PedestrianReading:
    """Pedestrians in the odom frame: ground truth (simulator) or tracks (leg tracker)."""

    stamp_s: float
    ids: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    radius: np.ndarray


@dataclass(frozen=True)
class Twist2D:
    """Base-frame velocity command: linear_x, linear_y m/s, angular_z rad/s."""

    linear_x: float
    linear_y: float
    angular_z: float

    @staticmethod
    def zero() -> "Twist2D":
        return Twist2D(0.0, 0.0, 0.0)


class RobotPort(ABC):
    """A mobile base with odometry and a planar LiDAR; ``start``/``stop`` hold resources."""

    @abstractmethod
    def start(self) -> None:
        """Acquire connections or start simulated time."""

    @abstractmethod
    def stop(self) -> None:
        """Command zero velocity and release everything."""

    @abstractmethod
    def odometry(self) -> OdometryReading | None:
        """The newest odometry, or None before the first one."""

    @abstractmethod
    def scan(self) -> ScanReading | None:
        """The newest scan, or None before the first one."""

    @abstractmethod
    def pedestrians(self) -> PedestrianReading | None:
        """Ground-truth pedestrians where the robot knows them (simulation); None on a real robot."""

    @abstractmethod
    def command(self, twist: Twist2D) -> None:
        """Send a velocity command; the base keeps it until the next one or its own timeout."""

    def goal(self) -> tuple[float, float, float] | None:
        """The navigation goal (x, y, tolerance) in odom where the port knows it (simulation); else None."""
        return None
