"""Policies the evaluator can drive: learned checkpoints, and the ORCA baselines.

A policy answers one WorldsState with one action per world. Learned policies
read only the observation (what a robot has); the ORCA baselines read the
full state (they are the simulator's own behaviour policy).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from contracts import WorldsState
from splc_domain.control.action_frame import goal_bearing
from splc_domain.crowd import BehaviourPolicy, CrowdConfig
from splc_domain.crowd.behaviour import EpisodeNoise, behaviour_from_state


class StatePolicy(Protocol):
    name: str

    def answer(self, state: WorldsState) -> np.ndarray: ...


@dataclass
class OrcaBaseline:
    """The behaviour policy: ORCA with Gaussian noise (noise 0: plain ORCA)."""

    world: CrowdConfig
    noise_std: float = 0.1
    safety_space: float = 0.05
    name: str = "behaviour"

    def __post_init__(self) -> None:
        self.policy = BehaviourPolicy(self.world, self.noise_std, self.safety_space)
        self.noise = EpisodeNoise(self.noise_std)

    def answer(self, s: WorldsState) -> np.ndarray:
        return behaviour_from_state(self.policy, self.noise, s.robot_pos, s.robot_vel, s.robot_theta, s.robot_goal,
                                    s.ped_pos, s.ped_vel, s.episode, s.seed, s.reset_draws, s.step)


@dataclass
class ObservationPolicy:
    """A learned policy: observations in, actions out (deterministic: the actor's mean)."""

    agent: object
    name: str

    def answer(self, s: WorldsState) -> np.ndarray:
        return self.act(np.asarray(s.obs), s)

    def act(self, obs: np.ndarray, s: WorldsState) -> np.ndarray:
        """(B, 2) world-frame actions for (B, obs_dim) observations of the worlds of ``s``.

        Perception in the loop builds its own observations; the goal's bearing,
        which a goal-frame policy needs to turn its action into the world frame,
        comes from the robot's pose and goal in ``s``.
        """
        bearing = goal_bearing(s.robot_pos, s.robot_goal)
        return np.asarray(self.agent.act(obs, deterministic=True, bearing=bearing), dtype=np.float64)  # type: ignore[attr-defined]

    @property
    def num_peds(self) -> int:
        """Pedestrians in the agent's observation (13 features each)."""
        return int(self.agent.cfg.obs_dim) // 13  # type: ignore[attr-defined]


def make_policy(spec: str, world: CrowdConfig, device: str = "cpu", safety_space: float = 0.05) -> StatePolicy:
    """``behaviour`` (noisy ORCA, as the dataset), ``orca`` (no noise), or a checkpoint path."""
    if spec == "behaviour":
        return OrcaBaseline(world, 0.1, safety_space, "behaviour")
    if spec == "orca":
        return OrcaBaseline(world, 0.0, safety_space, "orca")
    from adapters.learning.offline_rl.checkpoint import load_checkpoint

    agent = load_checkpoint(spec, device=device)
    return ObservationPolicy(agent, getattr(agent, "name", spec))
