"""A Create 3-like differential-drive base: speed and wheel-acceleration limits, cmd_vel timeout.

Numbers from the Create 3 documentation (see shared reliability notes §4):
0.306 m/s top speed without ``safety_override``, ``wheel_accel_limit`` 900
mm/s², and the last command is executed until a ~0.5 s timeout, after which
the base brakes to zero (at the same acceleration limit).

Model, each step of ``dt``:

1. target (v, w) = the last command if it is younger than ``cmd_timeout_s``,
   else (0, 0); v clamped to ``max_linear``, w to ``max_angular``;
2. target wheel speeds ``v -+ w * wheel_separation / 2``, scaled down together
   (keeping the curvature) so that neither exceeds ``max_linear``;
3. both wheels move toward their targets with one common factor so that the
   larger change is at most ``wheel_accel * dt`` (so |dv/dt| <= wheel_accel);
4. the pose advances along the new (v, w) with the midpoint heading.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from splc_domain import turtlebot4 as tb4


@dataclass(frozen=True)
class BaseLimits:
    max_linear: float = tb4.MAX_LINEAR
    """Top forward/backward speed, m/s (Create 3 without safety_override)."""
    max_angular: float = tb4.MAX_ANGULAR
    """Top yaw rate, rad/s."""
    wheel_accel: float = tb4.MAX_LINEAR_ACCEL
    """Wheel acceleration limit, m/s² (Create 3 wheel_accel_limit 900 mm/s²)."""
    wheel_separation: float = tb4.WHEEL_SEPARATION
    """Distance between the wheels, m."""
    cmd_timeout_s: float = 0.5
    """A command older than this is replaced by zero (the base's own backstop)."""

    def __post_init__(self) -> None:
        for name in ("max_linear", "max_angular", "wheel_accel", "wheel_separation", "cmd_timeout_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {v!r}")


class DiffDrive:
    """Pose (x, y, yaw) in the odom frame and the wheel speeds of the base."""

    def __init__(self, limits: BaseLimits = BaseLimits()) -> None:
        self.limits = limits
        self.x = self.y = self.yaw = 0.0
        self.left = self.right = 0.0

    @property
    def v(self) -> float:
        return (self.left + self.right) / 2.0

    @property
    def w(self) -> float:
        return (self.right - self.left) / self.limits.wheel_separation

    def reset(self) -> None:
        """Back at the odom origin, standing still (a new episode)."""
        self.x = self.y = self.yaw = 0.0
        self.left = self.right = 0.0

    def step(self, target_v: float, target_w: float, dt: float) -> None:
        lim = self.limits
        if not (math.isfinite(target_v) and math.isfinite(target_w)):
            target_v = target_w = 0.0
        v = max(-lim.max_linear, min(lim.max_linear, target_v))
        w = max(-lim.max_angular, min(lim.max_angular, target_w))
        half = w * lim.wheel_separation / 2.0
        tl, tr = v - half, v + half
        peak = max(abs(tl), abs(tr))
        if peak > lim.max_linear:
            tl, tr = tl * lim.max_linear / peak, tr * lim.max_linear / peak
        dl, dr = tl - self.left, tr - self.right
        biggest = max(abs(dl), abs(dr))
        room = lim.wheel_accel * dt
        k = 1.0 if biggest <= room else room / biggest
        self.left += dl * k
        self.right += dr * k
        vv, ww = self.v, self.w
        mid = self.yaw + ww * dt / 2.0
        self.x += vv * math.cos(mid) * dt
        self.y += vv * math.sin(mid) * dt
        self.yaw = math.atan2(math.sin(self.yaw + ww * dt), math.cos(self.yaw + ww * dt))


ACCEL_SLACK_S = 0.02
"""Receipt-time jitter :class:`CommandAudit` forgives: commands travel two loopback hops and a Python callback
between the actuation's clock and ours, so two of its cycles 20 ms apart may arrive 19 ms apart."""


class CommandAudit:
    """Counts received commands that exceed the base's limits: |linear| > max_linear, |angular| > max_angular,
    or a linear change faster than wheel_accel since the previous command by their receipt times
    (:data:`ACCEL_SLACK_S` of slack). The base would clamp them; a governor upstream should never send them.
    A step straight to (0, 0) is not over them: it is the governor's immediate safety stop, which the base
    executes from any speed by braking at its own limit; those are counted apart (``stepped_to_zero``)."""

    def __init__(self, limits: BaseLimits, tol: float = 1e-6) -> None:
        self.limits, self.tol = limits, tol
        self.over_limits = 0
        """Commands that broke at least one rule (each counted once; a step to (0, 0) breaks none)."""
        self.over_speed = self.over_angular = self.over_accel = 0
        self.stepped_to_zero = 0
        """Steps straight to (0, 0) faster than wheel_accel: the governor's immediate safety stops."""
        self._prev: tuple[float, float] | None = None  # (linear, receipt time s)

    def check(self, linear: float, angular: float, received_s: float) -> bool:
        """Count one command (a non-finite one is over every limit); True when it broke a rule."""
        lim, tol = self.limits, self.tol
        if not (math.isfinite(linear) and math.isfinite(angular)):
            self.over_speed += 1
            self.over_limits += 1
            self._prev = None
            return True
        speed = abs(linear) > lim.max_linear + tol
        turn = abs(angular) > lim.max_angular + tol
        accel = False
        if self._prev is not None:
            v0, t0 = self._prev
            accel = abs(linear - v0) > lim.wheel_accel * (max(received_s - t0, 0.0) + ACCEL_SLACK_S) + tol
        self._prev = (linear, received_s)
        stop = accel and linear == 0.0 and angular == 0.0
        accel = accel and not stop
        self.over_speed += speed
        self.over_angular += turn
        self.over_accel += accel
        self.stepped_to_zero += stop
        self.over_limits += speed or turn or accel
        return speed or turn or accel
