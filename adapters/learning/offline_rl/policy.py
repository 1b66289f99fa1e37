"""A trained offline-RL agent behind the policy port (:class:`splc_domain.control.Policy`).

The agent acts on the observation alone, deterministically (the actor's mean);
the goal's bearing turns a goal-frame action back into the world frame. Torch
is imported only by :func:`load_policy`, so code that just checks for this
class stays light.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from adapters.learning.offline_rl.config import action_bounds
from splc_domain.control import FEATURES, PolicyInput

if TYPE_CHECKING:
    from adapters.learning.offline_rl.agent import OfflineAgent


class AgentPolicy:
    """``agent.act(obs, deterministic=True, bearing)`` on a batch, as float64 world-frame actions."""

    def __init__(self, agent: OfflineAgent, name: str) -> None:
        self.agent, self.name = agent, name
        self.kinematics: str = agent.cfg.kinematics
        self.obs_dim: int = int(agent.cfg.obs_dim)
        if self.obs_dim % FEATURES:
            raise ValueError(f"{name}: obs_dim {self.obs_dim} is not {FEATURES} features per pedestrian")
        self.world_profile: str = agent.cfg.world_profile
        high = action_bounds(agent.cfg.kinematics, agent.cfg.world_profile)[1]  # the world's box (acting clips to it)
        self.action_high: tuple[float, float] = (float(high[0]), float(high[1]))

    @property
    def num_peds(self) -> int:
        """Pedestrians in the observation the agent was trained on."""
        return self.obs_dim // FEATURES

    def act(self, x: PolicyInput) -> np.ndarray:
        return np.asarray(self.agent.act(x.obs, deterministic=True, bearing=x.bearing), dtype=np.float64)


def load_policy(path: str | Path, name: str, device: str = "cpu") -> AgentPolicy:
    """The agent saved in checkpoint ``path`` (``checkpoint.save_checkpoint``) as a policy."""
    from adapters.learning.offline_rl.checkpoint import load_checkpoint

    return AgentPolicy(load_checkpoint(path, device), name)


__all__ = ["AgentPolicy", "load_policy"]
