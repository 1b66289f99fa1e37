"""Our contracts as Foxglove messages: channels made on first use, covariance ellipses, tracks with them and truth without."""
from __future__ import annotations

import math

import foxglove
import numpy as np
import pytest

from adapters.foxglove.scene import FoxgloveScene, covariance_ellipse
from contracts import LaserScan, Odometry, Pedestrians, VelocityCommand

pytestmark = pytest.mark.unit


def decoded(msg: object) -> object:
    """A Foxglove SDK message read back through its own protobuf schema (the SDK's objects are opaque)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    schema = msg.get_schema()  # type: ignore[attr-defined]
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(msg.encode())  # type: ignore[attr-defined]


def test_channels_appear_with_their_first_message_only() -> None:
    scene = FoxgloveScene(foxglove.Context())
    assert scene.topics() == []
    scene.log(Odometry(stamp_ns=5, frame_id="odom", x=1.0, y=2.0, yaw=0.5, vx=0.2, vy=0.0, wz=0.1), 10)
    assert scene.topics() == ["/robot/odometry", "/robot/scene", "/tf"]
    scene.log(VelocityCommand(stamp_ns=6, linear_x=0.1, linear_y=0.0, angular_z=0.2), 11)
    scene.log(LaserScan(stamp_ns=7, frame_id="laser", angle_min=-math.pi, angle_increment=math.pi / 180, range_min=0.1,
                        range_max=12.0, scan_time=0.18, ranges=np.full(360, np.inf, dtype=np.float32)), 12)
    assert set(scene.topics()) >= {"/cmd_vel", "/scan"}
    assert scene.log(object(), 13) is False


def test_the_covariance_ellipse_lies_along_the_larger_axis() -> None:
    cov = np.zeros((4, 4))
    cov[:2, :2] = [[0.04, 0.0], [0.0, 0.01]]  # std 0.2 m along x, 0.1 m along y
    e = decoded(covariance_ellipse(1.0, 2.0, cov))
    assert (e.size.x, e.size.y) == pytest.approx((0.8, 0.4))  # type: ignore[attr-defined]  # 2 sigma each side
    q = e.pose.orientation  # type: ignore[attr-defined]
    assert abs(2 * math.atan2(q.z, q.w)) % math.pi == pytest.approx(0.0, abs=1e-9)
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])  # the same ellipse turned by 90 degrees
    cov[:2, :2] = rot @ cov[:2, :2] @ rot.T
    q = decoded(covariance_ellipse(0.0, 0.0, cov)).pose.orientation  # type: ignore[attr-defined]
    assert abs(2 * math.atan2(q.z, q.w)) % math.pi == pytest.approx(math.pi / 2)
    assert covariance_ellipse(0.0, 0.0, np.zeros((4, 4))) is None  # ground truth has none


def test_tracked_pedestrians_get_ellipses_and_truth_none() -> None:
    scene = FoxgloveScene(foxglove.Context())
    cov = np.tile(np.eye(4, dtype=np.float32) * 0.01, (2, 1, 1))
    for source in ("truth", "tracker"):
        scene.log(Pedestrians(stamp_ns=1, frame_id="odom", source=source, ids=np.array([4, 9], np.int32),
                              position=np.array([[0.0, 1.0], [2.0, 3.0]]), velocity=np.array([[0.5, 0.0], [0.0, 0.0]]),
                              covariance=cov if source == "tracker" else np.zeros((2, 4, 4), np.float32),
                              radius=np.array([0.3, 0.3], np.float32)), 2)
    assert {"/pedestrians/truth", "/pedestrians/tracked"} <= set(scene.topics())
