"""Robot-side streams: odometry, pedestrians, LiDAR scans, velocity commands, stop.

Frames follow ROS REP-103/105: ``odom`` is the fixed world frame (x, y in m,
yaw in rad, counter-clockwise); twists are in the robot's base frame (x
forward, y left). In the simulator ``odom`` coincides with the world frame.
"""
from __future__ import annotations

from typing import Annotated

import numpy as np

from contracts._base import Contract, contract
from contracts._fields import Arr, F, Qos


@contract("splc.Odometry", version=1, stream="odom", qos=Qos.LATEST, max_bytes=16384)
class Odometry(Contract):
    """Robot pose in the odom frame and its velocity in the base frame."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0, doc="time of the measurement")]
    frame_id: Annotated[str, F(doc="fixed frame of the pose, usually odom")]
    x: Annotated[float, F(unit="m")]
    y: Annotated[float, F(unit="m")]
    yaw: Annotated[float, F(unit="rad")]
    vx: Annotated[float, F(unit="m/s", doc="base-frame forward velocity")]
    vy: Annotated[float, F(unit="m/s", doc="base-frame leftward velocity")]
    wz: Annotated[float, F(unit="rad/s", doc="yaw rate")]


@contract("splc.Pedestrians", version=1, stream="peds", qos=Qos.LATEST, max_bytes=1024 * 1024)
class Pedestrians(Contract):
    """Pedestrian states: ground truth from the simulator or tracks from the leg tracker."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    frame_id: Annotated[str, F(doc="frame of positions and velocities, usually odom")]
    source: Annotated[str, F(choices=("truth", "tracker"))]
    ids: Annotated[np.ndarray, Arr("int32", (None,), doc="stable track or pedestrian ids")]
    position: Annotated[np.ndarray, Arr("float64", (None, 2), unit="m")]
    velocity: Annotated[np.ndarray, Arr("float64", (None, 2), unit="m/s")]
    covariance: Annotated[np.ndarray, Arr("float32", (None, 4, 4), doc="state covariance of [x, y, vx, vy]; zero for truth")]
    radius: Annotated[np.ndarray, Arr("float32", (None,), unit="m", ge=0)]


@contract("splc.LaserScan", version=1, stream="scan", qos=Qos.LATEST, max_bytes=1024 * 1024)
class LaserScan(Contract):
    """A planar scan like sensor_msgs/LaserScan: beam i at angle_min + i * angle_increment."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    frame_id: Annotated[str, F(doc="sensor frame, x forward, y left")]
    angle_min: Annotated[float, F(unit="rad")]
    angle_increment: Annotated[float, F(unit="rad")]
    range_min: Annotated[float, F(unit="m", ge=0)]
    range_max: Annotated[float, F(unit="m", ge=0)]
    scan_time: Annotated[float, F(unit="s", ge=0, doc="time of one revolution")]
    ranges: Annotated[np.ndarray, Arr("float32", (None,), unit="m", finite=False, doc="+inf where no return")]


@contract("splc.VelocityCommand", version=1, stream="cmd_vel", qos=Qos.LATEST, max_bytes=4096)
class VelocityCommand(Contract):
    """A base-frame velocity command, like geometry_msgs/Twist restricted to the plane."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    linear_x: Annotated[float, F(unit="m/s")]
    linear_y: Annotated[float, F(unit="m/s", doc="zero for a differential-drive base")]
    angular_z: Annotated[float, F(unit="rad/s")]
    source: Annotated[str, F(doc="who commanded it")] = ""


@contract("splc.StopCommand", version=1, stream="stop", qos=Qos.LOSSLESS, max_bytes=4096)
class StopCommand(Contract):
    """Emergency stop (stop=True) or release (stop=False); always wins over commands."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    stop: Annotated[bool, F()]
    reason: Annotated[str, F()] = ""


@contract("splc.NavGoal", version=1, stream="goal", qos=Qos.LATEST, max_bytes=4096)
class NavGoal(Contract):
    """Where the robot should go, in the odom frame; republished periodically so late joiners get it."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    frame_id: Annotated[str, F()]
    x: Annotated[float, F(unit="m")]
    y: Annotated[float, F(unit="m")]
    tolerance: Annotated[float, F(unit="m", ge=0, doc="reached when closer than this")]
    episode: Annotated[int, F(ge=0, doc="episode counter of the source, changes with every new goal")]
