"""The policy port: B robots' situation in, one action per robot out.

Every navigation policy (the goal heuristic, ORCA and the noisy behaviour
policy, a trained checkpoint) answers the same batched call, so the policy
service, the evaluator and the trainer's periodic evaluation drive any of them
the same way.

The input is more than the observation and the goal's bearing, on purpose: a
learned policy reads only those two, but ORCA plans on the true world-frame
state and its noise follows each episode's random stream, and the goal
heuristic steers on the robot's pose in float64. Rebuilding either from the
float32, goal-rotated observation would change their actions, so the input
carries the state they read and each policy takes what it needs.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Protocol, runtime_checkable

import numpy as np

from splc_domain.control.action_frame import goal_bearing


@dataclass(frozen=True)
class EpisodeKeys:
    """Which simulated episode each row is in: the key of its random stream (behaviour noise)."""

    episode: np.ndarray
    """(B,) episode id."""
    seed: np.ndarray
    """(B,) episode seed."""
    reset_draws: np.ndarray
    """(B,) random draws the scenario used before the first step."""
    step: np.ndarray
    """(B,) step index within the episode."""


@dataclass(frozen=True)
class PolicyInput:
    """B robots at one instant, world frame (m, m/s, rad), as a policy may see them."""

    obs: np.ndarray
    """(B, D) float32 observation, 13 features per pedestrian (``observation.py``); a policy that
    reads it needs D == its ``obs_dim``; built with D = 0 where the policy reads none."""
    robot_pos: np.ndarray
    """(B, 2) robot position."""
    robot_vel: np.ndarray
    """(B, 2) robot velocity (the previous action in the simulator)."""
    robot_theta: np.ndarray
    """(B,) robot heading."""
    robot_goal: np.ndarray
    """(B, 2) robot goal."""
    ped_pos: np.ndarray
    """(B, N, 2) pedestrian positions (true or tracked)."""
    ped_vel: np.ndarray
    """(B, N, 2) pedestrian velocities."""
    episodes: EpisodeKeys | None = None
    """The rows' episodes; None off the simulator (a live robot has no episode stream)."""

    @cached_property
    def bearing(self) -> np.ndarray:
        """(B,) the goal's bearing from the robot: turns a goal-frame action into the world frame."""
        return goal_bearing(self.robot_pos, self.robot_goal)

    def __len__(self) -> int:
        return int(self.robot_pos.shape[0])


@runtime_checkable
class Policy(Protocol):
    """A navigation policy (structural: implementations need not inherit from it; read-only members,
    so plain attributes and properties both satisfy it)."""

    @property
    def name(self) -> str:
        """Shown in results and on ActionBatch / PolicyAction."""
        ...

    @property
    def kinematics(self) -> str:
        """holonomic or unicycle: what the action means."""
        ...

    @property
    def obs_dim(self) -> int:
        """Features of the observation it reads (13 per pedestrian); 0: it reads the state instead."""
        ...

    @property
    def action_high(self) -> tuple[float, float]:
        """The largest action per component, policy units: holonomic (vx, vy) m/s, unicycle (top speed m/s,
        top turn rate rad/s); the smallest is its negative, or 0 for a unicycle's speed. It is the training
        world's (``CrowdConfig.action_high``): what the robot path scales to the real base."""
        ...

    def act(self, x: PolicyInput) -> np.ndarray:
        """(B, 2) float64 actions in policy units: holonomic world-frame (vx, vy) m/s or unicycle (v m/s, omega rad/s)."""
        ...


__all__ = ["EpisodeKeys", "Policy", "PolicyInput"]
