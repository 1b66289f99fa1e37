"""The policies the policy service can run: the built-in goal heuristic or a trained checkpoint.

``spec`` (the service's ``policy`` setting) is one of

* ``goal``: straight to the goal, ignoring pedestrians (tests and bring-up
  without a trained model; :func:`splc_domain.control.goal_action`);
* a checkpoint path (``adapters.learning.offline_rl.checkpoint.save_checkpoint``
  format: IQL, CQL or TD3+BC);
* ``artifact:<sha256>``: the same, fetched over the bus by content hash
  (``adapters.artifacts.fetch``) into the local artifact cache.

Torch is imported only for checkpoints, so the goal heuristic starts fast.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from splc_domain.control import KINEMATICS, goal_action, goal_bearing, observation_for_policy

ARTIFACT_PREFIX = "artifact:"


@dataclass(frozen=True)
class LiveState:
    """The robot's and pedestrians' state in the training world's orientation (see training_frame_rotation)."""

    robot_xy: np.ndarray
    robot_vel_xy: np.ndarray
    robot_yaw: float
    goal_xy: np.ndarray
    peds_xy: np.ndarray
    peds_vel: np.ndarray


class Policy(Protocol):
    name: str
    kinematics: str

    def act(self, state: LiveState) -> np.ndarray:
        """(2,) action in the policy's units: holonomic world-frame (vx, vy) or unicycle (v, omega)."""
        ...


@dataclass
class GoalPolicy:
    """Straight to the goal at ``speed`` (policy units, m/s), slowing down over the last metre."""

    kinematics: str = "holonomic"
    speed: float = 1.0
    name: str = "goal"

    def act(self, state: LiveState) -> np.ndarray:
        return goal_action(state.robot_xy, state.robot_yaw, state.goal_xy, self.kinematics, self.speed)


class CheckpointPolicy:
    """A trained offline-RL agent: the simulator's observation in, its deterministic action out."""

    def __init__(self, agent: object, name: str, robot_radius: float = 0.3, ped_radius: float = 0.3,
                 v_pref: float = 1.0, pad_distance: float = 10.0) -> None:
        cfg = agent.cfg  # type: ignore[attr-defined]
        self.agent, self.name = agent, name
        self.kinematics: str = cfg.kinematics
        self.obs_dim: int = int(cfg.obs_dim)
        if self.obs_dim % 13:
            raise ValueError(f"{name}: obs_dim {self.obs_dim} is not 13 features per pedestrian")
        self.num_peds = self.obs_dim // 13
        self.robot_radius, self.ped_radius, self.v_pref, self.pad_distance = robot_radius, ped_radius, v_pref, pad_distance

    def observation(self, state: LiveState) -> np.ndarray:
        return observation_for_policy(state.robot_xy, state.robot_vel_xy, state.robot_yaw, state.goal_xy, state.peds_xy,
                                      state.peds_vel, self.kinematics, num_peds=self.num_peds, radius=self.robot_radius,
                                      v_pref=self.v_pref, ped_radius=self.ped_radius, pad_distance=self.pad_distance)

    def act(self, state: LiveState) -> np.ndarray:
        obs = self.observation(state)
        # The bearing lets a goal-frame policy turn its action back into this state's frame.
        bearing = goal_bearing(state.robot_xy, state.goal_xy)
        out = self.agent.act(obs[None, :], deterministic=True, bearing=bearing)  # type: ignore[attr-defined]
        return np.asarray(out, dtype=np.float64).reshape(-1, 2)[0]


def parse_spec(spec: str) -> tuple[str, str]:
    """("goal", ""), ("artifact", sha256) or ("path", path); raises ValueError for a malformed artifact hash."""
    if spec == "goal":
        return "goal", ""
    if spec.startswith(ARTIFACT_PREFIX):
        sha = spec[len(ARTIFACT_PREFIX):]
        if not re.fullmatch(r"[0-9a-f]{64}", sha):
            raise ValueError(f"artifact hash {sha!r} must be 64 lowercase hex digits")
        return "artifact", sha
    return "path", spec


def load_checkpoint_policy(path: Path, name: str, device: str = "cpu", torch_threads: int = 1, **kw: float) -> CheckpointPolicy:
    import torch

    from adapters.learning.offline_rl.checkpoint import load_checkpoint

    if torch_threads > 0:
        torch.set_num_threads(torch_threads)
    agent = load_checkpoint(path, device)
    if agent.cfg.kinematics not in KINEMATICS:
        raise ValueError(f"{name}: kinematics {agent.cfg.kinematics!r}")
    return CheckpointPolicy(agent, name, **kw)
