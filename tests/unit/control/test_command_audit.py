"""The bench's command audit flags every kind of invalid output (so its zero counts mean something)."""
from __future__ import annotations

import math

import pytest

from contracts import VelocityCommand
from services.bench.watchdog_bench import Limits, audit_commands

pytestmark = pytest.mark.unit


def cmd(t_ms: float, v: float, w: float = 0.0, y: float = 0.0, reason: str = "ok") -> VelocityCommand:
    c = VelocityCommand(stamp_ns=int(t_ms * 1e6), linear_x=0.0, linear_y=0.0, angular_z=0.0, source=f"actuation:{reason}")
    object.__setattr__(c, "linear_x", v)  # the contract itself forbids NaN: build bad ones behind its back
    object.__setattr__(c, "linear_y", y)
    object.__setattr__(c, "angular_z", w)
    return c


def test_a_clean_ramp_and_an_immediate_safety_stop_pass() -> None:
    ramp = [cmd(20 * k, min(0.018 * k, 0.306)) for k in range(25)] + [cmd(500, 0.0, reason="policy_timeout")]
    a = audit_commands(ramp)
    assert a["commands"] == 26 and a["safety_stop_steps"] == 1 and a["safety_stop_max_step_mps"] == pytest.approx(0.306)
    assert all(a[k] == 0 for k in ("non_finite", "over_speed", "over_angular", "lateral", "reverse", "over_accel",
                                   "over_angular_accel"))


@pytest.mark.parametrize("bad, key", [
    (cmd(20, math.nan), "non_finite"), (cmd(20, 0.0, w=math.inf), "non_finite"),
    (cmd(1000, 0.31), "over_speed"), (cmd(1000, 0.0, w=2.0), "over_angular"), (cmd(1000, 0.0, y=0.1), "lateral"),
    (cmd(1000, -0.1), "reverse"), (cmd(20, 0.05), "over_accel"), (cmd(20, 0.0, w=0.1), "over_angular_accel"),
    (cmd(20, 0.0, reason="ok"), "none"),
])
def test_each_violation_is_counted(bad: VelocityCommand, key: str) -> None:
    a = audit_commands([cmd(0, 0.0), bad], Limits())
    flagged = {k for k in ("non_finite", "over_speed", "over_angular", "lateral", "reverse", "over_accel",
                           "over_angular_accel") if a[k]}
    assert flagged == (set() if key == "none" else {key})


def test_a_ramped_stop_to_zero_with_reason_ok_must_respect_the_limit() -> None:
    a = audit_commands([cmd(0, 0.306), cmd(20, 0.0, reason="ok")])
    assert a["over_accel"] == 1
