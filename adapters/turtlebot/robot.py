"""The TurtleBot 4 behind the robot port, over ROS 2 on Zenoh (zenoh-bridge-ros2dds or rmw_zenoh).

``TurtleBotRobot`` subscribes ``/scan`` (sensor_msgs/LaserScan) and ``/odom``
(nav_msgs/Odometry) and publishes ``/cmd_vel`` (geometry_msgs/Twist or
TwistStamped, per robot: the Jazzy images take TwistStamped) on a Zenoh
session: the SPLC bus's own (``Bus.session``) when the robot's router is part
of that network, or a session of its own opened from a
:class:`~adapters.bus.BusConfig` (:meth:`TurtleBotRobot.open`) that connects
to the robot's zenoh router / bridge endpoint.

Commands: the port sends each command once; the Create 3 keeps it until its
own ~0.5 s cmd_vel timeout, so if SPLC stops commanding the robot stops. The
speed clamp here (0.306 m/s, the Create 3's limit without ``safety_override``,
and 1.9 rad/s) is a last guard against nonsense only; the actuation service
does the real safety (stop, smoothing, timeouts). The base is differential
drive: ``linear_y`` is not sent (counted as ``lateral_dropped``).

Readings: decoded on Zenoh's callback thread; a sample that does not decode is
counted (``decode_errors/<topic>``) and dropped, never raised into Zenoh.
Stamps come from the message headers (the robot's clock) or, with
``stamp_source = "receipt"``, from this machine's clock at arrival. After
each new reading is stored, ``on_reading("scan" | "odom")`` is called (when
set; on the Zenoh thread, so it must be quick), e.g. to forward the reading
at once instead of at the next poll.
A real robot has no ground truth: ``pedestrians()`` is None.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import zenoh

from adapters.bus import Bus, BusConfig
from adapters.turtlebot.cdr import CMD_VEL_TYPES, LASER_SCAN, ODOMETRY, RosCodec
from adapters.turtlebot.link import RosPublisher, RosSubscriber
from adapters.turtlebot.ros_keys import RmwAttachment, RosMapping, RosMappingError, normalise_ros_name
from splc_domain.robot_port import OdometryReading, PedestrianReading, RobotPort, ScanReading, Twist2D
from contracts.errors import SplcError

CREATE3_MAX_LINEAR = 0.306
"""Create 3 top speed without safety_override (m/s); 0.46 with ``full``."""
TB4_MAX_ANGULAR = 1.9
"""A conservative yaw-rate ceiling (rad/s) for the TurtleBot 4."""


class TurtleBotConfigError(SplcError, ValueError):
    """An invalid TurtleBot setting; the message starts with the field's name."""


@dataclass(frozen=True)
class TurtleBotConfig:
    """How to reach one TurtleBot 4 and what it speaks."""

    mapping: RosMapping = field(default_factory=RosMapping)
    """ROS-over-Zenoh mapping: bridge or rmw_zenoh, domain, robot namespace, distro, bridge namespace."""
    cmd_vel_type: str = "Twist"
    """Message type of /cmd_vel: Twist (Humble images, create3 republisher) or TwistStamped (Jazzy)."""
    scan_topic: str = "/scan"
    """LaserScan topic (the robot namespace is prefixed)."""
    odom_topic: str = "/odom"
    """Odometry topic (the robot namespace is prefixed)."""
    cmd_vel_topic: str = "/cmd_vel"
    """Velocity command topic (the robot namespace is prefixed)."""
    max_linear: float = CREATE3_MAX_LINEAR
    """Last-resort clamp of |linear_x|, m/s (the Create 3 caps at 0.306 itself)."""
    max_angular: float = TB4_MAX_ANGULAR
    """Last-resort clamp of |angular_z|, rad/s."""
    cmd_frame_id: str = "base_link"
    """header.frame_id of TwistStamped commands."""
    stamp_source: str = "header"
    """Reading stamps: header (the robot's clock, from the message) or receipt (this machine's clock on arrival)."""
    laser_yaw: float = 0.0
    """Yaw of the laser frame in the base frame, rad, added to angle_min (0: scans taken as base-frame scans)."""
    goal: tuple[float, float, float] | None = None
    """A fixed navigation goal (x, y, tolerance) in the odom frame, or None."""

    def __post_init__(self) -> None:
        if not isinstance(self.mapping, RosMapping):
            raise TurtleBotConfigError(f"mapping: expected a RosMapping, got {type(self.mapping).__name__}")
        if self.cmd_vel_type not in CMD_VEL_TYPES:
            raise TurtleBotConfigError(f"cmd_vel_type: {self.cmd_vel_type!r} is not one of {list(CMD_VEL_TYPES)}")
        for name in ("scan_topic", "odom_topic", "cmd_vel_topic"):
            try:
                normalise_ros_name(getattr(self, name), name, False)
            except RosMappingError as exc:
                raise TurtleBotConfigError(str(exc)) from None
        for name in ("max_linear", "max_angular"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise TurtleBotConfigError(f"{name}: must be a finite number > 0, got {v!r}")
        if self.max_linear > 0.46:
            raise TurtleBotConfigError(f"max_linear: the Create 3 cannot exceed 0.46 m/s, got {self.max_linear!r}")
        if self.stamp_source not in ("header", "receipt"):
            raise TurtleBotConfigError(f"stamp_source: {self.stamp_source!r} is not one of ['header', 'receipt']")
        if not math.isfinite(self.laser_yaw):
            raise TurtleBotConfigError(f"laser_yaw: must be finite, got {self.laser_yaw!r}")
        if self.goal is not None:
            if len(self.goal) != 3 or not all(math.isfinite(float(v)) for v in self.goal) or self.goal[2] < 0:
                raise TurtleBotConfigError(f"goal: must be (x, y, tolerance >= 0), got {self.goal!r}")

    @property
    def namespace(self) -> str:
        return self.mapping.namespace

    @property
    def cmd_vel_msgtype(self) -> str:
        return CMD_VEL_TYPES[self.cmd_vel_type]


class TurtleBotRobot(RobotPort):
    """A TurtleBot 4 over Zenoh; see the module docstring."""

    def __init__(self, config: TurtleBotConfig, session: zenoh.Session) -> None:
        self.config = config
        self.session = session
        self.codec = RosCodec(config.mapping.distro)
        self._owned: Bus | None = None
        self._lock = threading.Lock()
        self._odom: OdometryReading | None = None
        self._scan: ScanReading | None = None
        self._odom_rx = self._scan_rx = 0.0
        self._cmd_pub: RosPublisher | None = None
        self._subs: list[RosSubscriber] = []
        self._topics: dict[str, RosSubscriber] = {}
        self.commands = 0
        self.clamped = 0
        self.lateral_dropped = 0
        self.nonfinite = 0
        self.ignored = 0
        self.on_reading: Callable[[str], None] | None = None
        """Called with "scan" or "odom" after each new reading (on the Zenoh callback thread)."""

    @classmethod
    def open(cls, config: TurtleBotConfig, bus_config: BusConfig) -> TurtleBotRobot:
        """With a Zenoh session of its own (closed by :meth:`stop`), e.g. a client of the robot's router."""
        bus = Bus.open(bus_config)
        robot = cls(config, bus.session)
        robot._owned = bus
        return robot

    # -- keys -----------------------------------------------------------------------
    def keys(self) -> dict[str, str]:
        c, m = self.config, self.config.mapping
        return {"scan": m.key(c.scan_topic, LASER_SCAN), "odom": m.key(c.odom_topic, ODOMETRY),
                "cmd_vel": m.key(c.cmd_vel_topic, c.cmd_vel_msgtype)}

    # -- port -----------------------------------------------------------------------
    def start(self) -> None:
        c = self.config
        self._cmd_pub = RosPublisher(self.session, c.mapping, c.cmd_vel_topic, c.cmd_vel_msgtype)
        self._topics = {"scan": RosSubscriber(self.session, c.mapping, c.scan_topic, LASER_SCAN, self._on_scan),
                        "odom": RosSubscriber(self.session, c.mapping, c.odom_topic, ODOMETRY, self._on_odom)}
        self._subs = list(self._topics.values())

    def stop(self) -> None:
        """Send one zero command, undeclare everything, close an owned session; safe to call twice."""
        pub, self._cmd_pub = self._cmd_pub, None
        if pub is not None:
            try:
                pub.put(self.codec.encode_twist(Twist2D.zero(), self.config.cmd_vel_msgtype, None, self.config.cmd_frame_id))
            except zenoh.ZError:
                pass
            pub.close()
        for s in self._subs:
            s.close()
        self._subs = []
        if self._owned is not None:
            self._owned.close()
            self._owned = None

    def odometry(self) -> OdometryReading | None:
        with self._lock:
            return self._odom

    def scan(self) -> ScanReading | None:
        with self._lock:
            return self._scan

    def pedestrians(self) -> PedestrianReading | None:
        return None  # a real robot has no ground truth

    def goal(self) -> tuple[float, float, float] | None:
        g = self.config.goal
        return None if g is None else (float(g[0]), float(g[1]), float(g[2]))

    def command(self, twist: Twist2D) -> None:
        """Clamp and publish once (counted); ignored (``ignored_commands``) before start and after stop."""
        pub = self._cmd_pub
        if pub is None:
            self.ignored += 1
            return
        c = self.config
        vx, wz = twist.linear_x, twist.angular_z
        if not (math.isfinite(vx) and math.isfinite(wz) and math.isfinite(twist.linear_y)):
            self.nonfinite += 1
            vx = wz = 0.0
        if twist.linear_y != 0.0:
            self.lateral_dropped += 1
        cvx, cwz = max(-c.max_linear, min(c.max_linear, vx)), max(-c.max_angular, min(c.max_angular, wz))
        if (cvx, cwz) != (vx, wz):
            self.clamped += 1
        now = time.time_ns()
        payload = self.codec.encode_twist(Twist2D(cvx, 0.0, cwz), c.cmd_vel_msgtype, now, c.cmd_frame_id)
        pub.put(payload, now)
        self.commands += 1

    # -- readings -------------------------------------------------------------------
    def _stamp(self, received_ns: int) -> float | None:
        return received_ns / 1e9 if self.config.stamp_source == "receipt" else None

    def _on_scan(self, payload: bytes, _att: RmwAttachment | None, received_ns: int) -> None:
        s = self.codec.decode_scan(payload, self._stamp(received_ns), self.config.laser_yaw)
        with self._lock:
            self._scan, self._scan_rx = s, time.monotonic()
        if self.on_reading is not None:
            self.on_reading("scan")

    def _on_odom(self, payload: bytes, _att: RmwAttachment | None, received_ns: int) -> None:
        o = self.codec.decode_odometry(payload, self._stamp(received_ns))
        with self._lock:
            self._odom, self._odom_rx = o, time.monotonic()
        if self.on_reading is not None:
            self.on_reading("odom")

    # -- health ---------------------------------------------------------------------
    def age_s(self, what: str) -> float:
        """Seconds since the last odom or scan arrived (inf before the first)."""
        with self._lock:
            t = self._odom_rx if what == "odom" else self._scan_rx
        return time.monotonic() - t if t else math.inf

    def wait_ready(self, timeout_s: float) -> bool:
        """Wait until both an odometry and a scan have arrived."""
        deadline = time.monotonic() + timeout_s
        while self.odometry() is None or self.scan() is None:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    def counters(self) -> dict[str, float]:
        out: dict[str, float] = {"commands": self.commands, "clamped": self.clamped, "lateral_dropped": self.lateral_dropped,
                                 "nonfinite_commands": self.nonfinite, "ignored_commands": self.ignored}
        for name, sub in self._topics.items():
            out[f"received/{name}"] = sub.counters.received
            out[f"decode_errors/{name}"] = sub.counters.errors
            out[f"lost/{name}"] = sub.counters.lost
        return {k: float(v) for k, v in out.items()}
