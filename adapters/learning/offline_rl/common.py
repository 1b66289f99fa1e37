"""What IQL, CQL and TD3+BC share: configs, action bounds, the replay buffer,
observation normalisation, target updates, seeding, checkpoints and the agent
base class.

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
import math
import random
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal, Mapping

import numpy as np
import torch
from torch import nn

from adapters.learning.action_frames import actions_in_frame
from adapters.learning.offline_rl.encoders import ENCODERS, make_encoder
from splc_domain.control.action_frame import ACTION_FRAMES, GOAL_FRAME_HALF_RANGE, goal_to_world

Kinematics = Literal["holonomic", "unicycle"]
CHECKPOINT_FORMAT = "splc-offline-rl/1"


# ============================================================================
# Configs
# ============================================================================
@dataclass
class OfflineRLConfig:
    """Settings every algorithm shares. Defaults: the reference IQL / CORL."""

    # -- problem --
    obs_dim: int = 78                      # 6 pedestrians x 13 features
    action_dim: int = 2
    kinematics: Kinematics = "holonomic"   # holonomic (vx, vy) in [-1,1]^2; unicycle v in [0,1], omega in [-1,1]
    action_frame: Literal["world", "goal"] = "goal"  # holonomic: learn (vx, vy) in the observation's goal frame
    #                                        (rotated back on acting; splc_domain.control.action_frame) or, as the
    #                                        reference, in the world frame. Unicycle (v, omega) is frame-free.
    # -- networks --
    encoder: Literal["attention", "deepsets", "mlp"] = "attention"  # reference ST encoder, per-pedestrian
    #                                        MLP + mean (DeepSets), or CORL's plain MLP on the raw state
    num_peds: int = 6                      # attention encoder: rows of the observation
    ped_features: int = 13                 # attention encoder: features per row
    enc_width: int = 128                   # attention encoder: token width
    enc_heads: int = 4
    enc_ffn: int = 512                     # attention encoder: feed-forward inner width
    set_width: int = 128                   # deepsets encoder: per-pedestrian MLP width
    set_layers: int = 2                    # deepsets encoder: per-pedestrian MLP layers
    mlp_enc_layers: int = 0                # mlp encoder: trunk layers before the heads; 0 = identity (CORL MLPs exactly)
    mlp_enc_hidden: int = 256
    hidden: int = 256                      # head width
    shared_critic_encoder: bool = True     # twin Q heads on one encoder (reference IQL) or one encoder each
    # -- learning --
    gamma: float = 0.99
    tau: float = 0.005                     # Polyak rate of target networks
    batch_size: int = 256
    max_steps: int = 100_000               # length of the run; the cosine schedules span it
    reward_scale: float = 1.0              # r <- r*scale + bias inside update (CORL's modify_reward knobs)
    reward_bias: float = 0.0
    # -- data --
    normalize_obs: bool = False            # z-score observations (CORL default on; the reference uses none)
    obs_std_eps: float = 1e-3              # added to the std, as CORL
    timeouts_as_terminal: bool = True      # reference: done = terminals, timeouts included
    # -- runtime --
    seed: int = 0
    device: str = "cpu"
    fused_adam: bool = True                # one fused Adam kernel per optimizer (same maths, fewer launches)

    def __post_init__(self) -> None:
        if self.kinematics not in ("holonomic", "unicycle"):
            raise ValueError(f"kinematics must be holonomic or unicycle, got {self.kinematics!r}")
        if self.encoder not in ENCODERS:
            raise ValueError(f"encoder must be one of {ENCODERS}, got {self.encoder!r}")
        if self.action_frame not in ACTION_FRAMES:
            raise ValueError(f"action_frame must be one of {ACTION_FRAMES}, got {self.action_frame!r}")
        if self.action_dim != 2:
            raise ValueError("both kinematics have 2-dimensional actions")

    @property
    def goal_frame(self) -> bool:
        """Whether actions are learned in the goal frame (holonomic only: (v, omega) needs no rotation)."""
        return self.action_frame == "goal" and self.kinematics == "holonomic"


@dataclass
class IQLConfig(OfflineRLConfig):
    """Implicit Q-Learning (CORL iql.py / reference crowd_nav/offline/iql.py)."""

    expectile: float = 0.7                 # CORL iql_tau: V regresses to this expectile of Q_target
    beta: float = 3.0                      # inverse temperature of the advantage weights
    exp_adv_max: float = 100.0             # clip of exp(beta * A)
    actor_lr: float = 3e-4
    qf_lr: float = 3e-4
    vf_lr: float = 3e-4
    actor_cosine: bool = True              # CosineAnnealingLR(actor, T_max=max_steps)
    hidden_layers: int = 2
    log_std_min: float = -20.0
    log_std_max: float = 2.0


@dataclass
class CQLConfig(OfflineRLConfig):
    """Conservative Q-Learning on SAC (CORL cql.py TrainConfig)."""

    shared_critic_encoder: bool = False    # CORL has two independent critics
    policy_lr: float = 3e-5
    qf_lr: float = 3e-4
    alpha_multiplier: float = 1.0
    use_automatic_entropy_tuning: bool = True  # SAC alpha, its Adam at policy_lr as CORL
    target_entropy: float | None = None    # None: -action_dim
    backup_entropy: bool = False
    target_update_period: int = 1
    cql_n_actions: int = 10
    cql_importance_sample: bool = True
    cql_lagrange: bool = False
    cql_target_action_gap: float = -1.0
    cql_temp: float = 1.0
    cql_alpha: float = 10.0                # CORL TrainConfig and MuJoCo yaml value (ContinuousCQL's own default is 5)
    cql_max_target_backup: bool = False
    cql_clip_diff_min: float = -math.inf
    cql_clip_diff_max: float = math.inf
    orthogonal_init: bool = True           # critic heads (encoders keep their own init)
    q_hidden_layers: int = 3
    actor_hidden_layers: int = 3
    bc_steps: int = 0                      # first steps with a behaviour-cloning actor loss
    log_std_multiplier: float = 1.0
    log_std_offset: float = -1.0
    # reward_scale/bias stay 1/0 (inherited): CORL's dataclass declares them twice so its
    # effective defaults are the AntMaze 5/-1; the MuJoCo yaml sets 1/0.


@dataclass
class TD3BCConfig(OfflineRLConfig):
    """TD3+BC (CORL td3_bc.py)."""

    shared_critic_encoder: bool = False    # CORL has two independent critics
    alpha: float = 2.5                     # lambda = alpha / mean|Q(s, pi(s))|
    policy_noise: float = 0.2              # target smoothing noise, in units of the half-range (CORL: x max_action)
    noise_clip: float = 0.5
    policy_freq: int = 2
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    hidden_layers: int = 2


CONFIGS: dict[str, type[OfflineRLConfig]] = {"iql": IQLConfig, "cql": CQLConfig, "td3bc": TD3BCConfig}


# ============================================================================
# Action bounds
# ============================================================================
def action_bounds(kinematics: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) per action dimension for the robot's kinematics."""
    if kinematics == "holonomic":
        return np.array([-1.0, -1.0], np.float32), np.array([1.0, 1.0], np.float32)
    if kinematics == "unicycle":
        return np.array([0.0, -1.0], np.float32), np.array([1.0, 1.0], np.float32)
    raise ValueError(f"unknown kinematics {kinematics!r}")


class ActionSpace:
    """Affine map between the robot's box and [-1, 1]^A (a tanh output's range).

    Written as centre + half-width * y so that the holonomic box, already
    [-1, 1]^2, maps exactly to itself (bit for bit). ``goal_frame`` widens the
    holonomic box to +-sqrt(2): every world action, rotated into the goal frame,
    lies inside it.
    """

    def __init__(self, kinematics: Kinematics, device: torch.device | str = "cpu", goal_frame: bool = False) -> None:
        low, high = action_bounds(kinematics)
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


def dataset_actions(arrays: Mapping[str, np.ndarray], cfg: "OfflineRLConfig") -> np.ndarray:
    """The dataset's actions in the frame the agent learns in (goal frame: rotated by -bearing per row)."""
    return actions_in_frame(arrays, "goal" if cfg.goal_frame else "world")


# ============================================================================
# Data: batches and the replay buffer
# ============================================================================
@dataclass
class Batch:
    """One minibatch in dataset units; rewards and dones are (B,) float."""

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    dones: torch.Tensor

    def to(self, device: torch.device | str) -> "Batch":
        return Batch(*(t.to(device) for t in (self.obs, self.actions, self.rewards, self.next_obs, self.dones)))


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


# ============================================================================
# Observation normalisation
# ============================================================================
class ObsNormalizer(nn.Module):
    """(obs - mean) / std with the statistics kept as buffers (so they are in every checkpoint)."""

    def __init__(self, obs_dim: int, enabled: bool) -> None:
        super().__init__()
        self.enabled = enabled
        self.register_buffer("mean", torch.zeros(obs_dim))
        self.register_buffer("std", torch.ones(obs_dim))

    def fit(self, observations: np.ndarray, eps: float = 1e-3, chunk: int = 65536) -> None:
        """Dataset mean and std (+eps), accumulated in float64 chunks so a memory map is read once."""
        n = observations.shape[0]
        s = np.zeros(observations.shape[1]); s2 = np.zeros(observations.shape[1])
        for i in range(0, n, chunk):
            x = np.asarray(observations[i:i + chunk], dtype=np.float64)
            s += x.sum(0); s2 += (x * x).sum(0)
        mean = s / n
        std = np.sqrt(np.maximum(s2 / n - mean ** 2, 0.0)) + eps
        self.mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.std.copy_(torch.as_tensor(std, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.mean) / self.std if self.enabled else obs


# ============================================================================
# Small utilities
# ============================================================================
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


# ============================================================================
# Agent base class
# ============================================================================
class OfflineAgent:
    """Shared plumbing of the three agents (not a torch Module: it owns several).

    Subclasses build their networks in ``__init__`` inside ``self._init_rng()``,
    list what a checkpoint must hold in ``self._parts`` and implement
    ``update`` and ``_act_unit``.
    """

    algo: str = ""
    config_cls: type[OfflineRLConfig] = OfflineRLConfig

    def __init__(self, cfg: OfflineRLConfig) -> None:
        if not isinstance(cfg, self.config_cls):
            raise TypeError(f"{type(self).__name__} needs a {self.config_cls.__name__}, got {type(cfg).__name__}")
        self.cfg = cfg
        self.device = torch.device(cfg.device)
        self.space = ActionSpace(cfg.kinematics, self.device, cfg.goal_frame)
        self.normalizer = ObsNormalizer(cfg.obs_dim, cfg.normalize_obs).to(self.device)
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
            low, high = action_bounds(self.cfg.kinematics)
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


# ============================================================================
# Checkpoints
# ============================================================================
def save_checkpoint(path: str | Path, agent: OfflineAgent, extra: Mapping[str, Any] | None = None) -> Path:
    """One file with the algorithm, its config and every state (networks, targets, optimisers, stats)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"format": CHECKPOINT_FORMAT, "algo": agent.algo, "config": asdict(agent.cfg),
                "state": agent.state_dict(), "extra": dict(extra or {})}, out)
    return out


def load_checkpoint(path: str | Path, device: str | None = None) -> OfflineAgent:
    """Rebuild the agent a checkpoint was saved from; ``device`` overrides the saved one."""
    from adapters.learning.offline_rl.train import make_agent  # late: train imports the algorithms, which import us

    blob = torch.load(Path(path), map_location=device or "cpu", weights_only=True)
    if blob.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: format {blob.get('format')!r}, expected {CHECKPOINT_FORMAT!r}")
    config = dict(blob["config"])
    config.setdefault("action_frame", "world")  # checkpoints from before the option acted in the world frame
    if device is not None:
        config["device"] = device
    cfg = CONFIGS[blob["algo"]](**config)
    agent = make_agent(blob["algo"], cfg)
    agent.load_state_dict(blob["state"])
    return agent


def checkpoint_extra(path: str | Path) -> dict[str, Any]:
    """The ``extra`` mapping stored with a checkpoint (e.g. training step, dataset id)."""
    return dict(torch.load(Path(path), map_location="cpu", weights_only=True).get("extra", {}))


__all__ = [
    "ActionSpace", "Batch", "dataset_actions", "CONFIGS", "CQLConfig", "IQLConfig", "Kinematics", "ObsNormalizer", "OfflineAgent",
    "OfflineRLConfig", "ReplayBuffer", "TD3BCConfig", "action_bounds", "checkpoint_extra", "dones_from",
    "load_checkpoint", "make_adam", "optimizer_step", "save_checkpoint", "set_seed", "soft_update", "tensor_stats", "with_device",
]
