"""Minibatches in dataset units from a fixed offline dataset: the replay buffer, its done flags and actions."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from splc_domain.control.action_frame import actions_in_frame
from adapters.learning.offline_rl.config import OfflineRLConfig


def dataset_actions(arrays: Mapping[str, np.ndarray], cfg: "OfflineRLConfig") -> np.ndarray:
    """The dataset's actions in the frame the agent learns in (goal frame: rotated by -bearing per row)."""
    return actions_in_frame(arrays, "goal" if cfg.goal_frame else "world")


@dataclass
class Batch:
    """One minibatch in dataset units; rewards and dones are (B,) float. ``actor_obs``: what the actor reads
    instead of ``obs`` (the robot's view of the same states, ``offline_rl.augment``); None: ``obs``."""

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    dones: torch.Tensor
    actor_obs: torch.Tensor | None = None

    def to(self, device: torch.device | str) -> "Batch":
        return Batch(*(t.to(device) for t in (self.obs, self.actions, self.rewards, self.next_obs, self.dones)),
                     actor_obs=None if self.actor_obs is None else self.actor_obs.to(device))


def dones_from(arrays: Mapping[str, np.ndarray], timeouts_as_terminal: bool) -> np.ndarray:
    """The done flag the TD target uses.

    The reference uses ``terminals`` (collision, success *and* timeout) as
    done. The alternative bootstraps through timeouts, which is the textbook
    treatment of a time limit that is not part of the state.
    """
    done = np.asarray(arrays["terminals"]).astype(bool)
    if not timeouts_as_terminal and "timeouts" in arrays:
        done = done & ~np.asarray(arrays["timeouts"]).astype(bool)
    return done


class ReplayBuffer:
    """Uniform minibatches from a fixed offline dataset.

    The numpy arrays (memory-mapped ones included) are copied once into
    contiguous float32 tensors on ``device`` (500k transitions: ~330 MB); each sample is one
    ``torch.randint`` from a CPU generator (the same index stream on every
    device) and five index_selects.
    """

    def __init__(self, arrays: Mapping[str, np.ndarray], rewards: np.ndarray, *, seed: int = 0,
                 device: torch.device | str = "cpu", timeouts_as_terminal: bool = True) -> None:
        n = int(np.asarray(arrays["observations"]).shape[0])
        rew = np.asarray(rewards, dtype=np.float32).reshape(-1)
        if rew.shape[0] != n:
            raise ValueError(f"{rew.shape[0]} rewards for {n} transitions")

        def tensor(x: np.ndarray) -> torch.Tensor:
            # A real copy: a memory map would otherwise be shared read-only and paged in at random.
            return torch.from_numpy(np.array(x, dtype=np.float32, copy=True)).to(device)

        self.obs = tensor(arrays["observations"])
        self.next_obs = tensor(arrays["next_observations"])
        self.actions = tensor(arrays["actions"])
        self.rewards = tensor(rew)
        self.dones = tensor(dones_from(arrays, timeouts_as_terminal))
        self.size = n
        self.device = torch.device(device)
        self.generator = torch.Generator(device="cpu").manual_seed(int(seed))

    def sample(self, batch_size: int) -> Batch:
        idx = torch.randint(0, self.size, (batch_size,), generator=self.generator).to(self.device)
        return Batch(self.obs.index_select(0, idx), self.actions.index_select(0, idx),
                     self.rewards.index_select(0, idx), self.next_obs.index_select(0, idx),
                     self.dones.index_select(0, idx))
