"""The sim-live profile loads and every service's settings validate against that service's config."""
from __future__ import annotations

import pytest

from services.actuation.service import ActuationConfig
from services.launcher.profile import load_profile
from services.leg_tracker.service import LegTrackerConfig
from services.policy.service import PolicyConfig
from services.runtime import build_config
from services.sim.service import SimConfig

pytestmark = pytest.mark.unit
CONFIGS = {"sim": SimConfig, "leg_tracker": LegTrackerConfig, "policy": PolicyConfig, "actuation": ActuationConfig}


def test_sim_live_profile_is_valid_and_meets_the_watchdog_target() -> None:
    prof = load_profile("sim-live")
    assert [s.module for s in prof.services] == ["sim", "leg_tracker", "policy", "actuation"]
    cfgs = {s.module: build_config(CONFIGS[s.module], dict(s.config)) for s in prof.services}
    sim, pol, act = cfgs["sim"], cfgs["policy"], cfgs["actuation"]
    assert sim.stepping == "realtime" and sim.crowd_config().kinematics == "unicycle" and act.base == "diff_drive"
    assert pol.policy == "goal" and pol.perception == act.perception
    assert {c.robot for c in cfgs.values()} == {"sim0"}
    assert act.max_linear == 0.306 and act.max_linear_accel == 0.9
    period = 1.0 / act.control_hz
    assert act.policy_timeout_s + period <= 0.3 and act.perception_timeout_s + period <= 0.3
    assert 1.0 / pol.rate_hz < act.policy_timeout_s  # at least one output per timeout window
