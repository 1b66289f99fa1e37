"""TurtleBotRobot against the emulated TurtleBot 4 over real Zenoh on loopback, in both mappings.

The emulator's ROS side is a router-mode session on a free loopback port (as
rmw_zenohd / zenoh-bridge-ros2dds on a robot); the robot is a client of it.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Iterator

import numpy as np
import pytest

from adapters.bus import Bus, BusConfig
from adapters.sim.lidar import LidarConfig
from adapters.turtlebot.cdr import TWIST, TWIST_STAMPED, RosCodec
from adapters.turtlebot.robot import TurtleBotConfig, TurtleBotConfigError, TurtleBotRobot
from adapters.turtlebot.ros_keys import AttachmentStamper, RosMapping
from services.emulator.drive import BaseLimits, DiffDrive
from services.emulator.emulator import EmulatorSettings, TurtleBotEmulator
from splc_domain.robot_port import OdometryReading, Twist2D
from tests.conftest import free_port, wait_for

pytestmark = pytest.mark.integration
MAX_V, ACCEL, TIMEOUT = 0.306, 0.9, 0.5


@dataclass
class Rig:
    emulator: TurtleBotEmulator
    robot: TurtleBotRobot
    ros_bus: Bus
    odoms: list[OdometryReading]


@pytest.fixture(params=["bridge", "rmw_zenoh"])
def rig(request: pytest.FixtureRequest) -> Iterator[Rig]:
    mapping = RosMapping(request.param, namespace="/tb4")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ros_bus = Bus.open(BusConfig(mode="router", listen=(endpoint,)))
    emulator = TurtleBotEmulator(ros_bus.session, EmulatorSettings(mapping=mapping, cmd_vel_type="TwistStamped"))
    emulator.start()
    robot = TurtleBotRobot.open(TurtleBotConfig(mapping=mapping, cmd_vel_type="TwistStamped", goal=(8.0, 0.0, 0.3)),
                                BusConfig(mode="client", connect=(endpoint,), require_peers_s=10))
    robot.start()
    odoms: list[OdometryReading] = []
    stop = threading.Event()

    def watch() -> None:  # every odometry the robot sees, in order
        last = None
        while not stop.is_set():
            o = robot.odometry()
            if o is not None and o is not last:
                odoms.append(o)
                last = o
            time.sleep(0.002)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    try:
        assert robot.wait_ready(10), "no odometry and scan from the emulator"
        yield Rig(emulator, robot, ros_bus, odoms)
    finally:
        stop.set()
        t.join(2)
        robot.stop()
        emulator.stop()
        ros_bus.close()


def drive_for(robot: TurtleBotRobot, twist: Twist2D, seconds: float, hz: float = 20.0) -> float:
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        robot.command(twist)
        time.sleep(1.0 / hz)
    return time.time()


def test_commands_move_the_odometry_within_limits_and_the_timeout_stops_it(rig: Rig) -> None:
    robot, emu = rig.robot, rig.emulator
    assert robot.pedestrians() is None and robot.goal() == (8.0, 0.0, 0.3)
    scan = robot.scan()
    assert scan is not None and len(scan.ranges) == 360 and scan.angle_min == pytest.approx(-math.pi)
    assert np.isfinite(scan.ranges).sum() >= 4, "the crowd's legs are in view"
    first = len(rig.odoms)
    # 1. straight at an over-limit 0.5 m/s: the clamp sends 0.306, the base ramps at <= 0.9 m/s^2
    drive_for(robot, Twist2D(0.5, 0.0, 0.0), 1.0)
    assert robot.clamped > 0
    # 2. a turn
    drive_for(robot, Twist2D(0.1, 0.0, 1.0), 0.6)
    t_last = time.time()
    # 3. silence: the base keeps the last command for 0.5 s, then brakes to zero
    wait_for(lambda: rig.odoms[-1].stamp_s > t_last + TIMEOUT + 0.5 and rig.odoms[-1].vx == 0.0, 5, "the robot to stop")
    time.sleep(0.2)
    odoms = rig.odoms[first:]
    vx = np.array([o.vx for o in odoms])
    t = np.array([o.stamp_s for o in odoms])
    assert np.all(np.diff(t) > 0) and 14 < len(odoms) / (t[-1] - t[0]) < 26, "odometry at ~20 Hz"
    assert vx.max() == pytest.approx(MAX_V, abs=1e-9), "reaches but never exceeds 0.306 m/s"
    accel = np.abs(np.diff(vx)) / np.diff(t)
    assert accel.max() <= ACCEL * 1.001 + 1e-9, f"acceleration {accel.max():.3f} m/s^2"
    moving = int(np.argmax(vx > 0))
    t_full = t[np.argmax(vx >= MAX_V - 1e-9)] - t[moving]
    assert (MAX_V - vx[moving]) / ACCEL * 0.999 <= t_full <= MAX_V / ACCEL + 0.15, "the ramp to 0.306 m/s takes ~0.34 s"
    turn = [o for o in odoms if o.wz > 0.5]
    assert turn and max(o.wz for o in odoms) <= 1.0 + 1e-9 and odoms[-1].yaw > 0.2
    # the timeout: still the last command until ~0.5 s after it, zero within the braking time after that
    after = [o for o in odoms if o.stamp_s > t_last]
    braking = next(o for o in after if o.vx < after[0].vx - 1e-6)
    assert TIMEOUT - 0.1 <= braking.stamp_s - t_last <= TIMEOUT + 0.25
    stopped = next(o for o in after if o.vx == 0.0)
    assert stopped.stamp_s - braking.stamp_s <= 0.1 / ACCEL + 0.15
    assert emu.counters.cmd_timeouts >= 1
    x_end = odoms[-1].x
    time.sleep(0.3)
    assert rig.odoms[-1].x == x_end and rig.odoms[-1].vx == 0.0
    # the odometry the robot reads is the emulator's own
    assert odoms[-1].x == pytest.approx(emu.drive.x, abs=1e-9) and x_end > 0.3
    assert robot.counters()["decode_errors/odom"] == 0 and robot.counters()["received/scan"] >= 8
    if robot.config.mapping.needs_attachment:
        assert robot.counters()["lost/odom"] == 0


def test_a_cmd_without_attachment_is_ignored_under_rmw_zenoh(rig: Rig) -> None:
    robot, emu = rig.robot, rig.emulator
    key = robot.keys()["cmd_vel"]
    before = emu.counters.cmd_received
    payload = RosCodec().encode_twist(Twist2D(0.3, 0.0, 0.0), TWIST_STAMPED)
    for i in range(10):
        rig.ros_bus.session.put(key, payload, attachment=b"bad" if i % 2 else None)
        time.sleep(0.03)
    time.sleep(0.2)
    if robot.config.mapping.needs_attachment:
        assert emu.cmd_rejected == 10 and emu.counters.cmd_received == before
        assert rig.odoms[-1].vx == 0.0 and emu.drive.x == 0.0
    else:  # the bridge carries no attachment: the same samples are commands
        assert emu.cmd_rejected == 0 and emu.counters.cmd_received == before + 10
    # with the adapter's attachment it moves
    drive_for(robot, Twist2D(0.3, 0.0, 0.0), 0.3)
    wait_for(lambda: rig.odoms[-1].vx > 0.0, 2, "motion")


def test_undecodable_samples_are_counted_never_raised(rig: Rig) -> None:
    robot, emu = rig.robot, rig.emulator
    keys = robot.keys()
    session = rig.ros_bus.session
    att = AttachmentStamper() if robot.config.mapping.needs_attachment else None
    for _ in range(3):
        session.put(keys["scan"], b"\x00\x01\x00\x00garbage", attachment=att.next() if att else None)
        session.put(keys["cmd_vel"], RosCodec().encode_twist(Twist2D(0.2, 0, 0), TWIST), attachment=att.next() if att else None)
    wait_for(lambda: robot.counters()["decode_errors/scan"] == 3, 3, "scan decode errors")
    wait_for(lambda: emu.cmd_decode_errors == 3, 3, "cmd decode errors (a Twist where a TwistStamped belongs)")
    n = robot.counters()["received/scan"]
    wait_for(lambda: robot.counters()["received/scan"] > n + 1, 3, "scans keep coming")
    assert emu.drive.x == 0.0


def test_scans_show_each_pedestrian_where_the_truth_says() -> None:
    """Frames: legs rendered at the emulated robot's pose, ground truth in the odom frame; no Zenoh needed."""
    emu = TurtleBotEmulator(None, EmulatorSettings(lidar=LidarConfig(noise_std=0.0)))  # type: ignore[arg-type]  # never started
    for _ in range(12):  # 3 s of crowd motion
        emu._step_world()
    emu.drive.x, emu.drive.y, emu.drive.yaw = 1.0, -0.5, 0.4
    now = emu._world_time = time.monotonic()
    scan, truth = emu.render(now), emu.truth(now)
    ox, oy, oyaw = emu.settings.origin_pose
    world = emu.world.ped_positions
    # truth is the world turned into the odom frame (origin: the world's robot start (0, -4) facing +y)
    assert (ox, oy, oyaw) == (0.0, -4.0, math.pi / 2)
    np.testing.assert_allclose(np.hypot(*(truth.position.T)), np.hypot(world[:, 0] - ox, world[:, 1] - oy), atol=1e-9)
    # every finite beam lies on a pedestrian, seen from the robot's pose in the odom frame
    rel = truth.position - [emu.drive.x, emu.drive.y]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    bearing = np.arctan2(rel[:, 1], rel[:, 0]) - emu.drive.yaw
    angles = scan.angle_min + np.arange(len(scan.ranges)) * scan.angle_increment
    finite = np.flatnonzero(np.isfinite(scan.ranges))
    assert len(finite) >= 6
    for i in finite:
        diff = np.abs(np.angle(np.exp(1j * (angles[i] - bearing))))
        near = (diff <= np.arcsin(np.minimum(0.45 / dist, 1.0)) + math.radians(1.5)) & (np.abs(scan.ranges[i] - dist) < 0.45)
        assert near.any(), f"beam {i} at {scan.ranges[i]:.2f} m matches no pedestrian"


def test_drive_model_limits() -> None:
    d = DiffDrive(BaseLimits())
    vs = []
    for _ in range(40):  # 2 s at 20 Hz, full speed ahead plus a hard turn
        d.step(1.0, 5.0, 0.05)
        vs.append(d.v)
        assert max(abs(d.left), abs(d.right)) <= MAX_V + 1e-12 and abs(d.w) <= 1.9 + 1e-12
    assert np.max(np.abs(np.diff([0.0, *vs]))) <= ACCEL * 0.05 + 1e-12
    d.step(float("nan"), 0.0, 0.05)  # non-finite targets brake
    assert abs(d.v) < abs(vs[-1])


@pytest.mark.parametrize("kwargs, field", [
    ({"cmd_vel_type": "Twist3D"}, "cmd_vel_type"), ({"scan_topic": "/sc an"}, "scan_topic"),
    ({"max_linear": 0.0}, "max_linear"), ({"max_linear": 1.0}, "max_linear"), ({"max_angular": float("inf")}, "max_angular"),
    ({"stamp_source": "gps"}, "stamp_source"), ({"goal": (1.0, 2.0)}, "goal"), ({"mapping": "rmw_zenoh"}, "mapping"),
])
def test_turtlebot_config_names_the_bad_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(TurtleBotConfigError, match=f"^{field}:"):
        TurtleBotConfig(**kwargs)  # type: ignore[arg-type]
