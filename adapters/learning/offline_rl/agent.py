"""What IQL, CQL and TD3+BC share: the agent base class, the action space,
observation normalisation, target updates and seeding.

Conventions used by every agent
-------------------------------
* ``update(batch)`` takes a ``Batch`` in *dataset units*: raw observations
  and actions in the robot's bounds. The agent normalises observations (if
  configured) and maps actions to [-1, 1]^A itself, so callers never need to
  know about either.
* Networks live in the normalised action space; ``act()`` maps back to the
  robot's bounds and clamps (the reference clamps the actor mean to [-1, 1]).
* Randomness inside an update (policy samples, target noise, CQL's uniform
  actions) comes from the agent's own ``torch.Generator``; network init runs
  under a forked global RNG seeded from ``cfg.seed``. Training is therefore
  reproducible whatever else in the process touches torch's global RNG.
"""
from __future__ import annotations

import dataclasses
import random
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from torch import nn

from adapters.learning.offline_rl.buffer import Batch
from adapters.learning.offline_rl.config import Kinematics, OfflineRLConfig, action_bounds
from adapters.learning.offline_rl.encoders import make_encoder
from splc_domain.control.action_frame import GOAL_FRAME_HALF_RANGE, goal_to_world
from splc_domain.control.observation import FEATURES, PED_RADIUS_FEATURE
from splc_domain.crowd.config import DEFAULT_PROFILE


class ActionSpace:
    """Affine map between the robot's box and [-1, 1]^A (a tanh output's range).

    Written as centre + half-width * y so that the holonomic box, already
    [-1, 1]^2, maps exactly to itself (bit for bit). ``goal_frame`` widens the
    holonomic box to +-sqrt(2): every world action, rotated into the goal frame,
    lies inside it.
    """

    def __init__(self, kinematics: Kinematics, device: torch.device | str = "cpu", goal_frame: bool = False,
                 world_profile: str = DEFAULT_PROFILE) -> None:
        low, high = action_bounds(kinematics, world_profile)
        if goal_frame and kinematics == "holonomic":
            low, high = (low * GOAL_FRAME_HALF_RANGE).astype(np.float32), (high * GOAL_FRAME_HALF_RANGE).astype(np.float32)
        self.kinematics = kinematics
        self.low_np, self.high_np = low, high
        self.low = torch.as_tensor(low, device=device)
        self.high = torch.as_tensor(high, device=device)
        self.centre = (self.high + self.low) / 2
        self.half = (self.high - self.low) / 2

    def to_unit(self, a: torch.Tensor) -> torch.Tensor:
        return (a - self.centre) / self.half

    def from_unit(self, y: torch.Tensor) -> torch.Tensor:
        return torch.clamp(self.centre + self.half * y, self.low, self.high)


class ObsNormalizer(nn.Module):
    """(obs - mean) / std with the statistics kept as buffers (so they are in every checkpoint).

    The observation is ``obs_dim // feat`` rows of ``feat`` features, one per pedestrian, and the
    statistics are per feature over every present row of every observation, tiled back to each row:
    every row is scaled alike, so the set encoders still see a set (per flat dimension, as CORL does on
    its flat states, row k of one observation would be scaled unlike row k of another that lists the
    same pedestrians in another order). A row is present when its radius feature is positive
    (``PED_RADIUS_FEATURE``); absent rows (zeros) stay out of the statistics, and the radius itself is
    left as it is (mean 0, std 1): the encoders read it to tell present rows from absent ones, and
    z-scoring a radius that is the same for every pedestrian would make it 0, so every row absent.
    """

    def __init__(self, obs_dim: int, enabled: bool, feat: int = FEATURES) -> None:
        super().__init__()
        if obs_dim % feat:
            raise ValueError(f"obs_dim {obs_dim} is not a whole number of {feat}-feature rows")
        self.enabled, self.feat = enabled, feat
        self.register_buffer("mean", torch.zeros(obs_dim))
        self.register_buffer("std", torch.ones(obs_dim))

    def fit(self, observations: np.ndarray, eps: float = 1e-3, chunk: int = 65536) -> None:
        """Mean and std (+eps) per feature over the present rows, accumulated in float64 chunks so a memory map is
        read once."""
        n, dim = observations.shape
        f = self.feat
        s = np.zeros(f); s2 = np.zeros(f); count = 0
        for i in range(0, n, chunk):
            rows = np.asarray(observations[i:i + chunk], dtype=np.float64).reshape(-1, f)
            rows = rows[rows[:, PED_RADIUS_FEATURE] > 0]
            s += rows.sum(0); s2 += (rows * rows).sum(0); count += rows.shape[0]
        if count == 0:
            raise ValueError("no observation has a present pedestrian row to normalise by")
        mean = s / count
        std = np.sqrt(np.maximum(s2 / count - mean ** 2, 0.0)) + eps
        mean[PED_RADIUS_FEATURE], std[PED_RADIUS_FEATURE] = 0.0, 1.0
        self.mean.copy_(torch.as_tensor(np.tile(mean, dim // f), dtype=torch.float32))
        self.std.copy_(torch.as_tensor(np.tile(std, dim // f), dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.mean) / self.std if self.enabled else obs


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """target <- (1 - tau) target + tau source, as one fused lerp over all parameters."""
    t = [p for p in target.parameters()]
    s = [p for p in source.parameters()]
    if hasattr(torch, "_foreach_lerp_"):
        torch._foreach_lerp_(t, s, tau)
    else:  # pragma: no cover - very old torch
        for a, b in zip(t, s):
            a.lerp_(b, tau)


def with_device(cfg: OfflineRLConfig, device: str | None) -> OfflineRLConfig:
    """cfg with ``device`` replaced when one is given (the agents' ``device=`` argument)."""
    return cfg if device is None else dataclasses.replace(cfg, device=device)


def set_seed(seed: int) -> None:
    """Seed python, numpy's global RNG and torch (the agents also keep their own generators)."""
    random.seed(seed)
    np.random.seed(seed % (2 ** 32))
    torch.manual_seed(seed)


def make_adam(params: Iterator[nn.Parameter] | list[nn.Parameter], lr: float, fused: bool) -> torch.optim.Adam:
    return torch.optim.Adam(list(params), lr=lr, fused=fused or None)


def optimizer_step(opt: torch.optim.Optimizer, loss: torch.Tensor) -> None:
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def tensor_stats(values: dict[str, torch.Tensor]) -> dict[str, float]:
    """Many scalar tensors to floats with one device sync instead of one per value."""
    if not values:
        return {}
    flat = torch.stack([v.detach().float().reshape(()) for v in values.values()]).tolist()
    return dict(zip(values.keys(), flat))


class OfflineAgent:
    """Shared plumbing of the three agents (not a torch Module: it owns several).

    Subclasses build their networks in ``__init__`` inside ``self._init_rng()``,
    list what a checkpoint must hold in ``self._parts`` and implement
    ``update`` and ``_act_unit``.
    """

    algo: str = ""
    config_cls: type[OfflineRLConfig] = OfflineRLConfig
    q_stat: str = ""
    """The key of ``update``'s statistics that holds the critic's mean Q on the batch (``train`` checks it against
    ``q_value_bound``)."""

    def __init__(self, cfg: OfflineRLConfig) -> None:
        if not isinstance(cfg, self.config_cls):
            raise TypeError(f"{type(self).__name__} needs a {self.config_cls.__name__}, got {type(cfg).__name__}")
        self.cfg = cfg
        self.device = torch.device(cfg.device)
        self.space = ActionSpace(cfg.kinematics, self.device, cfg.goal_frame, cfg.world_profile)
        self.normalizer = ObsNormalizer(cfg.obs_dim, cfg.normalize_obs, cfg.ped_features).to(self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(int(cfg.seed) + 1)
        self.total_it = 0
        self._parts: dict[str, Any] = {"normalizer": self.normalizer}

    # -- construction helpers --
    @contextmanager
    def _init_rng(self) -> Iterator[None]:
        """Network init from cfg.seed without disturbing the caller's global RNG."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(self.cfg.seed))
            yield

    def _encoder(self) -> nn.Module:
        c = self.cfg
        return make_encoder(c.encoder, c.obs_dim, num_peds=c.num_peds, feat=c.ped_features, width=c.enc_width,
                            heads=c.enc_heads, ffn=c.enc_ffn, mlp_hidden=c.mlp_enc_hidden, mlp_layers=c.mlp_enc_layers,
                            set_width=c.set_width, set_layers=c.set_layers)

    def _adam(self, module: nn.Module, lr: float) -> torch.optim.Adam:
        return make_adam(module.parameters(), lr, self.cfg.fused_adam)

    # -- data --
    def set_obs_stats(self, observations: np.ndarray) -> None:
        """Fit the normaliser on the dataset (only used when cfg.normalize_obs)."""
        self.normalizer.fit(observations, self.cfg.obs_std_eps)

    def _prep(self, batch: Batch) -> tuple[torch.Tensor, ...]:
        """Dataset units -> what the networks see: normalised obs, unit actions, scaled rewards."""
        c = self.cfg
        rewards = batch.rewards if (c.reward_scale == 1.0 and c.reward_bias == 0.0) \
            else batch.rewards * c.reward_scale + c.reward_bias
        return (self.normalizer(batch.obs), self.space.to_unit(batch.actions), rewards,
                self.normalizer(batch.next_obs), batch.dones)

    def _actor_obs(self, batch: Batch, obs: torch.Tensor) -> torch.Tensor:
        """What the actor reads: the batch's ``actor_obs`` (normalised) when it has one, else ``obs``."""
        return obs if batch.actor_obs is None else self.normalizer(batch.actor_obs)

    # -- acting --
    def update(self, batch: Batch) -> dict[str, float]:
        raise NotImplementedError

    def _act_unit(self, obs: torch.Tensor, deterministic: bool) -> torch.Tensor:
        raise NotImplementedError

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = True, bearing: np.ndarray | float | None = None) -> np.ndarray:
        """World-frame action(s) in the robot's bounds for one observation (obs_dim,) or a batch (B, obs_dim).

        ``bearing``: the goal's bearing from the robot, rad, per row (see
        ``splc_domain.control.action_frame.goal_bearing``); required when the
        policy acts in the goal frame, since the observation does not hold it.
        """
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32), device=self.device)
        single = x.dim() == 1
        if single:
            x = x.unsqueeze(0)
        a = self.space.from_unit(self._act_unit(self.normalizer(x), deterministic))
        out = a.cpu().numpy()
        if self.cfg.goal_frame:
            if bearing is None:
                raise ValueError("this policy acts in the goal frame: act() needs the goal's bearing "
                                 "(splc_domain.control.action_frame.goal_bearing(robot_xy, goal_xy))")
            low, high = action_bounds(self.cfg.kinematics, self.cfg.world_profile)
            out = np.clip(goal_to_world(out, bearing), low, high).astype(np.float32)
        return out[0] if single else out

    # -- state --
    def state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = {name: part.state_dict() for name, part in self._parts.items()}
        state["total_it"] = self.total_it
        state["generator"] = self.generator.get_state()
        state["generator_device"] = self.device.type  # CPU and CUDA generator states are not interchangeable
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        for name, part in self._parts.items():
            part.load_state_dict(state[name])
        self.total_it = int(state["total_it"])
        if "generator" in state and state.get("generator_device", "cpu") == self.device.type:
            self.generator.set_state(state["generator"].cpu())
