"""CDR of the TurtleBot's messages: round trips, bytes cross-checked with rosbags' own deserialiser, port conversions."""
from __future__ import annotations

import math
import struct
from typing import Callable

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from adapters.bus import Bus
from adapters.turtlebot.cdr import (LASER_SCAN, ODOMETRY, TWIST, TWIST_STAMPED, CdrError, RosCodec, quaternion_of_yaw,
                                    yaw_of_quaternion)
from splc_domain.robot_port import OdometryReading, ScanReading, Twist2D
from tests.conftest import wait_for

pytestmark = pytest.mark.integration
STORES = {"jazzy": Stores.ROS2_JAZZY, "humble": Stores.ROS2_HUMBLE}


def reference(distro: str):  # a typestore of rosbags' own, not the adapter's cached one
    return get_typestore(STORES[distro])


def scan_reading(n: int = 360) -> ScanReading:
    r = np.linspace(0.2, 11.0, n).astype(np.float32)
    r[::7] = np.inf
    return ScanReading(1_700_000_000.25, -math.pi, 2 * math.pi / n, 0.15, 12.0, 1 / 5.5, r)


@pytest.mark.parametrize("distro", ["jazzy", "humble"])
def test_laserscan_round_trip_and_rosbags_cross_check(distro: str) -> None:
    codec, ref = RosCodec(distro), reference(distro)
    scan = scan_reading()
    data = codec.encode_scan(scan, "rplidar_link", time_increment=scan.scan_time / 360)
    assert data[:4] == b"\x00\x01\x00\x00"
    msg = ref.deserialize_cdr(data, LASER_SCAN)
    assert msg.header.frame_id == "rplidar_link"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 250_000_000)
    assert msg.angle_min == pytest.approx(-math.pi) and msg.angle_increment == pytest.approx(2 * math.pi / 360, rel=1e-6)
    assert msg.angle_max == pytest.approx(math.pi - 2 * math.pi / 360, rel=1e-6)
    assert msg.range_min == pytest.approx(0.15) and msg.range_max == pytest.approx(12.0)
    assert msg.scan_time == pytest.approx(1 / 5.5) and msg.time_increment == pytest.approx(1 / 5.5 / 360)
    np.testing.assert_array_equal(msg.ranges, scan.ranges)
    assert len(msg.intensities) == 0
    # 360 float32 beams: CDR is header + fixed fields + 4 * 360, plus frame string and padding
    assert 1440 < len(data) < 1540
    back = codec.decode_scan(data)
    assert back.stamp_s == pytest.approx(scan.stamp_s) and back.ranges.dtype == np.float32
    np.testing.assert_array_equal(back.ranges, scan.ranges)
    # bytes made by rosbags directly decode identically through the adapter
    assert codec.decode_scan(bytes(ref.serialize_cdr(msg, LASER_SCAN))).ranges.tobytes() == back.ranges.tobytes()


def test_scan_invalid_readings_become_inf_and_laser_yaw_turns_the_beams() -> None:
    codec = RosCodec()
    ranges = np.array([0.0, 0.1, 1.0, np.nan, 13.0, -np.inf, 12.0], dtype=np.float32)
    data = codec.encode_scan(ScanReading(5.0, -1.0, 0.1, 0.15, 12.0, 0.2, ranges))
    back = codec.decode_scan(data, stamp_s=99.0, yaw_offset=math.pi / 2)
    assert back.stamp_s == 99.0 and back.angle_min == pytest.approx(-1.0 + math.pi / 2)
    np.testing.assert_array_equal(back.ranges, np.array([np.inf, np.inf, 1.0, np.inf, np.inf, np.inf, 12.0], dtype=np.float32))


@pytest.mark.parametrize("distro", ["jazzy", "humble"])
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, math.pi - 1e-9])
def test_odometry_round_trip_yaw_from_quaternion_twist_in_child_frame(distro: str, yaw: float) -> None:
    codec, ref = RosCodec(distro), reference(distro)
    odom = OdometryReading(12.5, 1.25, -3.5, yaw, 0.2, 0.0, -0.4)
    data = codec.encode_odometry(odom, "odom", "base_link")
    msg = ref.deserialize_cdr(data, ODOMETRY)
    assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
    q = msg.pose.pose.orientation
    assert (q.x, q.y) == (0.0, 0.0) and q.z == pytest.approx(math.sin(yaw / 2)) and q.w == pytest.approx(math.cos(yaw / 2))
    assert (msg.twist.twist.linear.x, msg.twist.twist.angular.z) == (0.2, -0.4)
    assert msg.pose.covariance.shape == (36,)
    back = codec.decode_odometry(data)
    assert back.stamp_s == pytest.approx(12.5)
    assert (back.x, back.y, back.vx, back.vy, back.wz) == (1.25, -3.5, 0.2, 0.0, -0.4)
    assert math.isclose(math.cos(back.yaw), math.cos(yaw), abs_tol=1e-12) and math.isclose(math.sin(back.yaw), math.sin(yaw), abs_tol=1e-12)


def test_odometry_from_a_foreign_message_with_a_tilted_quaternion() -> None:
    """Built with rosbags' types only: yaw of a quaternion that also has roll (ZYX yaw), twist taken in the child frame."""
    ref = reference("jazzy")
    t = ref.types
    roll, yaw = 0.3, 1.1
    # q = Rz(yaw) * Rx(roll)
    cy, sy, cr, sr = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(roll / 2), math.sin(roll / 2)
    quat = t["geometry_msgs/msg/Quaternion"](x=cy * sr, y=sy * sr, z=sy * cr, w=cy * cr)
    vec = t["geometry_msgs/msg/Vector3"]
    msg = t[ODOMETRY](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=3, nanosec=500), frame_id="odom"),
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=0.0), orientation=quat), covariance=np.zeros(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=t[TWIST](linear=vec(x=0.3, y=0.01, z=0.0),
                                                                         angular=vec(x=0.0, y=0.0, z=0.5)), covariance=np.zeros(36)))
    back = RosCodec().decode_odometry(bytes(ref.serialize_cdr(msg, ODOMETRY)))
    assert back.yaw == pytest.approx(yaw) and (back.vx, back.vy, back.wz) == (0.3, 0.01, 0.5)
    assert back.stamp_s == pytest.approx(3.0000005)
    assert yaw_of_quaternion(*quaternion_of_yaw(-1.2)) == pytest.approx(-1.2)


def test_twist_bytes_match_the_cdr_layout() -> None:
    """Independent check of rosbags' output: Twist is the header then six little-endian float64 (no padding)."""
    data = RosCodec().encode_twist(Twist2D(0.25, -0.5, 1.5), TWIST)
    assert data == b"\x00\x01\x00\x00" + struct.pack("<6d", 0.25, -0.5, 0.0, 0.0, 0.0, 1.5)
    assert RosCodec("humble").encode_twist(Twist2D(0.25, -0.5, 1.5), TWIST) == data


@pytest.mark.parametrize("distro", ["jazzy", "humble"])
def test_twist_stamped_round_trip(distro: str) -> None:
    codec, ref = RosCodec(distro), reference(distro)
    data = codec.encode_twist(Twist2D(0.3, 0.0, -0.7), TWIST_STAMPED, stamp_ns=2_000_000_123, frame_id="base_link")
    msg = ref.deserialize_cdr(data, TWIST_STAMPED)
    assert msg.header.frame_id == "base_link" and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (2, 123)
    assert (msg.twist.linear.x, msg.twist.angular.z) == (0.3, -0.7)
    assert codec.decode_twist(data, TWIST_STAMPED) == Twist2D(0.3, 0.0, -0.7)
    # a Twist is not a TwistStamped: a clear error, never a silent misread
    with pytest.raises(CdrError):
        codec.decode_twist(codec.encode_twist(Twist2D(0.3, 0.0, -0.7), TWIST), TWIST_STAMPED)


@pytest.mark.parametrize("bad", [b"", b"\x00\x01", b"\x07\x07\x00\x00" + bytes(48), b"\x00\x01\x00\x00" + bytes(10),
                                 b"\x00\x01\x00\x00" + bytes(200)])
def test_garbage_raises_cdr_error(bad: bytes) -> None:
    codec = RosCodec()
    for decode in (codec.decode_scan, codec.decode_odometry, lambda d: codec.decode_twist(d, TWIST)):
        with pytest.raises(CdrError):
            decode(bad)


def test_cdr_survives_a_real_zenoh_hop(open_bus: Callable[[], Bus]) -> None:
    tx, rx = open_bus(), open_bus()
    codec, got = RosCodec(), []
    sub = rx.session.declare_subscriber("scan", lambda s: got.append(s.payload.to_bytes()))
    pub = tx.session.declare_publisher("scan")
    wait_for(lambda: pub.matching_status.matching, 10, "match")
    data = codec.encode_scan(scan_reading())
    pub.put(data)
    wait_for(lambda: bool(got), 10, "scan")
    assert got[0] == data and reference("jazzy").deserialize_cdr(got[0], LASER_SCAN).ranges.shape == (360,)
    sub.undeclare()
    pub.undeclare()
