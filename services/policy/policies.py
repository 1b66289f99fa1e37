"""The policies the policy service can run, and the live situation they act on.

``spec`` (the service's ``policy`` setting) is one of

* ``goal``: straight to the goal, ignoring pedestrians (tests and bring-up
  without a trained model; :class:`splc_domain.control.GoalPolicy`);
* a checkpoint path (``adapters.learning.offline_rl.checkpoint.save_checkpoint``
  format: IQL, CQL or TD3+BC);
* ``artifact:<sha256>``: the same, fetched over the bus by content hash
  (``adapters.artifacts.fetch``) into the local artifact cache.

Torch is imported only for checkpoints, so the goal heuristic starts fast.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from splc_domain.control import FEATURES, KINEMATICS, Policy, PolicyInput, observation_for_policy
from splc_domain.control.observation import PAD_DISTANCE_M
from splc_domain.crowd.config import DEFAULT_PROFILE, CrowdConfig, get_profile

if TYPE_CHECKING:
    from adapters.learning.offline_rl.policy import AgentPolicy

ARTIFACT_PREFIX = "artifact:"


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


def load_checkpoint_policy(path: Path, name: str, device: str = "cpu", torch_threads: int = 1) -> AgentPolicy:
    import torch

    from adapters.learning.offline_rl.policy import load_policy

    if torch_threads > 0:
        torch.set_num_threads(torch_threads)
    policy = load_policy(path, name, device)
    if policy.kinematics not in KINEMATICS:
        raise ValueError(f"{name}: kinematics {policy.kinematics!r}")
    return policy


def observation_world(policy: Policy) -> CrowdConfig:
    """The world whose constants go into ``policy``'s observation: a checkpoint's training world, else the
    reference world (the goal heuristic reads no observation)."""
    return get_profile(getattr(policy, "world_profile", DEFAULT_PROFILE))


def live_input(policy: Policy, robot_xy: np.ndarray, robot_vel_xy: np.ndarray, robot_yaw: float, goal_xy: np.ndarray,
               peds_xy: np.ndarray, peds_vel: np.ndarray, robot_radius: float = 0.3, ped_radius: float = 0.3,
               v_pref: float = 1.0, pad_distance: float = PAD_DISTANCE_M) -> PolicyInput:
    """One robot (world-frame pose, velocities, goal; (M, 2) pedestrians) as a batch of one for ``policy``.

    The observation is built, as the simulator builds it, only for a policy that reads one, with its
    number of pedestrians; the radii and ``v_pref`` are the training world's constants it carries.
    """
    obs = np.zeros((1, 0), dtype=np.float32)
    if policy.obs_dim:
        obs = observation_for_policy(robot_xy, robot_vel_xy, robot_yaw, goal_xy, peds_xy, peds_vel, policy.kinematics,
                                     num_peds=policy.obs_dim // FEATURES, radius=robot_radius, v_pref=v_pref,
                                     ped_radius=ped_radius, pad_distance=pad_distance)[None, :]
    return PolicyInput(obs=obs, robot_pos=np.asarray(robot_xy, dtype=np.float64).reshape(1, 2),
                       robot_vel=np.asarray(robot_vel_xy, dtype=np.float64).reshape(1, 2), robot_theta=np.array([robot_yaw]),
                       robot_goal=np.asarray(goal_xy, dtype=np.float64).reshape(1, 2),
                       ped_pos=np.asarray(peds_xy, dtype=np.float64).reshape(1, -1, 2),
                       ped_vel=np.asarray(peds_vel, dtype=np.float64).reshape(1, -1, 2))
