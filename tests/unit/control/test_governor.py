"""Every rule of the safety governor, and a seeded fuzz: no output is ever non-finite or over a limit."""
from __future__ import annotations

import math

import numpy as np
import pytest

from splc_domain.control import (
    NON_FINITE,
    NOT_CHECKED,
    ODOMETRY_TIMEOUT,
    OK,
    PERCEPTION_TIMEOUT,
    POLICY_TIMEOUT,
    STOP_COMMAND,
    STOP_RADIUS,
    STOP_REASONS,
    ZERO,
    GovernorConfig,
    SafetyGovernor,
    Twist,
    action_to_twist,
    braking,
    nearest_clearance,
)

pytestmark = pytest.mark.unit
DT = 0.02  # 50 Hz
FAST = Twist(0.306, 0.0, 0.0)


class Clock:
    """Drives a governor with fresh inputs unless told otherwise."""

    def __init__(self, gov: SafetyGovernor) -> None:
        self.gov, self.t = gov, 100.0

    def step(self, proposed: Twist | None, *, policy_age: float | None = 0.0, perception_age: float | None = 0.0,
             clearance: float = math.inf, latched: bool = False, odom_age: float | None | object = NOT_CHECKED,
             dt: float = DT) -> tuple[Twist, str]:
        self.t += dt
        odom = odom_age if odom_age is NOT_CHECKED or odom_age is None else self.t - odom_age  # type: ignore[operator]
        return self.gov.step(self.t, proposed, None if policy_age is None else self.t - policy_age,
                             None if perception_age is None else self.t - perception_age, clearance, latched, odom)


def at_speed(cfg: GovernorConfig | None = None, target: Twist = FAST, steps: int = 40) -> Clock:
    c = Clock(SafetyGovernor(cfg))
    for _ in range(steps):
        out, reason = c.step(target)
        assert reason == OK
    return c


# -- limits ---------------------------------------------------------------------------
def test_accelerates_within_the_limit_and_reaches_top_speed() -> None:
    c = Clock(SafetyGovernor())
    v, t = [], 0.0
    for _ in range(30):
        out, reason = c.step(Twist(5.0, 0.0, 0.0))
        assert reason == OK
        v.append(out.linear_x)
    dv = np.diff([0.0, *v])
    assert dv.max() <= 0.9 * DT + 1e-12  # 0.018 m/s per 20 ms step
    assert v[-1] == 0.306 and v[15] < 0.306  # 0.34 s to full speed (the first step only starts the clock)


def test_speed_and_yaw_rate_are_clamped_and_counted() -> None:
    c = at_speed(target=Twist(3.0, 0.0, 9.0), steps=100)
    out, _ = c.step(Twist(3.0, 0.0, 9.0))
    assert out.linear_x == 0.306 and out.angular_z == 1.9
    out, _ = c.step(Twist(3.0, 0.0, -9.0))
    assert out.angular_z == pytest.approx(1.9 - 3.2 * DT)  # the angular acceleration limit, too
    assert c.gov.counts["clamp/linear"] >= 100 and c.gov.counts["clamp/angular"] >= 100
    assert c.gov.counts["clamp/angular_accel"] >= 1 and c.gov.counts["clamp/linear_accel"] >= 1


def test_differential_drive_has_no_lateral_speed_and_does_not_reverse_by_default() -> None:
    c = at_speed(target=Twist(0.1, 0.5, 0.0))
    out, _ = c.step(Twist(0.1, 0.5, 0.0))
    assert out.linear_y == 0.0 and c.gov.counts["clamp/lateral"] > 0
    c = at_speed(target=Twist(-0.2, 0.0, 0.0))
    assert c.step(Twist(-0.2, 0.0, 0.0))[0].linear_x == 0.0
    c = at_speed(GovernorConfig(max_reverse=0.1), target=Twist(-0.2, 0.0, 0.0))
    assert c.step(Twist(-0.2, 0.0, 0.0))[0].linear_x == pytest.approx(-0.1)


def test_holonomic_base_clamps_the_speed_norm_and_limits_the_vector_change() -> None:
    cfg = GovernorConfig(holonomic=True)
    c = at_speed(cfg, target=Twist(1.0, 1.0, 0.0))
    out, _ = c.step(Twist(1.0, 1.0, 0.0))
    assert math.hypot(out.linear_x, out.linear_y) == pytest.approx(0.306) and out.linear_x == pytest.approx(out.linear_y)
    prev = out
    out, _ = c.step(Twist(-1.0, -1.0, 0.0))  # full reversal: the vector change is limited
    assert math.hypot(out.linear_x - prev.linear_x, out.linear_y - prev.linear_y) <= 0.9 * DT + 1e-12


def test_policy_deceleration_is_ramped() -> None:
    c = at_speed()
    out, reason = c.step(ZERO)
    assert reason == OK and out.linear_x == pytest.approx(0.306 - 0.9 * DT)


def test_a_stalled_loop_earns_no_bigger_jump() -> None:
    c = Clock(SafetyGovernor())
    c.step(FAST)
    out, _ = c.step(FAST, dt=1.0)  # 1 s since the last step, but the inputs are fresh
    assert out.linear_x == pytest.approx(0.9 * 0.05)  # max_step_s caps the credited time
    out2, _ = c.step(FAST, dt=-5.0)  # time going backwards credits nothing
    assert out2.linear_x == out.linear_x


# -- watchdog -------------------------------------------------------------------------
def test_policy_watchdog_stops_at_once_when_the_output_is_too_old() -> None:
    c = at_speed()
    assert c.step(FAST, policy_age=0.19)[1] == OK
    out, reason = c.step(FAST, policy_age=0.21)
    assert out == ZERO and reason == POLICY_TIMEOUT  # zero in the same cycle, not ramped
    assert c.gov.last_stop is not None and c.gov.last_stop.reason == POLICY_TIMEOUT
    assert c.gov.last_stop.base_stop_time_s == pytest.approx(0.306 / 0.9)  # what the Create 3 then needs
    assert c.gov.last_stop.base_stop_distance_m == pytest.approx(0.306 ** 2 / 1.8)
    assert c.gov.counts["zero/policy_timeout"] == 1 and c.gov.counts["stops/policy_timeout"] == 1


def test_no_policy_output_ever_means_stopped() -> None:
    c = Clock(SafetyGovernor())
    assert c.step(FAST, policy_age=None) == (ZERO, POLICY_TIMEOUT)
    assert c.step(None) == (ZERO, POLICY_TIMEOUT)


def test_stale_or_missing_perception_stops() -> None:
    c = at_speed()
    assert c.step(FAST, perception_age=0.24)[1] == OK
    assert c.step(FAST, perception_age=0.26) == (ZERO, PERCEPTION_TIMEOUT)
    assert c.step(FAST, perception_age=None) == (ZERO, PERCEPTION_TIMEOUT)


def test_stale_odometry_stops_when_checked() -> None:
    c = at_speed()
    assert c.step(FAST, odom_age=0.1)[1] == OK
    assert c.step(FAST, odom_age=0.3) == (ZERO, ODOMETRY_TIMEOUT)
    assert c.step(FAST, odom_age=None) == (ZERO, ODOMETRY_TIMEOUT)
    assert c.step(FAST)[1] == OK  # not passed: not checked


def test_non_finite_times_are_stale() -> None:
    g = SafetyGovernor()
    assert g.step(math.nan, FAST, 1.0, 1.0, math.inf, False) == (ZERO, POLICY_TIMEOUT)
    assert g.step(1.0, FAST, math.nan, 1.0, math.inf, False) == (ZERO, POLICY_TIMEOUT)
    assert g.step(1.0, FAST, 1.0, math.inf, math.inf, False) == (ZERO, PERCEPTION_TIMEOUT)
    assert g.step(1.0, FAST, 1.0, -math.inf, math.inf, False) == (ZERO, PERCEPTION_TIMEOUT)


# -- NaN / Inf --------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [Twist(math.nan, 0, 0), Twist(0, math.inf, 0), Twist(0, 0, -math.inf),
                                 Twist(math.inf, math.nan, 0.1)])
def test_non_finite_proposals_are_rejected_and_counted(bad: Twist) -> None:
    c = at_speed()
    assert c.step(bad) == (ZERO, NON_FINITE)
    assert c.gov.counts["rejected_non_finite"] == 1
    assert c.step(bad, policy_age=1.0) == (ZERO, POLICY_TIMEOUT)  # another rule decides, still counted
    assert c.gov.counts["rejected_non_finite"] == 2


def test_nan_from_the_action_conversion_is_rejected() -> None:
    c = at_speed()
    assert c.step(action_to_twist((math.nan, 0.0), "holonomic", 0.0)) == (ZERO, NON_FINITE)


# -- stop radius and stop command ------------------------------------------------------------
def test_stop_radius() -> None:
    c = at_speed()
    assert c.step(FAST, clearance=0.16)[1] == OK
    assert c.step(FAST, clearance=0.15)[1] == OK
    assert c.step(FAST, clearance=0.149) == (ZERO, STOP_RADIUS)
    assert c.step(FAST, clearance=-0.2) == (ZERO, STOP_RADIUS)
    assert c.step(FAST, clearance=math.nan) == (ZERO, STOP_RADIUS)  # unknown counts as inside
    out, reason = c.step(FAST, clearance=math.inf)  # nobody around: resume, ramping from zero
    assert reason == OK and out.linear_x == pytest.approx(0.9 * DT)


def test_stop_radius_is_configurable() -> None:
    c = at_speed(GovernorConfig(stop_radius_m=1.0))
    assert c.step(FAST, clearance=0.9) == (ZERO, STOP_RADIUS)


def test_stop_command_always_wins() -> None:
    c = at_speed()
    assert c.step(FAST, latched=True) == (ZERO, STOP_COMMAND)
    for kw in ({"policy_age": 5.0}, {"perception_age": None}, {"clearance": -1.0}, {}):
        assert c.step(Twist(math.nan, 0, 0) if not kw else FAST, latched=True, **kw) == (ZERO, STOP_COMMAND)  # type: ignore[arg-type]
    assert c.step(FAST)[1] == OK  # released


def test_priority_order_of_the_rules() -> None:
    g = SafetyGovernor()
    nan = Twist(math.nan, 0, 0)
    assert g.stop_reason(10.0, nan, 0.0, 0.0, -1.0, True, 0.0) == STOP_COMMAND
    assert g.stop_reason(10.0, nan, 0.0, 0.0, -1.0, False, 0.0) == POLICY_TIMEOUT
    assert g.stop_reason(10.0, nan, 10.0, 0.0, -1.0, False, 0.0) == PERCEPTION_TIMEOUT
    assert g.stop_reason(10.0, nan, 10.0, 10.0, -1.0, False, 0.0) == ODOMETRY_TIMEOUT
    assert g.stop_reason(10.0, nan, 10.0, 10.0, -1.0, False, 10.0) == NON_FINITE
    assert g.stop_reason(10.0, FAST, 10.0, 10.0, -1.0, False, 10.0) == STOP_RADIUS
    assert g.stop_reason(10.0, FAST, 10.0, 10.0, 1.0, False, 10.0) is None


def test_config_is_validated() -> None:
    for bad in ({"max_linear": 0.0}, {"max_linear": math.nan}, {"policy_timeout_s": -1.0}, {"stop_radius_m": -0.1},
                {"max_angular_accel": math.inf}, {"max_reverse": math.nan}):
        with pytest.raises(ValueError):
            GovernorConfig(**bad)  # type: ignore[arg-type]


def test_clearance_and_braking_helpers() -> None:
    assert nearest_clearance((0, 0), 0.3, np.zeros((0, 2)), np.zeros(0)) == math.inf
    assert nearest_clearance((0, 0), 0.3, np.array([[1.0, 0.0], [0.0, 2.0]]), np.array([0.3, 0.3])) == pytest.approx(0.4)
    assert nearest_clearance((0, 0), 0.3, np.array([[0.5, 0.0]]), 0.3) == pytest.approx(-0.1)
    assert math.isnan(nearest_clearance((0, 0), 0.3, np.array([[math.nan, 0.0]]), 0.3))
    t, d = braking(Twist(0.306, 0.0, 1.6), GovernorConfig())
    assert t == pytest.approx(0.5) and d == pytest.approx(0.306 ** 2 / 1.8)


# -- fuzz -----------------------------------------------------------------------------
ADVERSARIAL = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 1e6, -1e6)


def _value(rng: np.random.Generator) -> float:
    r = rng.random()
    if r < 0.15:
        return float(rng.choice(ADVERSARIAL))
    if r < 0.3:
        return float(rng.uniform(-1e3, 1e3))
    return float(rng.uniform(-2, 2))


@pytest.mark.parametrize("holonomic", [False, True])
def test_fuzz_outputs_are_always_finite_and_within_every_limit(holonomic: bool) -> None:
    cfg = GovernorConfig(holonomic=holonomic)
    gov = SafetyGovernor(cfg)
    rng = np.random.default_rng(20240611 + holonomic)
    now, prev, prev_now = 0.0, ZERO, None
    reasons: set[str] = set()
    for i in range(10_000):
        now += float(rng.choice([0.0, 0.001, 0.02, 0.02, 0.02, 0.05, 0.3, 2.0]))
        proposed = None if rng.random() < 0.02 else Twist(_value(rng), _value(rng), _value(rng))
        if rng.random() < 0.3:  # sometimes run through the action conversion, adversarial actions included
            proposed = action_to_twist((_value(rng), _value(rng)), str(rng.choice(["holonomic", "unicycle"])),
                                       _value(rng), base="holonomic" if holonomic else "diff_drive")
        ages = rng.choice([0.0, 0.1, 0.19, 0.21, 0.3, 5.0, math.nan, -1.0], size=3)
        last_policy = None if rng.random() < 0.01 else now - float(ages[0])
        last_perc = None if rng.random() < 0.01 else now - float(ages[1])
        last_odom = NOT_CHECKED if rng.random() < 0.5 else now - float(ages[2])
        clearance = float(rng.choice([math.inf, math.nan, -1.0, 0.1, 0.2, 3.0]))
        out, reason = gov.step(now, proposed, last_policy, last_perc, clearance, bool(rng.random() < 0.05), last_odom)
        reasons.add(reason)
        assert math.isfinite(out.linear_x) and math.isfinite(out.linear_y) and math.isfinite(out.angular_z), i
        assert abs(out.angular_z) <= cfg.max_angular
        if holonomic:
            assert math.hypot(out.linear_x, out.linear_y) <= cfg.max_linear * (1 + 1e-12)
        else:
            assert out.linear_y == 0.0 and -cfg.max_reverse <= out.linear_x <= cfg.max_linear
        if reason in STOP_REASONS:
            assert out == ZERO
        else:  # ordinary changes respect the acceleration limits
            dt = 0.0 if prev_now is None else min(now - prev_now, cfg.max_step_s)
            dv = math.hypot(out.linear_x - prev.linear_x, out.linear_y - prev.linear_y)
            assert dv <= cfg.max_linear_accel * dt + 1e-12, i
            assert abs(out.angular_z - prev.angular_z) <= cfg.max_angular_accel * dt + 1e-12, i
        prev, prev_now = out, now
    assert reasons == {OK, *STOP_REASONS}, reasons  # the fuzz reached every rule
    assert gov.counts.get("internal_violation", 0) == 0 and gov.counts["rejected_non_finite"] > 0
