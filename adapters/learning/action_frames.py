"""A dataset's actions in the frame a learner reads them in (``splc_domain.control.action_frame``).

The observation is goal-relative, the stored action a world-frame velocity. The policy learns its
actions in the goal frame (docs/experiments.md, "What the policy needed"); a reward model reading them there can
tell where its last action takes the robot relative to the pedestrians, which a collision label
depends on (docs/experiments.md, "What limits the reward's held-out accuracy").
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from splc_domain.control.action_frame import ACTION_FRAMES, goal_bearing, world_to_goal


def actions_in_frame(arrays: Mapping[str, np.ndarray], frame: str, index: np.ndarray | None = None) -> np.ndarray:
    """float32 actions of the transitions ``index`` (any shape; None: all) in ``frame`` ("world" or "goal")."""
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
