"""ORCA as a policy behind the policy port: the dataset's behaviour policy (noisy) or plain ORCA (noise 0).

It reads the full state, not the observation: it is the simulator's own
behaviour policy, run in another process from the state messages
(:func:`~splc_domain.crowd.behaviour.behaviour_from_state`), with the noise of
each episode's stream (:class:`~splc_domain.crowd.behaviour.EpisodeNoise`), so
its actions equal those of the in-process :class:`BehaviourPolicy`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from splc_domain.control.policy import PolicyInput
from splc_domain.crowd.behaviour import BehaviourPolicy, EpisodeNoise, behaviour_from_state
from splc_domain.crowd.config import CrowdConfig


@dataclass
class OrcaPolicy:
    """ORCA with Gaussian action noise ``noise_std`` (the reference dataset: 0.1, safety space 0.05)."""

    world: CrowdConfig
    noise_std: float = 0.1
    safety_space: float = 0.05
    name: str = "behaviour"
    obs_dim: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        self._orca = BehaviourPolicy(self.world, self.noise_std, self.safety_space)
        self._noise = EpisodeNoise(self.noise_std)

    @property
    def kinematics(self) -> str:
        return self.world.kinematics

    @property
    def action_high(self) -> tuple[float, float]:
        return self.world.action_high

    def act(self, x: PolicyInput) -> np.ndarray:
        e = x.episodes
        if e is None:
            raise ValueError(f"{self.name}: needs the rows' episodes (the noise follows each episode's random stream)")
        return behaviour_from_state(self._orca, self._noise, x.robot_pos, x.robot_vel, x.robot_theta, x.robot_goal,
                                    x.ped_pos, x.ped_vel, e.episode, e.seed, e.reset_draws, e.step)


__all__ = ["OrcaPolicy"]
