"""The safety governor between a navigation policy and the robot's base.

Every control cycle :meth:`SafetyGovernor.step` takes the twist the policy
proposes and returns the one to send, with the reason. Rules, in priority
order (the first that applies decides; every one of them gives *zero*):

1. ``stop_command``: a stop from the bus is latched (by the caller) until a
   release. It always wins.
2. ``policy_timeout``: no policy output, or the newest is older than
   ``policy_timeout_s`` (the watchdog; Nav2's velocity smoother uses
   ``velocity_timeout``).
3. ``perception_timeout``: the pedestrian stream is older than
   ``perception_timeout_s`` (Nav2's collision monitor: any source older than
   ``source_timeout`` gives STOP, "invalid source"). No motion on stale tracks.
4. ``odometry_timeout``: odometry older than ``odometry_timeout_s`` (checked
   when the caller passes ``last_odom_s``): the heading controller and the
   stop radius would use a stale pose.
5. ``non_finite``: NaN or Inf in the proposed twist (Nav2: "Velocity message
   contains NaNs or Infs!"). Counted in ``counts["rejected_non_finite"]``
   whichever rule decides.
6. ``stop_radius``: the nearest pedestrian's clearance (gap between the
   robot's and the pedestrian's discs) is below ``stop_radius_m``; a NaN
   clearance counts as inside (fail-safe), +inf means nobody is around.

Any timestamp that is missing or not finite counts as stale (fail-safe).

Otherwise the proposal is **clamped** (differential drive: ``linear_x`` in
[-max_reverse, max_linear], ``linear_y`` forced to 0; holonomic: the planar
speed norm at most ``max_linear``; ``|angular_z| <= max_angular``) and
**acceleration-limited** against the previous output: ``|dv| <=
max_linear_accel * dt`` (the vector change on a holonomic base) and ``|dw| <=
max_angular_accel * dt``, with ``dt`` the time since the previous step capped
at ``max_step_s`` (a stalled loop earns no bigger jump).

**Safety stops are immediate, not ramped.** Nav2's collision monitor stops at
once; the velocity smoother's ramped deceleration is for *ordinary* slowing
down (here: the policy commanding a lower speed, which the acceleration limit
ramps). A ramp to zero from 0.306 m/s at 0.9 m/s^2 takes 0.34 s, longer than
the 300 ms the watchdog must meet, and a stopped policy or stale perception
means nothing justifies the motion any more. The Create 3 itself limits wheel
acceleration at 0.9 m/s^2 (``wheel_accel_limit``), so a commanded zero is
executed as a deceleration within that limit: the *command* reaches zero at
once, the *base* needs ``|v| / max_linear_accel`` seconds and ``v^2 / (2 a)``
metres, reported in :attr:`SafetyGovernor.last_stop`. After a stop the output
ramps up again from zero.

The output is finite and within the limits for any input whatsoever
(checked once more at the end; a violation there would be a bug and gives zero).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

from splc_domain.robot_port import Twist2D
from splc_domain import turtlebot4 as tb4

Twist = Twist2D

OK: Final = "ok"
STOP_COMMAND: Final = "stop_command"
POLICY_TIMEOUT: Final = "policy_timeout"
PERCEPTION_TIMEOUT: Final = "perception_timeout"
ODOMETRY_TIMEOUT: Final = "odometry_timeout"
NON_FINITE: Final = "non_finite"
STOP_RADIUS: Final = "stop_radius"
STOP_REASONS: Final = (STOP_COMMAND, POLICY_TIMEOUT, PERCEPTION_TIMEOUT, ODOMETRY_TIMEOUT, NON_FINITE, STOP_RADIUS)
REASONS: Final = (OK, *STOP_REASONS)
ZERO: Final = Twist2D(0.0, 0.0, 0.0)


class _NotChecked:
    def __repr__(self) -> str:
        return "NOT_CHECKED"


NOT_CHECKED: Final = _NotChecked()
"""Default of ``last_odom_s``: the caller does not track odometry freshness."""


@dataclass(frozen=True)
class GovernorConfig:
    """Limits and timeouts; defaults are the TurtleBot 4 / Create 3 numbers (shared reliability notes §4)."""

    max_linear: float = tb4.MAX_LINEAR
    """Top forward speed, m/s (Create 3 without safety_override)."""
    max_reverse: float = 0.0
    """Top reverse speed on a differential-drive base, m/s (0: never back up; the Create 3 backup limit)."""
    max_angular: float = tb4.MAX_ANGULAR
    """Top yaw rate, rad/s."""
    max_linear_accel: float = tb4.MAX_LINEAR_ACCEL
    """Linear acceleration limit, m/s^2 (Create 3 wheel_accel_limit 900 mm/s^2)."""
    max_angular_accel: float = 3.2
    """Yaw acceleration limit, rad/s^2 (Nav2 velocity smoother default)."""
    policy_timeout_s: float = 0.2
    """Policy output older than this stops the robot (two missed outputs at 10 Hz)."""
    perception_timeout_s: float = 0.25
    """Pedestrian estimates older than this stop the robot (a 5.5 Hz tracker plus margin)."""
    odometry_timeout_s: float = 0.25
    """Odometry older than this stops the robot (20 Hz odometry plus margin)."""
    stop_radius_m: float = 0.15
    """Stop while any pedestrian's clearance is below this, m (0: stop only on contact)."""
    holonomic: bool = False
    """A holonomic base (linear_y allowed, planar speed norm clamped) instead of a differential drive."""
    max_step_s: float = 0.05
    """Longest time step the acceleration limit credits to one cycle, s."""

    def __post_init__(self) -> None:
        for name in ("max_linear", "max_angular", "max_linear_accel", "max_angular_accel", "policy_timeout_s",
                     "perception_timeout_s", "odometry_timeout_s", "max_step_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("max_reverse", "stop_radius_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")


@dataclass(frozen=True)
class StopEvent:
    """A transition from motion to a safety stop, and what the base needs to execute it."""

    reason: str
    time_s: float
    from_linear: float
    from_angular: float
    base_stop_time_s: float
    """max(|v| / max_linear_accel, |w| / max_angular_accel): the base's deceleration time."""
    base_stop_distance_m: float
    """v^2 / (2 max_linear_accel): how far the base rolls while decelerating."""


def braking(twist: Twist2D, cfg: GovernorConfig) -> tuple[float, float]:
    """(time s, distance m) a base decelerating at the configured limits needs to stop from ``twist``."""
    v = math.hypot(twist.linear_x, twist.linear_y)
    w = abs(twist.angular_z)
    return max(v / cfg.max_linear_accel, w / cfg.max_angular_accel), v * v / (2.0 * cfg.max_linear_accel)


def _finite(t: Twist2D) -> bool:
    try:
        return math.isfinite(t.linear_x) and math.isfinite(t.linear_y) and math.isfinite(t.angular_z)
    except TypeError:
        return False


def _fresh(now_s: float, stamp_s: object, timeout_s: float) -> bool:
    if stamp_s is None or isinstance(stamp_s, bool) or not isinstance(stamp_s, (int, float)):
        return False
    age = now_s - float(stamp_s)
    return math.isfinite(age) and age <= timeout_s


def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


class SafetyGovernor:
    """Stateful: it remembers the previous output (for the acceleration limit) and counts every decision."""

    def __init__(self, config: GovernorConfig | None = None) -> None:
        self.cfg = config or GovernorConfig()
        self.counts: dict[str, int] = {"commands": 0, "rejected_non_finite": 0}
        self.last_output: Twist2D = ZERO
        self.last_stop: StopEvent | None = None
        self._last_now: float | None = None

    def _count(self, key: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1

    def _dt(self, now_s: float) -> float:
        if not math.isfinite(now_s):
            return 0.0
        prev, self._last_now = self._last_now, now_s if self._last_now is None else max(self._last_now, now_s)
        if prev is None:
            return 0.0
        return min(max(now_s - prev, 0.0), self.cfg.max_step_s)

    def stop_reason(self, now_s: float, proposed: Twist2D | None, last_policy_s: float | None,
                    last_perception_s: float | None, nearest_clearance_m: float, stop_latched: bool,
                    last_odom_s: float | None | _NotChecked = NOT_CHECKED) -> str | None:
        """The stop rule that applies now, or None (pure: counts nothing)."""
        cfg = self.cfg
        if stop_latched:
            return STOP_COMMAND
        now_ok = isinstance(now_s, (int, float)) and math.isfinite(now_s)
        if proposed is None or not now_ok or not _fresh(now_s, last_policy_s, cfg.policy_timeout_s):
            return POLICY_TIMEOUT
        if not _fresh(now_s, last_perception_s, cfg.perception_timeout_s):
            return PERCEPTION_TIMEOUT
        if last_odom_s is not NOT_CHECKED and not _fresh(now_s, last_odom_s, cfg.odometry_timeout_s):
            return ODOMETRY_TIMEOUT
        if not _finite(proposed):
            return NON_FINITE
        try:
            clear = float(nearest_clearance_m)
        except (TypeError, ValueError):
            clear = math.nan
        if not clear >= cfg.stop_radius_m:
            return STOP_RADIUS
        return None

    def step(self, now_s: float, proposed: Twist2D | None, last_policy_s: float | None,
             last_perception_s: float | None, nearest_clearance_m: float, stop_latched: bool,
             last_odom_s: float | None | _NotChecked = NOT_CHECKED) -> tuple[Twist2D, str]:
        """The twist to send now and why (``ok`` or one of :data:`STOP_REASONS`).

        Times are seconds on one monotonic clock (``now_s`` and the ``last_*``
        receipt times); ``None`` means "never received".
        """
        self._count("commands")
        dt = self._dt(now_s if isinstance(now_s, (int, float)) else math.nan)
        if proposed is not None and not _finite(proposed):
            self._count("rejected_non_finite")
        reason = self.stop_reason(now_s, proposed, last_policy_s, last_perception_s, nearest_clearance_m,
                                  stop_latched, last_odom_s)
        if reason is not None:
            return self._stop(reason, now_s)
        assert proposed is not None
        out = self._limit_accel(self._clamp(proposed), dt)
        if not self._within_limits(out):  # unreachable unless a rule above is wrong
            self._count("internal_violation")
            return self._stop(NON_FINITE, now_s)
        self.last_output = out
        self._count(f"out/{OK}")
        return out, OK

    # -- rules ------------------------------------------------------------------------
    def _stop(self, reason: str, now_s: float) -> tuple[Twist2D, str]:
        prev = self.last_output
        if prev != ZERO:
            t, d = braking(prev, self.cfg)
            self.last_stop = StopEvent(reason, float(now_s) if isinstance(now_s, (int, float)) else math.nan,
                                       prev.linear_x, prev.angular_z, t, d)
            self._count(f"stops/{reason}")
        self.last_output = ZERO
        self._count(f"zero/{reason}")
        return ZERO, reason

    def _clamp(self, t: Twist2D) -> Twist2D:
        cfg = self.cfg
        x, y, w = float(t.linear_x), float(t.linear_y), float(t.angular_z)
        if cfg.holonomic:
            speed = math.hypot(x, y)
            if speed > cfg.max_linear:
                k = cfg.max_linear / speed
                x, y = x * k, y * k
                self._count("clamp/linear")
        else:
            if y != 0.0:
                y = 0.0
                self._count("clamp/lateral")
            cx = _clip(x, -cfg.max_reverse, cfg.max_linear)
            if cx != x:
                self._count("clamp/linear")
            x = cx
        cw = _clip(w, -cfg.max_angular, cfg.max_angular)
        if cw != w:
            self._count("clamp/angular")
        return Twist2D(x, y, cw)

    def _limit_accel(self, target: Twist2D, dt: float) -> Twist2D:
        cfg, prev = self.cfg, self.last_output
        room_v = cfg.max_linear_accel * dt
        dx, dy = target.linear_x - prev.linear_x, target.linear_y - prev.linear_y
        change = math.hypot(dx, dy)
        x, y = target.linear_x, target.linear_y
        if change > room_v:
            k = room_v / change
            x, y = prev.linear_x + dx * k, prev.linear_y + dy * k
            self._count("clamp/linear_accel")
        room_w = cfg.max_angular_accel * dt
        dw = target.angular_z - prev.angular_z
        w = target.angular_z
        if abs(dw) > room_w:
            w = prev.angular_z + math.copysign(room_w, dw)
            self._count("clamp/angular_accel")
        return Twist2D(x, y, w)

    def _within_limits(self, t: Twist2D) -> bool:
        cfg = self.cfg
        if not _finite(t) or abs(t.angular_z) > cfg.max_angular:
            return False
        if cfg.holonomic:
            return math.hypot(t.linear_x, t.linear_y) <= cfg.max_linear * (1 + 1e-12)
        return t.linear_y == 0.0 and -cfg.max_reverse <= t.linear_x <= cfg.max_linear


__all__ = ["GovernorConfig", "NOT_CHECKED", "ODOMETRY_TIMEOUT", "NON_FINITE", "OK", "PERCEPTION_TIMEOUT",
           "POLICY_TIMEOUT", "REASONS", "STOP_COMMAND", "STOP_RADIUS", "STOP_REASONS", "SafetyGovernor", "StopEvent",
           "Twist", "ZERO", "braking"]
