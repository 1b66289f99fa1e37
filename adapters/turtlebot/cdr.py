"""ROS 2 messages of the TurtleBot 4 as CDR bytes, and conversions to the robot port's readings.

Every byte is made and read by rosbags (``serialize_cdr`` / ``deserialize_cdr``
of the chosen distro's typestore); nothing here packs CDR by hand. Payloads
are little-endian CDR with the encapsulation header ``00 01 00 00``, as
rmw_zenoh and zenoh-bridge-ros2dds carry them. Decoding also accepts
big-endian CDR and up to 3 bytes of trailing padding (rosbags' rules).

Conversions (frames per REP-103/105, as in :mod:`splc_domain.robot_port`):

* ``nav_msgs/msg/Odometry`` -> :class:`OdometryReading`: position from
  ``pose.pose.position``, yaw from the orientation quaternion, velocity from
  ``twist.twist``, which ROS defines in ``child_frame_id`` (the base frame), so
  it is taken as is (vx forward, vy left, wz yaw rate).
* ``sensor_msgs/msg/LaserScan`` -> :class:`ScanReading`: angles and limits as
  in the message; every range that is not finite or lies outside
  ``[range_min, range_max]`` becomes ``+inf`` (the port's one "no return" value).
* :class:`Twist2D` -> ``geometry_msgs/msg/Twist`` or ``TwistStamped`` (header
  stamp = the given time, ``frame_id`` "base_link" by default).
"""
from __future__ import annotations

import math
import time
from functools import cache
from typing import Any

import numpy as np
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore

from splc_domain.robot_port import OdometryReading, ScanReading, Twist2D
from contracts.errors import SplcError

LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
MESSAGE_TYPES = (LASER_SCAN, ODOMETRY, TWIST, TWIST_STAMPED)
#: ``cmd_vel_type`` setting -> full ROS type name.
CMD_VEL_TYPES = {"Twist": TWIST, "TwistStamped": TWIST_STAMPED}

DISTROS = ("jazzy", "humble")
_STORES = {"jazzy": Stores.ROS2_JAZZY, "humble": Stores.ROS2_HUMBLE}
CDR_HEADER = b"\x00\x01\x00\x00"


class CdrError(SplcError, ValueError):
    """Bytes that are not a valid CDR message of the expected type."""


@cache
def typestore(distro: str = "jazzy") -> Any:
    """The rosbags typestore of a ROS 2 distro (cached; one per process)."""
    if distro not in _STORES:
        raise ValueError(f"distro: {distro!r} is not one of {list(DISTROS)}")
    return get_typestore(_STORES[distro])


def stamp_of_ns(ns: int, distro: str = "jazzy") -> Any:
    """A ``builtin_interfaces/msg/Time`` for a time in ns."""
    t = typestore(distro).types["builtin_interfaces/msg/Time"]
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return t(sec=sec, nanosec=nanosec)


def ns_of_seconds(t: float) -> int:
    """Float seconds -> int ns without the rounding of ``t * 1e9`` at epoch magnitudes."""
    sec = math.floor(t)
    return int(sec) * 1_000_000_000 + int(round((t - sec) * 1e9))


def ns_of_stamp(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about z, rad in (-pi, pi]) of a unit quaternion, ZYX convention."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_of_yaw(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a pure rotation about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


class RosCodec:
    """Encode and decode the TurtleBot's messages with one distro's typestore."""

    def __init__(self, distro: str = "jazzy") -> None:
        self.distro = distro
        self.store = typestore(distro)
        self.types = self.store.types

    # -- raw --------------------------------------------------------------------------
    def serialize(self, msg: object, msgtype: str) -> bytes:
        return bytes(self.store.serialize_cdr(msg, msgtype))

    def deserialize(self, data: bytes | memoryview, msgtype: str) -> Any:
        """rosbags' deserialiser; any failure is a :class:`CdrError`."""
        try:
            return self.store.deserialize_cdr(data, msgtype)
        except (SerdeError, ValueError, TypeError, IndexError, KeyError) as exc:
            raise CdrError(f"{msgtype}: {exc}") from None

    def _header(self, stamp_ns: int, frame_id: str) -> Any:
        return self.types["std_msgs/msg/Header"](stamp=stamp_of_ns(stamp_ns, self.distro), frame_id=frame_id)

    # -- LaserScan --------------------------------------------------------------------
    def scan_message(self, scan: ScanReading, frame_id: str = "rplidar_link", time_increment: float = 0.0) -> Any:
        ranges = np.asarray(scan.ranges, dtype=np.float32)
        n = len(ranges)
        return self.types[LASER_SCAN](
            header=self._header(ns_of_seconds(scan.stamp_s), frame_id),
            angle_min=float(scan.angle_min),
            angle_max=float(scan.angle_min + (n - 1) * scan.angle_increment),
            angle_increment=float(scan.angle_increment),
            time_increment=float(time_increment),
            scan_time=float(scan.scan_time),
            range_min=float(scan.range_min),
            range_max=float(scan.range_max),
            ranges=ranges,
            intensities=np.zeros(0, dtype=np.float32),
        )

    def encode_scan(self, scan: ScanReading, frame_id: str = "rplidar_link", time_increment: float = 0.0) -> bytes:
        return self.serialize(self.scan_message(scan, frame_id, time_increment), LASER_SCAN)

    @staticmethod
    def scan_reading(msg: Any, stamp_s: float | None = None, yaw_offset: float = 0.0) -> ScanReading:
        """``stamp_s`` None: the header stamp. ``yaw_offset`` turns the beams (laser mounted rotated)."""
        ranges = np.array(msg.ranges, dtype=np.float32)
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(ranges) | (ranges < msg.range_min) | (ranges > msg.range_max)
        ranges[bad] = np.inf
        stamp = ns_of_stamp(msg.header.stamp) / 1e9 if stamp_s is None else stamp_s
        return ScanReading(stamp, float(msg.angle_min) + yaw_offset, float(msg.angle_increment), float(msg.range_min),
                           float(msg.range_max), float(msg.scan_time), ranges)

    def decode_scan(self, data: bytes | memoryview, stamp_s: float | None = None, yaw_offset: float = 0.0) -> ScanReading:
        return self.scan_reading(self.deserialize(data, LASER_SCAN), stamp_s, yaw_offset)

    # -- Odometry ---------------------------------------------------------------------
    def odometry_message(self, odom: OdometryReading, frame_id: str = "odom", child_frame_id: str = "base_link",
                         pose_covariance: np.ndarray | None = None, twist_covariance: np.ndarray | None = None) -> Any:
        t = self.types
        qx, qy, qz, qw = quaternion_of_yaw(odom.yaw)
        pose = t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=float(odom.x), y=float(odom.y), z=0.0),
                                           orientation=t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))
        vec = t["geometry_msgs/msg/Vector3"]
        twist = t[TWIST](linear=vec(x=float(odom.vx), y=float(odom.vy), z=0.0), angular=vec(x=0.0, y=0.0, z=float(odom.wz)))
        cov = lambda c: np.zeros(36, dtype=np.float64) if c is None else np.asarray(c, dtype=np.float64).reshape(36)  # noqa: E731
        return t[ODOMETRY](
            header=self._header(ns_of_seconds(odom.stamp_s), frame_id),
            child_frame_id=child_frame_id,
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov(pose_covariance)),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov(twist_covariance)),
        )

    def encode_odometry(self, odom: OdometryReading, frame_id: str = "odom", child_frame_id: str = "base_link") -> bytes:
        return self.serialize(self.odometry_message(odom, frame_id, child_frame_id), ODOMETRY)

    @staticmethod
    def odometry_reading(msg: Any, stamp_s: float | None = None) -> OdometryReading:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        lin, ang = msg.twist.twist.linear, msg.twist.twist.angular  # in child_frame_id: the base frame
        stamp = ns_of_stamp(msg.header.stamp) / 1e9 if stamp_s is None else stamp_s
        return OdometryReading(stamp, float(p.x), float(p.y), yaw_of_quaternion(q.x, q.y, q.z, q.w),
                               float(lin.x), float(lin.y), float(ang.z))

    def decode_odometry(self, data: bytes | memoryview, stamp_s: float | None = None) -> OdometryReading:
        return self.odometry_reading(self.deserialize(data, ODOMETRY), stamp_s)

    # -- Twist / TwistStamped ---------------------------------------------------------
    def twist_message(self, twist: Twist2D, msgtype: str = TWIST, stamp_ns: int | None = None,
                      frame_id: str = "base_link") -> Any:
        t = self.types
        vec = t["geometry_msgs/msg/Vector3"]
        body = t[TWIST](linear=vec(x=float(twist.linear_x), y=float(twist.linear_y), z=0.0),
                        angular=vec(x=0.0, y=0.0, z=float(twist.angular_z)))
        if msgtype == TWIST:
            return body
        if msgtype == TWIST_STAMPED:
            return t[TWIST_STAMPED](header=self._header(time.time_ns() if stamp_ns is None else stamp_ns, frame_id), twist=body)
        raise ValueError(f"msgtype: {msgtype!r} is not {TWIST} or {TWIST_STAMPED}")

    def encode_twist(self, twist: Twist2D, msgtype: str = TWIST, stamp_ns: int | None = None, frame_id: str = "base_link") -> bytes:
        return self.serialize(self.twist_message(twist, msgtype, stamp_ns, frame_id), msgtype)

    @staticmethod
    def twist_of(msg: Any) -> Twist2D:
        body = msg.twist if hasattr(msg, "header") else msg
        return Twist2D(float(body.linear.x), float(body.linear.y), float(body.angular.z))

    def decode_twist(self, data: bytes | memoryview, msgtype: str = TWIST) -> Twist2D:
        if msgtype not in (TWIST, TWIST_STAMPED):
            raise ValueError(f"msgtype: {msgtype!r} is not {TWIST} or {TWIST_STAMPED}")
        return self.twist_of(self.deserialize(data, msgtype))
