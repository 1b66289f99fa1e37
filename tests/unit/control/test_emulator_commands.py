"""The emulated base: reset for a new episode, and the audit of the commands it receives against its limits."""
from __future__ import annotations

import math

import pytest

from services.emulator.drive import ACCEL_SLACK_S, BaseLimits, CommandAudit, DiffDrive

pytestmark = pytest.mark.unit
LIM = BaseLimits()  # Create 3: 0.306 m/s, 1.9 rad/s, 0.9 m/s^2


def test_a_reset_base_is_at_the_origin_and_still() -> None:
    d = DiffDrive(LIM)
    for _ in range(50):
        d.step(0.3, 0.5, 0.05)
    d.reset()
    assert (d.x, d.y, d.yaw, d.v, d.w) == (0.0, 0.0, 0.0, 0.0, 0.0)


def test_commands_within_the_limits_pass_at_the_actuation_rate() -> None:
    a = CommandAudit(LIM)
    t, v = 0.0, 0.0
    while v < LIM.max_linear:  # ramp at exactly the limit, 50 Hz, receipt jitter of 1 ms
        v = min(v + LIM.wheel_accel * 0.02, LIM.max_linear)
        t += 0.02 + (0.001 if round(t / 0.02) % 2 else -0.001)
        assert not a.check(v, 1.9, t)
    assert a.over_limits == 0


def test_each_broken_rule_is_counted_once_per_command() -> None:
    a = CommandAudit(LIM)
    assert a.check(0.5, 0.0, 0.0)                 # too fast
    assert a.check(0.3, -2.5, 1.0)                # turning too fast (and a jump after a second: fine)
    assert not a.check(0.3, 0.0, 2.0)
    assert a.check(0.3 - LIM.wheel_accel * (0.02 + ACCEL_SLACK_S) - 0.01, 0.0, 2.02)  # braking harder than 0.9 m/s^2
    assert not a.check(0.0, 0.0, 2.04)            # a step to zero: the governor's immediate stop, which the base brakes from
    assert a.check(math.nan, 0.0, 2.06)           # non-finite: over every limit
    assert (a.over_limits, a.over_speed, a.over_angular, a.over_accel, a.stepped_to_zero) == (4, 2, 1, 1, 1)
