"""Settings of the crowd world, with the SPLC reference values as defaults."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from splc_domain import turtlebot4 as tb4
from splc_domain.control.governor import GovernorConfig

from .orca import PRECISIONS, OrcaParams

GOAL_MODES = ("static", "dynamic")
KINEMATICS = ("holonomic", "unicycle")

# Action bounds of the reference and paper worlds. Holonomic (vx, vy) are clamped per axis, so the speed can
# reach sqrt(2) as in the reference; unicycle (v, omega) follows the paper. A unicycle world's own bounds are
# CrowdConfig.action_low / action_high: v up to robot_v_pref, omega up to robot_omega_max (these by default).
HOLONOMIC_MAX = 1.0
UNICYCLE_V_MAX = 1.0
UNICYCLE_OMEGA_MAX = 1.0


def _is_number(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)


def _positive(name: str, value: float) -> None:
    if not _is_number(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not _is_number(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def _finite(name: str, value: float) -> None:
    if not _is_number(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


@dataclass(frozen=True, slots=True)
class CrowdConfig:
    """One crowd-world setting (circle crossing, ORCA pedestrians, one robot).

    Defaults are the reference code's (CrowdNav ``env.config`` as used by
    SPLC): 6 pedestrians on a 4 m circle, dt 0.25 s, time limit 25 s (the 97th
    step times out), holonomic robot invisible to pedestrians, static goals.
    ``orca_radius_margin`` is what CrowdNav adds to every ORCA radius (0.01 m;
    its pedestrians use safety_space 0). ``robot_start``/``robot_goal`` of
    None mean (0, -circle_radius) / (0, circle_radius) as in CrowdNav.
    ``orca_precision`` "float32" runs ORCA in single precision like
    Python-RVO2 (the reference's pedestrians); "float64" is more accurate.

    A unicycle robot's forward speed is bounded by ``robot_v_pref`` (its top
    speed, as in CrowdNav), its turn rate by ``robot_omega_max`` and, when
    ``robot_accel_max`` is set, the change of its forward speed in one step by
    ``robot_accel_max * dt`` (a base's acceleration limit; None: none, as in
    the reference and the paper). ``robot_wheel_separation`` makes it a
    differential drive: (v, omega) are scaled down together so that neither
    wheel exceeds the top speed. ``robot_stop_clearance`` puts the robot
    path's safety governor in the world: while a pedestrian is closer than
    that (disc to disc) the robot is commanded to stop. The TurtleBot 4 world
    has all three, so that its policy learns the robot it will drive.
    ``ped_robot_berth`` is the extra room pedestrians who see the robot give
    it (added to its radius in their ORCA).
    """

    num_peds: int = 6
    circle_radius: float = 4.0
    ped_radius: float = 0.3
    robot_radius: float = 0.3
    ped_v_pref: float = 1.0
    robot_v_pref: float = 1.0
    dt: float = 0.25
    time_limit: float = 25.0
    goal_mode: str = "static"
    robot_visible: bool = False
    kinematics: str = "holonomic"
    discomfort_dist: float = 0.2
    success_reward: float = 1.0
    collision_penalty: float = -0.25
    discomfort_factor: float = 0.5
    orca_neighbor_dist: float = 10.0
    orca_max_neighbors: int = 10
    orca_time_horizon: float = 5.0
    orca_radius_margin: float = 0.01
    orca_precision: str = "float32"
    robot_start: tuple[float, float] | None = None
    robot_goal: tuple[float, float] | None = None
    robot_heading: float = math.pi / 2
    robot_omega_max: float = UNICYCLE_OMEGA_MAX
    robot_accel_max: float | None = None
    robot_wheel_separation: float | None = None
    robot_stop_clearance: float | None = None
    ped_robot_berth: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.num_peds, bool) or not isinstance(self.num_peds, int) or self.num_peds < 1:
            raise ValueError(f"num_peds must be an int >= 1, got {self.num_peds!r}")
        for name in ("circle_radius", "ped_radius", "robot_radius", "ped_v_pref",
                     "robot_v_pref", "dt", "time_limit", "orca_time_horizon", "robot_omega_max"):
            _positive(name, getattr(self, name))
        for name in ("robot_accel_max", "robot_wheel_separation"):
            if getattr(self, name) is not None:
                _positive(name, getattr(self, name))
        if self.robot_stop_clearance is not None:
            _non_negative("robot_stop_clearance", self.robot_stop_clearance)
        for name in ("discomfort_dist", "discomfort_factor", "orca_neighbor_dist", "ped_robot_berth",
                     "orca_radius_margin"):
            _non_negative(name, getattr(self, name))
        for name in ("success_reward", "collision_penalty", "robot_heading"):
            _finite(name, getattr(self, name))
        if self.time_limit - 1.0 <= 0.0:
            raise ValueError("time_limit must be > 1 (the timeout test is t >= time_limit - 1), "
                             f"got {self.time_limit!r}")
        mn = self.orca_max_neighbors
        if isinstance(mn, bool) or not isinstance(mn, int) or mn < 0:
            raise ValueError(f"orca_max_neighbors must be an int >= 0, got {mn!r}")
        if self.orca_precision not in PRECISIONS:
            raise ValueError(f"orca_precision must be one of {PRECISIONS}, got {self.orca_precision!r}")
        if self.goal_mode not in GOAL_MODES:
            raise ValueError(f"goal_mode must be one of {GOAL_MODES}, got {self.goal_mode!r}")
        if self.kinematics not in KINEMATICS:
            raise ValueError(f"kinematics must be one of {KINEMATICS}, got {self.kinematics!r}")
        if not isinstance(self.robot_visible, bool):
            raise ValueError(f"robot_visible must be a bool, got {self.robot_visible!r}")
        for name in ("robot_start", "robot_goal"):
            value = getattr(self, name)
            if value is None:
                continue
            if not isinstance(value, tuple) or len(value) != 2:
                raise ValueError(f"{name} must be a tuple (x, y), got {value!r}")
            for v in value:
                _finite(name, v)

    @property
    def robot_start_xy(self) -> tuple[float, float]:
        """Robot start position (m)."""
        if self.robot_start is None:
            return (0.0, -float(self.circle_radius))
        return (float(self.robot_start[0]), float(self.robot_start[1]))

    @property
    def robot_goal_xy(self) -> tuple[float, float]:
        """Robot goal position (m)."""
        if self.robot_goal is None:
            return (0.0, float(self.circle_radius))
        return (float(self.robot_goal[0]), float(self.robot_goal[1]))

    @property
    def action_low(self) -> tuple[float, float]:
        """Lower action bound per component: holonomic (vx, vy) m/s, unicycle (v m/s, omega rad/s)."""
        if self.kinematics == "unicycle":
            return (0.0, -float(self.robot_omega_max))
        return (-HOLONOMIC_MAX, -HOLONOMIC_MAX)

    @property
    def action_high(self) -> tuple[float, float]:
        """Upper action bound per component (see :attr:`action_low`)."""
        if self.kinematics == "unicycle":
            return (float(self.robot_v_pref), float(self.robot_omega_max))
        return (HOLONOMIC_MAX, HOLONOMIC_MAX)

    @property
    def orca_params(self) -> OrcaParams:
        """ORCA settings of the pedestrians (and of the behaviour policy)."""
        return OrcaParams(
            neighbor_dist=float(self.orca_neighbor_dist),
            max_neighbors=int(self.orca_max_neighbors),
            time_horizon=float(self.orca_time_horizon),
            time_step=float(self.dt),
            precision=self.orca_precision,
        )

    @property
    def obs_dim(self) -> int:
        """Length of the flat observation: 13 features per pedestrian."""
        return 13 * self.num_peds

    @property
    def max_episode_steps(self) -> int:
        """Steps until the timeout step inclusive (97 for the defaults)."""
        t, k = 0.0, 0
        while not t >= self.time_limit - 1.0:  # same float accumulation as the world
            t += self.dt
            k += 1
        return k + 1

    def with_overrides(self, **changes: Any) -> CrowdConfig:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)


# The rest of the robot path in the TurtleBot 4 world (docs/robot.md, "What the trial found"): its wheels (a
# differential drive cannot turn hard at top speed) and its safety governor's stop radius. Without the
# governor, the world's policy (99.6% there) met it only on the emulated robot and succeeded in 34% of the
# trial's episodes; the same policy in this world with the governor: 25.5% (200 test cases).
TURTLEBOT4_ROBOT_PATH: dict[str, Any] = {
    "robot_wheel_separation": tb4.WHEEL_SEPARATION, "robot_stop_clearance": GovernorConfig.stop_radius_m,
}

DEFAULT_PROFILE = "reference"
"""The world every command and service runs unless told another (``--world``): the reference code's."""

PROFILES: dict[str, CrowdConfig] = {
    # What the paper describes: unicycle robot, pedestrians re-goaled on arrival.
    "paper": CrowdConfig(kinematics="unicycle", goal_mode="dynamic"),
    # What the reference code actually runs: holonomic robot, antipodal fixed goals.
    "reference": CrowdConfig(kinematics="holonomic", goal_mode="static"),
    # The robot the paper's real-world run drove (docs/robot.md, "The TurtleBot 4 world"): a 0.306 m/s
    # differential drive among five people who see it and walk at 1 m/s, a step per LiDAR scan, a
    # 6 m crossing (20 s at top speed) with twice that as the time limit, goals renewed on arrival so
    # that people keep crossing the robot's path during its slow crossing.
    "turtlebot4": CrowdConfig(
        kinematics="unicycle", goal_mode="dynamic", robot_visible=True, num_peds=5, circle_radius=3.0,
        robot_radius=tb4.FOOTPRINT_RADIUS, robot_v_pref=tb4.MAX_LINEAR, robot_omega_max=tb4.MAX_ANGULAR,
        robot_accel_max=tb4.MAX_LINEAR_ACCEL, dt=1.0 / tb4.LIDAR_HZ, time_limit=41.0,
        # People keep clear of a robot on the floor instead of brushing past it (docs/robot.md, "The
        # pedestrians' berth"): without a berth, ORCA's reciprocity walks them into the governed robot.
        ped_robot_berth=0.2, **TURTLEBOT4_ROBOT_PATH),
}


def get_profile(name: str, **overrides: Any) -> CrowdConfig:
    """The named profile from :data:`PROFILES`, optionally with fields replaced."""
    if name not in PROFILES:
        raise ValueError(f"profile must be one of {sorted(PROFILES)}, got {name!r}")
    cfg = PROFILES[name]
    return cfg.with_overrides(**overrides) if overrides else cfg
