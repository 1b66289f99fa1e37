"""From a policy's action to a base-frame velocity command.

Policy actions are in the training world's units and bounds (the simulator's,
``splc_domain.crowd.config``): holonomic ``(vx, vy)`` world-frame m/s, each
component in [-1, 1]; unicycle ``(v, omega)`` with v in [0, 1] m/s and omega in
[-1, 1] rad/s in the reference and paper worlds, v in [0, 0.306] and omega in
[-1.9, 1.9] in the TurtleBot 4's (``high``: the policy's box, carried by each
PolicyAction). :func:`action_to_twist` first clips the action into that box,
as the simulator does before applying it, then:

* **speed scaling**: linear speeds are multiplied by ``speed_scale``, which
  the actuation service sets to ``max_linear / high[0]``: 0.306 / 1.0 for a
  reference-world policy, so its preferred speed of 1 m/s becomes the
  TurtleBot 4's top speed, and 1 for a TurtleBot 4 policy. A holonomic
  diagonal (up to sqrt(2) m/s) exceeds it; the governor clamps the norm.
  **omega is not scaled** (``angular_scale`` 1.0 by default): the policy is
  a closed-loop law queried many times a second, pedestrians keep their real
  speed, so the robot's heading should respond on the time scale the policy
  learned. (Scaling omega by the same factor would keep the path curvature of
  a fixed action but slow every avoidance turn by 3x.) Set ``angular_scale``
  to ``speed_scale`` for the curvature-preserving variant.
* **unicycle policy**: ``(v, omega)`` is sent as ``linear_x``, ``angular_z``.
* **holonomic policy on a holonomic base**: the world-frame velocity is
  rotated into the base frame (``linear_x``, ``linear_y``), omega 0.
* **holonomic policy on a differential-drive base** (TurtleBot 4): a heading
  controller steers toward the commanded direction::

      err   = wrap(atan2(vy, vx) - yaw)           in [-pi, pi)
      omega = clip(heading_gain * err, +-max_angular)
      v     = |(vx, vy)| * speed_scale * max(cos(err), 0)

  so the base drives at the commanded speed when aligned, slows with the
  cosine of the heading error, turns in place beyond 90 degrees, and never
  reverses (the Create 3 only backs up over ground it has driven). Below
  ``min_speed`` m/s (policy units) the direction is meaningless: zero twist.

A non-finite action or yaw gives a NaN twist: the governor rejects and
counts it rather than this function hiding it.
"""
from __future__ import annotations

import math

import numpy as np

from splc_domain.robot_port import Twist2D

HOLONOMIC = "holonomic"
UNICYCLE = "unicycle"
KINEMATICS = (HOLONOMIC, UNICYCLE)
DIFF_DRIVE = "diff_drive"
BASES = (DIFF_DRIVE, HOLONOMIC)

# The simulator's action bounds (splc_domain.crowd.config; a unit test pins the equality).
HOLONOMIC_MAX = 1.0
UNICYCLE_V_MAX = 1.0
UNICYCLE_OMEGA_MAX = 1.0

NAN_TWIST = Twist2D(math.nan, math.nan, math.nan)


def wrap_angle(a: float) -> float:
    """Angle in [-pi, pi)."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


def standard_action_high(kinematics: str) -> tuple[float, float]:
    """The reference and paper worlds' largest action per component (a TurtleBot 4 world has its own)."""
    if kinematics == HOLONOMIC:
        return (HOLONOMIC_MAX, HOLONOMIC_MAX)
    if kinematics == UNICYCLE:
        return (UNICYCLE_V_MAX, UNICYCLE_OMEGA_MAX)
    raise ValueError(f"kinematics must be one of {KINEMATICS}, got {kinematics!r}")


def clip_to_policy_box(action: np.ndarray | tuple[float, float], kinematics: str,
                       high: tuple[float, float] | None = None) -> tuple[float, float, bool]:
    """(a0, a1, was_outside): the action clipped to its policy's box (``high``: the largest action per
    component; None: :func:`standard_action_high`), as the simulator clips it."""
    a0, a1 = float(action[0]), float(action[1])
    h0, h1 = standard_action_high(kinematics) if high is None else (float(high[0]), float(high[1]))
    if kinematics == HOLONOMIC:
        c0 = min(max(a0, -h0), h0)
        c1 = min(max(a1, -h1), h1)
    else:
        c0 = min(max(a0, 0.0), h0)
        c1 = min(max(a1, -h1), h1)
    return c0, c1, (c0 != a0 or c1 != a1)


def action_to_twist(
    action: np.ndarray | tuple[float, float],
    kinematics: str,
    yaw: float,
    *,
    base: str = DIFF_DRIVE,
    speed_scale: float = 0.306,
    angular_scale: float = 1.0,
    heading_gain: float = 2.0,
    max_angular: float = 1.9,
    min_speed: float = 1e-3,
    high: tuple[float, float] | None = None,
) -> Twist2D:
    """The base-frame twist for a policy action (see the module docstring for every rule)."""
    if base not in BASES:
        raise ValueError(f"base must be one of {BASES}, got {base!r}")
    if len(action) != 2:
        raise ValueError(f"action must have 2 components, got {len(action)}")
    if not (math.isfinite(float(action[0])) and math.isfinite(float(action[1])) and math.isfinite(float(yaw))):
        return NAN_TWIST
    a0, a1, _ = clip_to_policy_box(action, kinematics, high)
    if kinematics == UNICYCLE:
        return Twist2D(a0 * speed_scale, 0.0, a1 * angular_scale)
    speed = math.hypot(a0, a1)
    if speed < min_speed:
        return Twist2D(0.0, 0.0, 0.0)
    if base == HOLONOMIC:
        c, s = math.cos(yaw), math.sin(yaw)
        return Twist2D((c * a0 + s * a1) * speed_scale, (-s * a0 + c * a1) * speed_scale, 0.0)
    err = wrap_angle(math.atan2(a1, a0) - float(yaw))
    omega = min(max(heading_gain * err, -max_angular), max_angular)
    return Twist2D(speed * speed_scale * max(math.cos(err), 0.0), 0.0, omega)


def goal_action(robot_xy: np.ndarray | tuple[float, float], robot_yaw: float, goal_xy: np.ndarray | tuple[float, float],
                kinematics: str, speed: float = 1.0, heading_gain: float = 2.0) -> np.ndarray:
    """The built-in ``goal`` policy: straight to the goal, ignoring pedestrians (tests, bring-up).

    Holonomic: world-frame velocity toward the goal at ``min(speed, distance)``
    (it slows down over the last metre). Unicycle: the same heading controller
    as above in policy units (omega within +-1 rad/s, v scaled by the cosine of
    the heading error). Returned in the policy's units and bounds.
    """
    dx, dy = float(goal_xy[0]) - float(robot_xy[0]), float(goal_xy[1]) - float(robot_xy[1])
    dist = math.hypot(dx, dy)
    if dist < 1e-9:
        return np.zeros(2)
    v = min(speed, dist)
    if kinematics == HOLONOMIC:
        return np.array([min(max(v * dx / dist, -HOLONOMIC_MAX), HOLONOMIC_MAX),
                         min(max(v * dy / dist, -HOLONOMIC_MAX), HOLONOMIC_MAX)])
    if kinematics != UNICYCLE:
        raise ValueError(f"kinematics must be one of {KINEMATICS}, got {kinematics!r}")
    err = wrap_angle(math.atan2(dy, dx) - float(robot_yaw))
    omega = min(max(heading_gain * err, -UNICYCLE_OMEGA_MAX), UNICYCLE_OMEGA_MAX)
    return np.array([min(v, UNICYCLE_V_MAX) * max(math.cos(err), 0.0), omega])
