"""turtlebot-emulated and turtlebot: the same robot path, every service's settings valid and in agreement."""
from __future__ import annotations

import pytest

from services.actuation.service import ActuationConfig
from services.emulator.service import EmulatorConfig
from services.launcher.profile import load_profile
from services.leg_tracker.service import LegTrackerConfig
from services.policy.service import PolicyConfig
from services.robot.service import RobotConfig
from services.runtime import build_config
from splc_domain import turtlebot4 as tb4

pytestmark = pytest.mark.unit
CONFIGS = {"emulator": EmulatorConfig, "robot": RobotConfig, "leg_tracker": LegTrackerConfig, "policy": PolicyConfig,
           "actuation": ActuationConfig}
PATH = ("leg_tracker", "policy", "actuation")


def _configs(name: str) -> dict[str, object]:
    prof = load_profile(name)
    cfgs = {}
    for s in prof.services:
        cfg = build_config(CONFIGS[s.module], dict(s.config))
        cfg.validate()
        cfgs[s.module] = cfg
    return cfgs


@pytest.mark.parametrize("name, modules", [("turtlebot-emulated", ("emulator", "robot") + PATH),
                                           ("turtlebot", ("robot",) + PATH)])
def test_profile_runs_the_whole_robot_path_with_agreeing_settings(name: str, modules: tuple[str, ...]) -> None:
    assert [s.module for s in load_profile(name).services] == list(modules)
    cfgs = _configs(name)
    robot, pol, act = cfgs["robot"], cfgs["policy"], cfgs["actuation"]
    assert {c.robot for c in cfgs.values()} == {"tb4"}  # type: ignore[attr-defined]
    assert pol.perception == act.perception == "tracker" and pol.policy == "goal"  # type: ignore[attr-defined]
    assert pol.kinematics == "unicycle" and act.base == "diff_drive"  # type: ignore[attr-defined]
    assert pol.holonomic_frame == "goal_anchored"  # type: ignore[attr-defined]
    assert act.max_linear == robot.max_linear == tb4.MAX_LINEAR and act.max_angular == robot.max_angular  # type: ignore[attr-defined]
    assert act.max_linear_accel == tb4.MAX_LINEAR_ACCEL and robot.forward_on_arrival and pol.tick_on_perception  # type: ignore[attr-defined]
    assert act.robot_radius_m == tb4.FOOTPRINT_RADIUS  # type: ignore[attr-defined]  # the clearance of the real disc
    period = 1.0 / act.control_hz  # type: ignore[attr-defined]
    assert act.policy_timeout_s + period <= 0.3 and act.perception_timeout_s + period <= 0.3  # type: ignore[attr-defined]
    assert 1.0 / pol.rate_hz < act.policy_timeout_s  # type: ignore[attr-defined]
    if "emulator" in cfgs:
        emu = cfgs["emulator"]
        assert emu.max_linear == act.max_linear and emu.wheel_accel == act.max_linear_accel  # type: ignore[attr-defined]
        assert 1.0 / emu.lidar_hz < act.perception_timeout_s  # type: ignore[attr-defined]  # tracks come faster than the watchdog
        for f in ("ros_mapping", "ros_distro", "ros_namespace", "cmd_vel_type", "ros_domain_id"):
            assert getattr(emu, f) == getattr(robot, f), f
        assert list(emu.ros_listen) == list(robot.ros_connect)  # type: ignore[attr-defined]


def test_the_real_robot_profile_differs_only_in_the_robot_service() -> None:
    emulated = {s.name: s for s in load_profile("turtlebot-emulated").services}
    real = {s.name: s for s in load_profile("turtlebot").services}
    for name in PATH:
        assert emulated[name].config == real[name].config and emulated[name].restart == real[name].restart, name
    assert set(real) == set(emulated) - {"emulator"}
