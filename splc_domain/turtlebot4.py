"""The TurtleBot 4's numbers, declared once: its world profile, the safety governor, the emulator and the
robot adapter all take them from here (Create 3 and RPLIDAR A1 documentation; shared reliability notes §4)."""
from __future__ import annotations

MAX_LINEAR = 0.306
"""Top forward speed without safety_override, m/s (0.46 with ``full``)."""
MAX_ANGULAR = 1.9
"""A conservative yaw-rate ceiling, rad/s."""
MAX_LINEAR_ACCEL = 0.9
"""Create 3 ``wheel_accel_limit``, m/s^2."""
FOOTPRINT_RADIUS = 0.18
"""The base's footprint, a 0.342 m disc, rounded up, m."""
WHEEL_SEPARATION = 0.233
"""Distance between the Create 3's wheels, m."""
LIDAR_HZ = 5.5
"""The RPLIDAR A1's scan rate, Hz."""
LIDAR_BEAMS = 360
"""Beams per RPLIDAR A1 scan (about one per degree)."""
