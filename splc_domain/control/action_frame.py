"""Holonomic velocity actions in the world frame or in the observation's goal frame.

The observation (``observation.py``) is goal-relative: +x points from the robot
to its goal, and the goal's bearing ``rot = atan2(gy - py, gx - px)`` itself is
*not* in it. A holonomic action stored as a world-frame velocity (the
reference's ``ActionXY``) therefore depends on something the policy cannot see:
the same observation asks for a different world velocity whenever the robot has
drifted sideways and the goal's bearing has turned. Expressing the action in the
goal frame, like the rest of the observation, removes that hidden variable; the
policy's output is rotated back by the bearing just before it is executed.

Measured on the quick dataset (200k transitions, behaviour cloning with the
per-pedestrian set encoder, 200 test episodes): world-frame targets 51.5%
success, goal-frame targets 89.0% (docs/experiments.md, "What the policy needed").
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from splc_domain.control.observation import rotate_xy

ACTION_FRAMES = ("world", "goal")
GOAL_FRAME_HALF_RANGE = math.sqrt(2.0)
"""Half-width of the goal-frame action box: the world box [-1, 1]^2 rotated by any angle fits inside it."""


def goal_bearing(robot_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray:
    """(B,) bearing of the goal from the robot, rad: the observation frame's rotation."""
    r = np.asarray(robot_xy, dtype=np.float64).reshape(-1, 2)
    g = np.asarray(goal_xy, dtype=np.float64).reshape(-1, 2)
    return np.arctan2(g[:, 1] - r[:, 1], g[:, 0] - r[:, 0])


def world_to_goal(actions: np.ndarray, bearing: np.ndarray | float) -> np.ndarray:
    """(B, 2) world-frame velocities expressed in the goal frame (rotated by -bearing)."""
    return rotate_xy(np.asarray(actions, dtype=np.float64).reshape(-1, 2), -np.asarray(bearing, dtype=np.float64))


def goal_to_world(actions: np.ndarray, bearing: np.ndarray | float) -> np.ndarray:
    """(B, 2) goal-frame velocities back in the world frame (rotated by +bearing)."""
    return rotate_xy(np.asarray(actions, dtype=np.float64).reshape(-1, 2), np.asarray(bearing, dtype=np.float64))


def actions_in_frame(arrays: Mapping[str, np.ndarray], frame: str, index: np.ndarray | None = None) -> np.ndarray:
    """A dataset's float32 actions of the transitions ``index`` (any shape; None: all) in ``frame`` ("world" or "goal")."""
    if frame not in ACTION_FRAMES:
        raise ValueError(f"action frame {frame!r}: one of {ACTION_FRAMES}")
    take = (lambda a: np.asarray(a)) if index is None else (lambda a: np.asarray(a)[index])
    actions = take(arrays["actions"]).astype(np.float32)
    if frame == "world":
        return actions
    missing = [k for k in ("robot_pos", "robot_goal") if k not in arrays]
    if missing:
        raise ValueError(f"action_frame 'goal' needs the dataset fields {missing} (or use action_frame 'world')")
    bearing = goal_bearing(take(arrays["robot_pos"]), take(arrays["robot_goal"]))
    return world_to_goal(actions.reshape(-1, 2), bearing).reshape(actions.shape).astype(np.float32)


__all__ = ["ACTION_FRAMES", "GOAL_FRAME_HALF_RANGE", "actions_in_frame", "goal_bearing", "goal_to_world", "world_to_goal"]
