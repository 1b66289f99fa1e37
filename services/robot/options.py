"""Settings shared by the services that speak ROS 2 over Zenoh (the robot bridge and the emulator).

The ROS side may share the SPLC bus's Zenoh session (``ros_connect`` and
``ros_listen`` both empty) or use a session of its own, e.g. a client of the
robot's zenoh router (rmw_zenohd or zenoh-bridge-ros2dds), so that SPLC
traffic never has to cross the robot's network.
"""
from __future__ import annotations

import dataclasses

from adapters.bus import BusConfig, BusConfigError
from adapters.turtlebot.cdr import CMD_VEL_TYPES, DISTROS
from adapters.turtlebot.ros_keys import MAPPINGS, RosMapping, RosMappingError, normalise_ros_name
from services.runtime import ConfigError, ServiceConfig, opt

_MAPPING_FIELDS = {"kind": "ros_mapping", "domain_id": "ros_domain_id", "namespace": "ros_namespace",
                   "distro": "ros_distro", "bridge_namespace": "ros_bridge_namespace"}


@dataclasses.dataclass(frozen=True)
class RosOptions(ServiceConfig):
    ros_mapping: str = opt("bridge", choices=MAPPINGS)
    """How ROS 2 topics appear on Zenoh: bridge (zenoh-bridge-ros2dds: key = topic, raw CDR) or rmw_zenoh (typed keys, attachment)."""
    ros_domain_id: int = opt(0, ge=0, le=232)
    """ROS_DOMAIN_ID (first key chunk under rmw_zenoh)."""
    ros_namespace: str = ""
    """The robot's ROS namespace, e.g. /tb4 (empty: none)."""
    ros_distro: str = opt("jazzy", choices=DISTROS)
    """ROS 2 distro of the robot: jazzy (RIHS01 type hashes) or humble (TypeHashNotSupported)."""
    ros_bridge_namespace: str = ""
    """zenoh-bridge-ros2dds namespace setting, prefixed to every key (bridge mapping only)."""
    cmd_vel_type: str = opt("Twist", choices=tuple(CMD_VEL_TYPES))
    """Message type of /cmd_vel on this robot: Twist or TwistStamped (TurtleBot 4 Jazzy)."""
    scan_topic: str = "/scan"
    """LaserScan topic (the namespace is prefixed)."""
    odom_topic: str = "/odom"
    """Odometry topic (the namespace is prefixed)."""
    cmd_vel_topic: str = "/cmd_vel"
    """Velocity command topic (the namespace is prefixed)."""
    ros_mode: str = opt("client", choices=("peer", "client", "router"))
    """Zenoh mode of the ROS-side session (when it is a session of its own)."""
    ros_connect: tuple[str, ...] = ()
    """Endpoints of the robot's zenoh router / bridge, e.g. tcp/192.168.1.20:7447 (empty with ros_listen empty: share the SPLC bus)."""
    ros_listen: tuple[str, ...] = ()
    """Endpoints the ROS-side session listens on (the emulator: where robots connect)."""
    ros_connect_timeout_s: float = opt(30.0, ge=0)
    """How long to keep trying to reach ros_connect at start before failing."""

    def ros_mapping_config(self) -> RosMapping:
        try:
            return RosMapping(self.ros_mapping, self.ros_domain_id, self.ros_namespace, self.ros_distro, self.ros_bridge_namespace)
        except RosMappingError as exc:
            inner, _, rest = str(exc).partition(":")
            raise ConfigError(f"{_MAPPING_FIELDS.get(inner, 'ros_mapping')}:{rest}") from None

    def ros_bus_config(self) -> BusConfig | None:
        """The ROS-side session's settings, or None to share the SPLC bus session."""
        if not self.ros_connect and not self.ros_listen:
            return None
        try:
            return BusConfig(mode=self.ros_mode, connect=self.ros_connect, listen=self.ros_listen, multicast=False,
                             require_peers_s=self.ros_connect_timeout_s if self.ros_connect else 0.0)
        except BusConfigError as exc:
            raise ConfigError(str(exc).replace("bus.", "ros_", 1)) from None

    def validate(self) -> None:
        super().validate()
        self.ros_mapping_config()
        for name in ("scan_topic", "odom_topic", "cmd_vel_topic"):
            try:
                normalise_ros_name(getattr(self, name), name, False)
            except RosMappingError as exc:
                raise ConfigError(str(exc)) from None
        self.ros_bus_config()
