"""Training observations as the robot's leg tracker gives them (``OfflineRLConfig.perception = "tracker"``).

Every minibatch's observations and next observations are changed before the update, each
pedestrian row independently: it is dropped (made an absent row, as ``observation_for_policy``
writes it) with the tracker's measured miss rate at its distance, and the kept rows get the tracks'
measured position and velocity errors (``splc_domain.tracking.perception_model``). Outcomes, labels
and rewards stay the ground truth's; only what the policy reads changes. Not modelled: the track
lag and the confirmation delay at an episode's start (rows are changed independently per step).
"""
from __future__ import annotations

import math

import torch

from adapters.learning.offline_rl.buffer import Batch
from splc_domain.control.observation import FEATURES, PED_RADIUS_FEATURE
from splc_domain.tracking.perception_model import POSITION_RMSE_M, RECALL, RECALL_DISTANCE_M, VELOCITY_RMSE_MPS

PAD_DISTANCE_M = 10.0
"""Where an absent row stands (straight behind the robot), as ``observation_for_policy``'s default."""
PX, PY, VX, VY, DA, RSUM, R_ROBOT = 6, 7, 8, 9, 11, 12, 3


class TrackerAugment:
    """Drops and perturbs pedestrian rows of (B, 13 * P) observations like the tracker does."""

    def __init__(self, seed: int, device: torch.device | str = "cpu") -> None:
        self.generator = torch.Generator(device="cpu").manual_seed(int(seed))
        self.device = torch.device(device)
        self.centres = torch.as_tensor(RECALL_DISTANCE_M, dtype=torch.float32, device=self.device)
        self.recall = torch.as_tensor(RECALL, dtype=torch.float32, device=self.device)

    def _keep_probability(self, distance: torch.Tensor) -> torch.Tensor:
        """Linear interpolation of the measured recall (constant beyond the ends), like ``tracker_recall``."""
        c, r = self.centres, self.recall
        d = distance.clamp(float(c[0]), float(c[-1]))
        k = torch.searchsorted(c, d.contiguous()).clamp(1, len(c) - 1)
        c0, c1, r0, r1 = c[k - 1], c[k], r[k - 1], r[k]
        return r0 + (r1 - r0) * (d - c0) / (c1 - c0)

    def _uniform(self, shape: torch.Size) -> torch.Tensor:
        return torch.rand(shape, generator=self.generator).to(self.device)

    def _normal(self, shape: torch.Size) -> torch.Tensor:
        return torch.randn(shape, generator=self.generator).to(self.device)

    def observations(self, obs: torch.Tensor) -> torch.Tensor:
        rows = obs.reshape(obs.shape[0], -1, FEATURES).clone()
        present = rows[:, :, PED_RADIUS_FEATURE] > 0
        keep = present & (self._uniform(present.shape) < self._keep_probability(rows[:, :, DA]))
        noise_p = self._normal(rows[:, :, PX:PY + 1].shape) * (POSITION_RMSE_M / math.sqrt(2))
        noise_v = self._normal(rows[:, :, VX:VY + 1].shape) * (VELOCITY_RMSE_MPS / math.sqrt(2))
        rows[:, :, PX:PY + 1] += noise_p
        rows[:, :, VX:VY + 1] += noise_v
        rows[:, :, DA] = torch.linalg.vector_norm(rows[:, :, PX:PY + 1], dim=-1)
        drop = present & ~keep
        if bool(drop.any()):
            absent = rows[drop]
            absent[:, PX], absent[:, PY], absent[:, VX], absent[:, VY] = -PAD_DISTANCE_M, 0.0, 0.0, 0.0
            absent[:, DA] = PAD_DISTANCE_M
            absent[:, PED_RADIUS_FEATURE] = 0.0
            absent[:, RSUM] = absent[:, R_ROBOT]
            rows[drop] = absent
        rows[~present] = obs.reshape(obs.shape[0], -1, FEATURES)[~present]  # rows absent already stay as they were
        return rows.reshape(obs.shape)

    def __call__(self, batch: Batch) -> Batch:
        return Batch(self.observations(batch.obs), batch.actions, batch.rewards, self.observations(batch.next_obs),
                     batch.dones)
