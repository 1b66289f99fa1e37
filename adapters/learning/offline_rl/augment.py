"""Training observations as the robot's leg tracker gives them (``OfflineRLConfig.perception = "tracker"``).

Every minibatch's observations and next observations are changed before the update, each
pedestrian row independently: it is dropped (made an absent row, as ``observation_for_policy``
writes it) with the tracker's measured miss rate at its distance, and the kept rows get the tracks'
measured position and velocity errors (``splc_domain.tracking.perception_model``). Outcomes, labels
and rewards stay the ground truth's; only what the policy reads changes. Not modelled: the track
lag and the confirmation delay at an episode's start (rows are changed independently per step).

With ``sensor_degradation`` d > 0 every sample gets a sensor of its own, drawn uniformly between the
default LiDAR (0) and d of the way to the degraded one measured with 0.03 m range noise and 10% of the
beams dropped (1): its miss rates and track errors are interpolated between the two measured models, so
that the policy does not learn one sensor's quality as a given.

``track_noise_scale`` s multiplies the track errors (position and velocity) that the kept rows get, for
training under more noise than the tracker measured (1: as measured, the default).

By default every network reads the changed observations. With ``privileged_critic`` only the actor
does: the critics, which exist only in training, keep reading the true states and next states, so the
values that weigh the actor's updates are those of the states the robot is really in (an asymmetric
actor-critic; Pinto et al. 2018). It measured worse on the quick pipeline (same data, reward and seed:
79.8% on ground truth and 72.8% on the tracker, against 87.0% and 83.0%; docs/robot.md), so it is off.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from adapters.learning.offline_rl.buffer import Batch
from splc_domain.control.observation import (FEATURES, PAD_DISTANCE_M, PED_DISTANCE_FEATURE as DA, PED_RADIUS_FEATURE,
                                             PED_VX_FEATURE as VX, PED_VY_FEATURE as VY, PED_X_FEATURE as PX,
                                             PED_Y_FEATURE as PY, RADIUS_SUM_FEATURE as RSUM,
                                             ROBOT_RADIUS_FEATURE as R_ROBOT)
from splc_domain.tracking.perception_model import track_errors, tracker_recall


class TrackerAugment:
    """Drops and perturbs pedestrian rows of (B, 13 * P) observations like the tracker does."""

    def __init__(self, seed: int, device: torch.device | str = "cpu", privileged_critic: bool = False,
                 sensor_degradation: float = 0.0, track_noise_scale: float = 1.0) -> None:
        if not 0.0 <= sensor_degradation <= 1.0:
            raise ValueError(f"sensor_degradation must be in [0, 1], got {sensor_degradation}")
        if not 0.0 <= track_noise_scale <= 10.0:
            raise ValueError(f"track_noise_scale must be in [0, 10], got {track_noise_scale}")
        self.track_noise_scale = track_noise_scale
        self.generator = torch.Generator(device="cpu").manual_seed(int(seed))
        self.device = torch.device(device)
        self.privileged_critic = privileged_critic
        self.sensor_degradation = sensor_degradation

    def _keep_probability(self, distance: torch.Tensor, degradation: np.ndarray) -> torch.Tensor:
        """The measured recall at each distance (``tracker_recall``; a few hundred values a batch)."""
        keep = tracker_recall(distance.detach().cpu().numpy(), degradation)
        return torch.as_tensor(keep, dtype=distance.dtype, device=distance.device)

    def _degradation(self, batch: int) -> np.ndarray:
        """(B, 1) each sample's sensor, 0 (the default LiDAR) to ``sensor_degradation``."""
        if not self.sensor_degradation:
            return np.zeros((batch, 1))
        return (torch.rand((batch, 1), generator=self.generator, dtype=torch.float64) * self.sensor_degradation).numpy()

    def _uniform(self, shape: torch.Size) -> torch.Tensor:
        return torch.rand(shape, generator=self.generator).to(self.device)

    def _normal(self, shape: torch.Size) -> torch.Tensor:
        return torch.randn(shape, generator=self.generator).to(self.device)

    def observations(self, obs: torch.Tensor) -> torch.Tensor:
        rows = obs.reshape(obs.shape[0], -1, FEATURES).clone()
        present = rows[:, :, PED_RADIUS_FEATURE] > 0
        degradation = self._degradation(rows.shape[0])
        keep = present & (self._uniform(present.shape) < self._keep_probability(rows[:, :, DA], degradation))
        # (B, 1, 1) per-axis std of each sample's 2-D track errors, in float64 before the cast (as a scalar factor was)
        pos_std, vel_std = (torch.as_tensor(e * self.track_noise_scale / math.sqrt(2), dtype=rows.dtype,
                                            device=rows.device).unsqueeze(-1) for e in track_errors(degradation))
        noise_p = self._normal(rows[:, :, PX:PY + 1].shape) * pos_std
        noise_v = self._normal(rows[:, :, VX:VY + 1].shape) * vel_std
        tracked = present.unsqueeze(-1)  # rows absent already stay as they were
        rows[:, :, PX:PY + 1] += torch.where(tracked, noise_p, 0.0)
        rows[:, :, VX:VY + 1] += torch.where(tracked, noise_v, 0.0)
        rows[:, :, DA] = torch.where(present, torch.linalg.vector_norm(rows[:, :, PX:PY + 1], dim=-1), rows[:, :, DA])
        drop = present & ~keep
        if bool(drop.any()):
            absent = rows[drop]
            absent[:, PX], absent[:, PY], absent[:, VX], absent[:, VY] = -PAD_DISTANCE_M, 0.0, 0.0, 0.0
            absent[:, DA] = PAD_DISTANCE_M
            absent[:, PED_RADIUS_FEATURE] = 0.0
            absent[:, RSUM] = absent[:, R_ROBOT]
            rows[drop] = absent
        return rows.reshape(obs.shape)

    def __call__(self, batch: Batch) -> Batch:
        if self.privileged_critic:  # the critics read the true states, the actor the robot's view of them
            return Batch(batch.obs, batch.actions, batch.rewards, batch.next_obs, batch.dones,
                         actor_obs=self.observations(batch.obs))
        return Batch(self.observations(batch.obs), batch.actions, batch.rewards, self.observations(batch.next_obs),
                     batch.dones)
