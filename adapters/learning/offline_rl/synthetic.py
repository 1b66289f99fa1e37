"""Synthetic offline datasets of the real shapes, for the benchmark and the tests.

``random_dataset`` has the dataset-store layout (78-dim observations, 2-dim
actions in the kinematics' box, terminals, timeouts, and the training world's
start and goal, so every row's goal bearing is +y: ``TRAINING_BEARING``). ``bandit_dataset`` is a
one-step problem whose optimal action is known: behaviour actions uniform on
the box, reward 1 - |a - best|^2, every transition terminal. The offset keeps
the values away from 0, where TD3+BC's lambda = alpha / mean|Q| would blow up.
"""
from __future__ import annotations

import numpy as np

from adapters.learning.offline_rl.config import Kinematics, action_bounds
from splc_domain.control import FEATURES, PED_RADIUS_FEATURE, PolicyInput

TRAINING_BEARING = float(np.pi / 2)
"""Goal bearing of every synthetic row (robot at (0, -4), goal at (0, 4)); pass it to ``act``."""



def synthetic_input(obs: np.ndarray) -> PolicyInput:
    """Observations ``obs`` (B, obs_dim) for the policy port, each row at the synthetic start and goal
    (so its bearing is ``TRAINING_BEARING``); nobody else in the world."""
    b = len(obs)
    return PolicyInput(obs=obs, robot_pos=np.tile([0.0, -4.0], (b, 1)), robot_vel=np.zeros((b, 2)), robot_theta=np.zeros(b),
                       robot_goal=np.tile([0.0, 4.0], (b, 1)), ped_pos=np.zeros((b, 0, 2)), ped_vel=np.zeros((b, 0, 2)))


# Network sizes small enough that hundreds of updates take seconds (smoke tests).
TINY = dict(enc_width=16, enc_heads=2, enc_ffn=32, hidden=32, batch_size=64)


def random_dataset(n: int = 512, kinematics: Kinematics = "holonomic", obs_dim: int = 78,
                   seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    low, high = action_bounds(kinematics)
    terminals = rng.random(n) < 0.05
    obs, next_obs = (_with_pedestrians(rng.normal(size=(n, obs_dim)).astype(np.float32)) for _ in range(2))
    return {
        "observations": obs,
        "next_observations": next_obs,
        "actions": rng.uniform(low, high, size=(n, 2)).astype(np.float32),
        "rewards": rng.normal(size=n).astype(np.float32),
        "terminals": terminals,
        "timeouts": terminals & (rng.random(n) < 0.3),
        "robot_pos": np.tile(np.array([0.0, -4.0], np.float32), (n, 1)),
        "robot_goal": np.tile(np.array([0.0, 4.0], np.float32), (n, 1)),
    }


def _with_pedestrians(obs: np.ndarray) -> np.ndarray:
    """Every row a pedestrian of the reference's radius: a random radius feature would mark about half absent."""
    if obs.shape[1] % FEATURES == 0:
        obs.reshape(len(obs), -1, FEATURES)[:, :, PED_RADIUS_FEATURE] = 0.3
    return obs


def bandit_dataset(best: np.ndarray, n: int = 2048, kinematics: Kinematics = "holonomic",
                   seed: int = 0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """(arrays, rewards) of one-step episodes where ``best`` is the rewarded action."""
    arrays = random_dataset(n, kinematics, seed=seed)
    arrays["terminals"] = np.ones(n, bool)
    arrays["timeouts"] = np.zeros(n, bool)
    rewards = (1.0 - np.sum((arrays["actions"] - np.asarray(best, np.float32)) ** 2, axis=1)).astype(np.float32)
    return arrays, rewards
