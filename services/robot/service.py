"""The robot bridge service (``python -m services.robot``): a TurtleBot 4 onto the SPLC bus.

It builds a :class:`~adapters.turtlebot.robot.TurtleBotRobot` from its config
and runs :class:`adapters.bus.robot_bridge.RobotBridge` over it, so the SPLC side
sees exactly the streams of the realtime simulator: ``splc/<robot>/odom``,
``splc/<robot>/scan`` out, ``splc/<robot>/cmd_vel`` in (and ``goal`` when one
is configured). Switching between the emulator and a real robot changes only
where the ROS-side session connects (a profile setting).
"""
from __future__ import annotations

import dataclasses
import math

from adapters.bus import BusError
from adapters.turtlebot.robot import TurtleBotConfig, TurtleBotConfigError, TurtleBotRobot
from services.robot.options import RosOptions
from adapters.bus.robot_bridge import BridgeRates, RobotBridge
from services.runtime import ConfigError, Service, opt
from services.runtime.service import EXIT_BUS


@dataclasses.dataclass(frozen=True)
class RobotConfig(RosOptions):
    max_linear: float = opt(0.306, gt=0, le=0.46)
    """Last-resort clamp of |linear_x| in m/s (Create 3: 0.306; the actuation service does the real safety)."""
    max_angular: float = opt(1.9, gt=0)
    """Last-resort clamp of |angular_z| in rad/s."""
    stamp_source: str = opt("header", choices=("header", "receipt"))
    """Stamps of odom and scan: header (the robot's clock) or receipt (this machine's clock on arrival)."""
    laser_yaw: float = 0.0
    """Yaw of the laser frame in the base frame (rad), added to the scan's angle_min."""
    goal_x: float | None = None
    """Optional fixed navigation goal x in the odom frame (m); published on splc/<robot>/goal with goal_y."""
    goal_y: float | None = None
    """Optional fixed navigation goal y in the odom frame (m)."""
    goal_tolerance: float = opt(0.3, ge=0)
    """Goal tolerance (m)."""
    forward_on_arrival: bool = True
    """Publish each new odom and scan on the SPLC bus as soon as it arrives (false: only at odom_hz / scan_hz polls)."""
    odom_hz: float = opt(20.0, gt=0, le=100)
    """Rate at which the newest odometry is polled and published on the SPLC bus (besides forward_on_arrival)."""
    scan_hz: float = opt(5.5, gt=0, le=40)
    """Rate at which the newest scan is polled and published on the SPLC bus (the RPLIDAR A1 turns at 5.5 Hz)."""
    odom_frame: str = "odom"
    """frame_id of the SPLC Odometry stream."""
    laser_frame: str = "laser"
    """frame_id of the SPLC LaserScan stream."""

    def turtlebot_config(self) -> TurtleBotConfig:
        goal = None
        if (self.goal_x is None) != (self.goal_y is None):
            raise ConfigError("goal_x: goal_x and goal_y go together")
        if self.goal_x is not None and self.goal_y is not None:
            goal = (self.goal_x, self.goal_y, self.goal_tolerance)
        if not math.isfinite(self.laser_yaw):
            raise ConfigError(f"laser_yaw: must be finite, got {self.laser_yaw!r}")
        try:
            return TurtleBotConfig(mapping=self.ros_mapping_config(), cmd_vel_type=self.cmd_vel_type, scan_topic=self.scan_topic,
                                   odom_topic=self.odom_topic, cmd_vel_topic=self.cmd_vel_topic, max_linear=self.max_linear,
                                   max_angular=self.max_angular, stamp_source=self.stamp_source, laser_yaw=self.laser_yaw,
                                   goal=goal)
        except TurtleBotConfigError as exc:
            raise ConfigError(str(exc)) from None

    def validate(self) -> None:
        super().validate()
        self.turtlebot_config()


class RobotService(Service[RobotConfig]):
    """TurtleBot 4 over ROS 2 on Zenoh, bridged onto the SPLC robot streams."""

    kind = "robot"
    Config = RobotConfig

    def setup(self) -> None:
        cfg = self.config
        tb = cfg.turtlebot_config()
        ros_bus = cfg.ros_bus_config()
        if ros_bus is None:
            self.robot = TurtleBotRobot(tb, self.bus.session)
            where = "the SPLC bus session"
        else:
            try:
                self.robot = TurtleBotRobot.open(tb, ros_bus)
            except BusError as exc:
                self.log.error("cannot reach the robot's zenoh endpoint: %s", exc)
                raise SystemExit(EXIT_BUS) from None
            where = f"{cfg.ros_mode} session {list(cfg.ros_connect) or list(cfg.ros_listen)}"
        self.robot.start()
        self.bridge = RobotBridge(self.bus, self.robot, cfg.robot, BridgeRates(odom_hz=cfg.odom_hz, scan_hz=cfg.scan_hz),
                                  odom_frame=cfg.odom_frame, laser_frame=cfg.laser_frame)
        if cfg.forward_on_arrival:
            self.robot.on_reading = self.bridge.notify  # polling a 5.5 Hz scan at 5.5 Hz would delay it by up to 182 ms
        self.message = f"{cfg.ros_mapping} mapping on {where}; cmd_vel {self.robot.keys()['cmd_vel']}"
        self.log.info("%s", self.message)

    def run(self) -> None:
        self.bridge.run(self.stopping)

    def teardown(self) -> None:
        if hasattr(self, "robot"):
            self.robot.stop()  # a zero command, then the ROS-side session closes

    def detail(self) -> dict[str, float]:
        if not hasattr(self, "bridge"):
            return {}
        bridge = {f"bridge_{k}" if k == "commands" else k: v for k, v in self.bridge.counters().items()}
        return {**self.robot.counters(), **bridge,
                "odom_age_s": min(self.robot.age_s("odom"), 1e9), "scan_age_s": min(self.robot.age_s("scan"), 1e9)}
