"""World settings shared by every service that must agree on the crowd world."""
from __future__ import annotations

import dataclasses
import hashlib

from services.runtime import ConfigError, ServiceConfig, opt
from splc_domain.crowd import DEFAULT_PROFILE, PROFILES, CrowdConfig, get_profile


@dataclasses.dataclass(frozen=True)
class WorldOptions(ServiceConfig):
    profile: str = opt(DEFAULT_PROFILE, choices=tuple(PROFILES))
    """Named world profile: reference (holonomic robot, static goals, as the reference code), paper (unicycle, dynamic
    goals) or turtlebot4 (a TurtleBot 4 among five people who see it; docs/robot.md)."""
    num_peds: int | None = None
    """Number of pedestrians (default: the profile's, 6)."""
    circle_radius: float | None = None
    """Radius of the crossing circle in m (default: the profile's, 4)."""
    robot_visible: bool | None = None
    """Whether pedestrians see the robot (default: the profile's, invisible)."""
    goal_mode: str | None = None
    """static or dynamic pedestrian goals (default: the profile's)."""
    kinematics: str | None = None
    """holonomic or unicycle robot (default: the profile's)."""

    def crowd_config(self) -> CrowdConfig:
        changes = {k: getattr(self, k) for k in ("num_peds", "circle_radius", "robot_visible", "goal_mode", "kinematics")
                   if getattr(self, k) is not None}
        try:
            return get_profile(self.profile, **changes)
        except ValueError as exc:
            field = next((k for k in changes if k in str(exc)), "profile")
            raise ConfigError(f"{field}: {exc}") from None

    def validate(self) -> None:
        super().validate()
        self.crowd_config()


def config_id(cfg: CrowdConfig) -> str:
    """A short hash that two processes compare to be sure they simulate the same world."""
    return hashlib.sha256(repr(cfg).encode()).hexdigest()[:16]
