"""The policy's observation built from live robot and pedestrian states.

The simulator's observation (``splc_domain.crowd.kernels.observe_worlds``) is
13 features per pedestrian, in a frame with +x from the robot toward its goal
(``rot = atan2(gy - py, gx - px)``)::

    [dg, v_pref, theta, r, vx, vy, px1, py1, vx1, vy1, r1, da, r + r1]

``dg`` distance to the goal, ``theta`` 0 for a holonomic robot and
``heading - rot`` for a unicycle (heading in [0, 2pi) as the simulator keeps
it, *not* re-wrapped after the subtraction), ``(vx, vy)`` the robot's velocity
and ``(px1, py1, vx1, vy1)`` the pedestrian's position relative to the robot
and velocity, all rotated into the goal frame, ``da`` the centre distance.
:func:`observation_for_policy` computes the same numbers from odometry and
pedestrian estimates; the arithmetic follows the kernel operation by operation
(``math`` for the scalar trigonometry, float64 throughout, float32 at the end),
so on a simulator state the result equals ``CrowdWorld.observe()``.

A policy is trained with a fixed number of pedestrians (6). The rule for a
live pedestrian count ``M``:

* ``M > num_peds``: the ``num_peds`` nearest (centre distance) are kept, in
  their input order (a stable selection, so ``M == num_peds`` leaves the input
  untouched and matches the simulator exactly);
* ``M < num_peds``: the missing rows are *absent rows*, appended after the
  real ones: radius ``r1 = 0`` (so ``r + r1 = r``), which no pedestrian has,
  standing ``pad_distance`` (10 m) straight behind the robot, i.e. at
  ``(-10, 0)`` in the goal frame. The policies' set encoders leave rows of
  radius 0 out of their pooling (:func:`present_rows`), so for them the row is
  nobody; a network that reads every row sees a pedestrian far behind it.
  (Before issue 19 the rows were pedestrians of the usual radius, which the
  mean pooling averaged in: a policy on leg-tracker tracks fell from 90.8% to
  27.6% success, 75.8% once they were left out; docs/robot.md.)
"""
from __future__ import annotations

import math

import numpy as np

from splc_domain.control.twist import HOLONOMIC, KINEMATICS, UNICYCLE

FEATURES = 13
ROBOT_RADIUS_FEATURE, PED_X_FEATURE, PED_Y_FEATURE, PED_VX_FEATURE, PED_VY_FEATURE = 3, 6, 7, 8, 9
"""Indices of ``r``, ``px1``, ``py1``, ``vx1`` and ``vy1`` in a pedestrian row."""
PED_RADIUS_FEATURE = 10
"""Index of ``r1`` in a pedestrian row: 0 marks an absent row (see the module docstring)."""
PED_DISTANCE_FEATURE, RADIUS_SUM_FEATURE = 11, 12
"""Indices of ``da`` and ``r + r1`` in a pedestrian row."""
PAD_DISTANCE_M = 10.0
"""How far straight behind the robot an absent row stands, m (see the module docstring)."""
TWO_PI = 2.0 * math.pi
TRAINING_GOAL_BEARING = math.pi / 2
"""Bearing of the goal from the start in the training worlds: (0, -4) -> (0, 4), i.e. +y."""


def present_rows(obs: np.ndarray, num_peds: int) -> np.ndarray:
    """(..., num_peds) bool: which pedestrian rows of observations (..., 13 * num_peds) hold a pedestrian."""
    rows = np.asarray(obs).reshape(*np.shape(obs)[:-1], num_peds, FEATURES)
    return rows[..., PED_RADIUS_FEATURE] > 0


def pedestrians_world(obs: np.ndarray, robot_pos: np.ndarray, robot_goal: np.ndarray) -> np.ndarray:
    """World positions of the pedestrians from robot-centric observations.

    The observation frame has its origin at the robot and +x towards the robot's
    goal, ``rot = atan2(gy - py, gx - px)``; a pedestrian's ``(px1, py1)`` is its
    offset from the robot rotated by ``-rot``. The inverse is therefore

        p_world = robot_pos + R(rot) @ [px1, py1],   R(a) = [[cos a, -sin a], [sin a, cos a]].

    obs: (..., 13·n), robot_pos and robot_goal: (..., 2), broadcast together.
    Returns (..., n, 2) float64.
    """
    obs = np.asarray(obs, dtype=np.float64)
    if obs.shape[-1] % FEATURES:
        raise ValueError(f"observation width {obs.shape[-1]} is not a multiple of {FEATURES}")
    feats = obs.reshape(*obs.shape[:-1], obs.shape[-1] // FEATURES, FEATURES)
    pos = np.asarray(robot_pos, dtype=np.float64)
    to_goal = np.asarray(robot_goal, dtype=np.float64) - pos
    rot = np.arctan2(to_goal[..., 1], to_goal[..., 0])[..., None]  # (..., 1), one angle per state
    c, s = np.cos(rot), np.sin(rot)
    px1, py1 = feats[..., PED_X_FEATURE], feats[..., PED_Y_FEATURE]
    x = pos[..., None, 0] + c * px1 - s * py1
    y = pos[..., None, 1] + s * px1 + c * py1
    return np.stack([x, y], axis=-1)


def select_pedestrians(robot_xy: np.ndarray, peds_xy: np.ndarray, peds_vel: np.ndarray, num_peds: int
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The ``num_peds`` nearest pedestrians (by centre distance), kept in their input order."""
    pos = np.asarray(peds_xy, dtype=np.float64).reshape(-1, 2)
    vel = np.asarray(peds_vel, dtype=np.float64).reshape(-1, 2)
    if pos.shape != vel.shape:
        raise ValueError(f"peds_xy {pos.shape} and peds_vel {vel.shape} differ")
    if len(pos) <= num_peds:
        return pos, vel
    d = np.hypot(pos[:, 0] - robot_xy[0], pos[:, 1] - robot_xy[1])
    keep = np.sort(np.argsort(d, kind="stable")[:num_peds])
    return pos[keep], vel[keep]


def observation_for_policy(
    robot_xy: np.ndarray | tuple[float, float],
    robot_vel_xy: np.ndarray | tuple[float, float],
    robot_yaw: float,
    goal_xy: np.ndarray | tuple[float, float],
    peds_xy: np.ndarray,
    peds_vel: np.ndarray,
    kinematics: str,
    num_peds: int = 6,
    radius: float = 0.3,
    v_pref: float = 1.0,
    ped_radius: float | None = None,
    pad_distance: float = PAD_DISTANCE_M,
) -> np.ndarray:
    """(13 * num_peds,) float32 observation, as the simulator builds it.

    ``robot_vel_xy`` and pedestrian velocities are world-frame (odom) m/s,
    ``robot_yaw`` the heading in rad (any range; it is taken modulo 2pi like
    the simulator's unicycle heading). ``radius`` is the robot radius of the
    training world and ``ped_radius`` the pedestrians' (default: the same,
    0.3 m). See the module docstring for what happens when the number of
    pedestrians is not ``num_peds``.
    """
    if kinematics not in KINEMATICS:
        raise ValueError(f"kinematics must be one of {KINEMATICS}, got {kinematics!r}")
    if num_peds < 1:
        raise ValueError(f"num_peds must be >= 1, got {num_peds}")
    r_robot = float(radius)
    r_ped = r_robot if ped_radius is None else float(ped_radius)
    rx, ry = float(robot_xy[0]), float(robot_xy[1])
    dx, dy = float(goal_xy[0]) - rx, float(goal_xy[1]) - ry
    rot = math.atan2(dy, dx)
    c, s = math.cos(rot), math.sin(rot)
    dg = math.sqrt(dx * dx + dy * dy)
    rvx, rvy = float(robot_vel_xy[0]), float(robot_vel_xy[1])
    vx = rvx * c + rvy * s
    vy = rvy * c - rvx * s
    theta = (float(robot_yaw) % TWO_PI) - rot if kinematics == UNICYCLE else 0.0

    pos, vel = select_pedestrians(np.array([rx, ry]), peds_xy, peds_vel, num_peds)
    m = len(pos)
    hx = np.empty(num_peds)
    hy = np.empty(num_peds)
    hvx = np.zeros(num_peds)
    hvy = np.zeros(num_peds)
    hx[:m] = pos[:, 0] - rx
    hy[:m] = pos[:, 1] - ry
    hvx[:m] = vel[:, 0]
    hvy[:m] = vel[:, 1]
    if m < num_peds:  # dummies pad_distance behind the robot, at (-pad, 0) in the goal frame
        hx[m:] = -pad_distance * c
        hy[m:] = -pad_distance * s

    out = np.empty((num_peds, FEATURES), dtype=np.float64)
    out[:, 0] = dg
    out[:, 1] = v_pref
    out[:, 2] = theta
    out[:, ROBOT_RADIUS_FEATURE] = r_robot
    out[:, 4] = vx
    out[:, 5] = vy
    out[:, PED_X_FEATURE] = hx * c + hy * s
    out[:, PED_Y_FEATURE] = hy * c - hx * s
    out[:, PED_VX_FEATURE] = hvx * c + hvy * s
    out[:, PED_VY_FEATURE] = hvy * c - hvx * s
    out[:, PED_RADIUS_FEATURE] = r_ped
    out[m:, PED_RADIUS_FEATURE] = 0.0  # absent rows
    out[:, PED_DISTANCE_FEATURE] = np.sqrt(hx * hx + hy * hy)
    out[:, RADIUS_SUM_FEATURE] = r_robot + out[:, PED_RADIUS_FEATURE]
    return out.reshape(-1).astype(np.float32)


def training_frame_rotation(start_xy: np.ndarray | tuple[float, float], goal_xy: np.ndarray | tuple[float, float],
                            training_bearing: float = TRAINING_GOAL_BEARING) -> float:
    """Rotation (rad) taking a live frame to the training world's orientation.

    The observation is goal-relative, but a holonomic policy's action is a
    *world-frame* velocity and a unicycle's ``theta`` feature depends on the
    absolute heading (it is not re-wrapped): both only mean what they meant in
    training if the world is oriented as in training, goal straight up (+y)
    from the start. Rotating every live pose and velocity by this angle (and
    the holonomic action back by its negative) restores that orientation. It is
    0 when the live frame already is the training frame (the simulator).
    """
    dx, dy = float(goal_xy[0]) - float(start_xy[0]), float(goal_xy[1]) - float(start_xy[1])
    if dx == 0.0 and dy == 0.0:
        return 0.0
    return training_bearing - math.atan2(dy, dx)


def rotate_xy(xy: np.ndarray, angle: float | np.ndarray) -> np.ndarray:
    """Points or vectors (..., 2) rotated counter-clockwise by ``angle`` (rad).

    ``angle`` is one angle for all, or one per point (broadcast against ``xy[..., 0]``).
    """
    a = np.asarray(xy, dtype=np.float64)
    if np.ndim(angle) == 0:
        if angle == 0.0:
            return a.copy()
        c, s = math.cos(float(angle)), math.sin(float(angle))
    else:
        c, s = np.cos(np.asarray(angle, dtype=np.float64)), np.sin(np.asarray(angle, dtype=np.float64))
    out = np.empty_like(a)
    out[..., 0] = c * a[..., 0] - s * a[..., 1]
    out[..., 1] = s * a[..., 0] + c * a[..., 1]
    return out


__all__ = ["FEATURES", "HOLONOMIC", "TRAINING_GOAL_BEARING", "UNICYCLE", "observation_for_policy", "rotate_xy",
           "select_pedestrians", "training_frame_rotation"]
