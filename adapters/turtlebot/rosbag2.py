"""Recordings to rosbag2 bags (MCAP storage, CDR) and back, with rosbags.

Export (``splc export rosbag2``): the robot path's messages as the ROS 2 types a TurtleBot 4 user's
tools know, readable by ``ros2 bag info/play``:

    /scan                 sensor_msgs/msg/LaserScan          the LiDAR scan (+inf: no return)
    /odom                 nav_msgs/msg/Odometry              pose in odom, base-frame twist
    /tf                   tf2_msgs/msg/TFMessage             odom -> base_link from each odometry
    /cmd_vel              geometry_msgs/msg/TwistStamped     the command actually sent
    /policy/action        geometry_msgs/msg/TwistStamped     the policy's action: holonomic (vx, vy) as linear x/y,
                                                             unicycle (v, omega) as linear x and angular z
    /goal                 geometry_msgs/msg/PoseStamped      the navigation goal
    /pedestrians/truth    visualization_msgs/msg/MarkerArray one cylinder per pedestrian (id = its id), in odom
    /pedestrians/tracked  visualization_msgs/msg/MarkerArray the same for tracks

Each message is written at its recorded log time. Import (``splc import rosbag2``): ``/scan``
(LaserScan) and ``/odom`` (Odometry) of any bag, e.g. one recorded on a real TurtleBot 4, become
the project's ``LaserScan`` and ``Odometry`` on ``splc/<robot>/scan`` and ``splc/<robot>/odom`` in an
MCAP recording that ``splc replay``, the leg tracker and the evaluator read. Every byte of CDR is made
and read by rosbags (:mod:`adapters.turtlebot.cdr`).
"""
from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from adapters.recording import McapFile, iter_contracts
from adapters.turtlebot.cdr import LASER_SCAN, ODOMETRY, TWIST_STAMPED, RosCodec, quaternion_of_yaw
from contracts import ContractError, LaserScan, NavGoal, Odometry, Pedestrians, PolicyAction, VelocityCommand, keys
from splc_domain.robot_port import OdometryReading, ScanReading, Twist2D

MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
BASE_FRAME = "base_link"
BAG_VERSION = 9  # rosbag2's metadata version of Jazzy


class RosbagExport:
    """Our messages as ROS 2 messages, one rosbags connection per topic (made on first use)."""

    def __init__(self, writer: Writer, codec: RosCodec) -> None:
        self.writer, self.codec, self.t = writer, codec, codec.types
        self.connections: dict[str, Any] = {}
        self.counts: Counter[str] = Counter()

    def _write(self, topic: str, msgtype: str, msg: Any, log_time_ns: int) -> None:
        conn = self.connections.get(topic)
        if conn is None:
            conn = self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=self.codec.store)
        self.writer.write(conn, log_time_ns, self.codec.serialize(msg, msgtype))
        self.counts[topic] += 1

    def _header(self, stamp_ns: int, frame: str) -> Any:
        return self.codec._header(stamp_ns, frame)

    def _exact_stamp(self, ros: Any, stamp_ns: int) -> Any:
        """The codec's readings carry float seconds; the bag keeps the nanoseconds the message had."""
        return dataclasses.replace(ros, header=self._header(stamp_ns, ros.header.frame_id))

    def log(self, msg: object, t: int) -> bool:
        if isinstance(msg, LaserScan):
            reading = ScanReading(msg.stamp_ns / 1e9, msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max,
                                  msg.scan_time, msg.ranges)
            ros = self.codec.scan_message(reading, msg.frame_id or "laser")
            self._write("/scan", LASER_SCAN, self._exact_stamp(ros, msg.stamp_ns), t)
        elif isinstance(msg, Odometry):
            reading = OdometryReading(msg.stamp_ns / 1e9, msg.x, msg.y, msg.yaw, msg.vx, msg.vy, msg.wz)
            ros = self.codec.odometry_message(reading, msg.frame_id or "odom", BASE_FRAME)
            self._write("/odom", ODOMETRY, self._exact_stamp(ros, msg.stamp_ns), t)
            self._write("/tf", TF_MESSAGE, self._tf(msg), t)
        elif isinstance(msg, VelocityCommand):
            self._write("/cmd_vel", TWIST_STAMPED, self.codec.twist_message(
                Twist2D(msg.linear_x, msg.linear_y, msg.angular_z), TWIST_STAMPED, msg.stamp_ns), t)
        elif isinstance(msg, PolicyAction):
            a = np.asarray(msg.action, dtype=np.float64)
            twist = Twist2D(a[0], a[1], 0.0) if msg.kinematics == "holonomic" else Twist2D(a[0], 0.0, a[1])
            self._write("/policy/action", TWIST_STAMPED, self.codec.twist_message(twist, TWIST_STAMPED, msg.stamp_ns), t)
        elif isinstance(msg, NavGoal):
            self._write("/goal", POSE_STAMPED, self.t[POSE_STAMPED](
                header=self._header(msg.stamp_ns, msg.frame_id or "odom"), pose=self._pose(msg.x, msg.y, 0.0)), t)
        elif isinstance(msg, Pedestrians):
            topic = "/pedestrians/tracked" if msg.source == "tracker" else "/pedestrians/truth"
            self._write(topic, MARKER_ARRAY, self._markers(msg), t)
        else:
            return False
        return True

    def _pose(self, x: float, y: float, yaw: float) -> Any:
        qx, qy, qz, qw = quaternion_of_yaw(yaw)
        return self.t["geometry_msgs/msg/Pose"](position=self.t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                                                orientation=self.t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))

    def _tf(self, m: Odometry) -> Any:
        qx, qy, qz, qw = quaternion_of_yaw(m.yaw)
        t = self.t
        transform = t["geometry_msgs/msg/Transform"](translation=t["geometry_msgs/msg/Vector3"](x=m.x, y=m.y, z=0.0),
                                                     rotation=t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))
        return t[TF_MESSAGE](transforms=[t["geometry_msgs/msg/TransformStamped"](
            header=self._header(m.stamp_ns, m.frame_id or "odom"), child_frame_id=BASE_FRAME, transform=transform)])

    def _markers(self, m: Pedestrians) -> Any:
        t = self.t
        marker = t["visualization_msgs/msg/Marker"]
        out = []
        for i in range(len(m.ids)):
            d = 2.0 * float(m.radius[i] or 0.3)
            out.append(marker(
                header=self._header(m.stamp_ns, m.frame_id or "odom"), ns=m.source, id=int(m.ids[i]), type=3,  # CYLINDER
                action=0, pose=self._pose(m.position[i, 0], m.position[i, 1], float(np.arctan2(m.velocity[i, 1], m.velocity[i, 0]))),
                scale=t["geometry_msgs/msg/Vector3"](x=d, y=d, z=1.0),
                color=t["std_msgs/msg/ColorRGBA"](r=0.84 if m.source == "tracker" else 0.12, g=0.3, b=0.5, a=0.8),
                lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=500_000_000), frame_locked=False,
                points=[], colors=[], texture_resource="", texture=t["sensor_msgs/msg/CompressedImage"](
                    header=self._header(0, ""), format="", data=np.zeros(0, dtype=np.uint8)),
                uv_coordinates=[], text=str(int(m.ids[i])), mesh_resource="",
                mesh_file=t["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, dtype=np.uint8)),
                mesh_use_embedded_materials=False))
        return t[MARKER_ARRAY](markers=out)


def export_rosbag2(inputs: Iterable[str | Path], out: str | Path, distro: str = "jazzy") -> dict[str, Any]:
    """Writes the bag directory ``out`` (which must not exist)."""
    errors: list[ContractError] = []
    skipped: Counter[str] = Counter()
    writer = Writer(Path(out), version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    try:
        bag = RosbagExport(writer, RosCodec(distro))
        for rec, msg in iter_contracts(inputs, errors=errors):
            if not bag.log(msg, rec.log_time_ns):
                skipped[type(msg).NAME] += 1
    finally:
        writer.close()
    return {"out": str(out), "messages": dict(bag.counts), "skipped": dict(skipped), "undecodable": len(errors)}


def import_rosbag2(bag: str | Path, out: str | Path, robot: str = "sim0", scan_topic: str = "/scan",
                   odom_topic: str = "/odom", distro: str = "jazzy") -> dict[str, Any]:
    """``scan_topic`` and ``odom_topic`` of the bag ``bag`` as a recording ``out`` of the robot's streams."""
    codec = RosCodec(distro)
    counts: Counter[str] = Counter()
    mcap = McapFile(Path(out))
    try:
        with Reader(Path(bag)) as reader:
            wanted = [c for c in reader.connections if (c.topic, c.msgtype) in ((scan_topic, LASER_SCAN), (odom_topic, ODOMETRY))]
            if not wanted:
                found = sorted(f"{c.topic} ({c.msgtype})" for c in reader.connections)
                raise ValueError(f"{bag}: no {scan_topic} LaserScan or {odom_topic} Odometry (it holds {', '.join(found) or 'nothing'})")
            for seq, (conn, t, data) in enumerate(reader.messages(connections=wanted)):
                msg = codec.deserialize(data, conn.msgtype)
                if conn.msgtype == LASER_SCAN:
                    s = codec.scan_reading(msg)
                    ours: Any = LaserScan(stamp_ns=_ns(msg), frame_id=str(msg.header.frame_id), angle_min=s.angle_min,
                                          angle_increment=s.angle_increment, range_min=s.range_min, range_max=s.range_max,
                                          scan_time=s.scan_time, ranges=np.asarray(s.ranges, dtype=np.float32))
                else:
                    o = codec.odometry_reading(msg)
                    ours = Odometry(stamp_ns=_ns(msg), frame_id=str(msg.header.frame_id) or "odom", x=o.x, y=o.y,
                                    yaw=o.yaw, vx=o.vx, vy=o.vy, wz=o.wz)
                key = keys.stream(robot, type(ours).STREAM)
                payload = ours.encode()
                mcap.write(mcap.channel(key, "rosbag2-import", payload), t, t, seq, payload)
                counts[key] += 1
    finally:
        mcap.close()
    return {"out": str(out), "messages": dict(counts)}


def _ns(msg: Any) -> int:
    """The header's stamp exactly, in ns (not through the float seconds of the readings)."""
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)
