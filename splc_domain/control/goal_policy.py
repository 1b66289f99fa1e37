"""The built-in ``goal`` policy: straight to the goal, ignoring pedestrians (tests, bring-up)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from splc_domain.control.policy import PolicyInput
from splc_domain.control.twist import HOLONOMIC, goal_action, standard_action_high


@dataclass
class GoalPolicy:
    """:func:`~splc_domain.control.twist.goal_action` per row, at ``speed`` (policy units, m/s)."""

    kinematics: str = HOLONOMIC
    speed: float = 1.0
    name: str = "goal"
    obs_dim: int = field(default=0, init=False)  # steers on the pose, reads no observation

    @property
    def action_high(self) -> tuple[float, float]:
        return standard_action_high(self.kinematics)

    def act(self, x: PolicyInput) -> np.ndarray:
        out = np.zeros((len(x), 2))
        for i in range(len(x)):
            out[i] = goal_action(x.robot_pos[i], float(x.robot_theta[i]), x.robot_goal[i], self.kinematics, self.speed)
        return out


__all__ = ["GoalPolicy"]
