"""Training a reward model on preference queries: the Bradley-Terry loss of SPLC eq. (7)-(8).

    model, report = train_reward(RewardTrainConfig(), queries, progress=print)
    save_reward_model("reward.pt", model, cfg, report)
    model, cfg, report = load_reward_model("reward.pt")

Loss per query: logits [S(sigma0), S(sigma1)], loss = -(y0 log softmax_0 + y1 log softmax_1),
the soft cross-entropy of eq. (8); the minibatch loss is its (weighted) mean.

Ensembles: every member has its own AdamW and its own minibatch stream (an independent
shuffle of the training queries per epoch, from its own seeded generator). The reference
puts all members on one Adam and sums their losses; Adam is elementwise and the members
share no parameters, so that is the same update as one optimizer per member; separate
optimizers just keep each member's state self-contained.

Reproducibility: the split, the shuffles and mixup draw from numpy Generators spawned from
``seed``; weights and dropout draw from torch's RNG seeded with ``seed`` inside a forked RNG
state (the caller's global RNG is left as it was), with deterministic algorithms on. Two CPU
runs with the same config and data give bit-identical parameters, and so does a run interrupted
and continued from a resume point (``train_reward(..., resume=path)``, ``reward_resume``).
"""
from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch import Tensor, nn

from adapters.learning import reward_resume
from adapters.learning.reward_models import (AGGREGATIONS, Ensemble, MLPReward, PreferenceTransformer, architecture,
                                             build_model, softmax_ce)
from adapters.learning.stop import TrainingStopped
from splc_domain.learning.batches import MinibatchStream
from splc_domain.learning.queries import PreferenceQueries, as_queries, split_indices

FORMAT = "splc-reward-model/1"
SELECTIONS = ("validation", "auc", "last")

Progress = Callable[[int, float, float], None]


@dataclass(frozen=True)
class RewardTrainConfig:
    """Reward-model training settings. Defaults are SPLC's Table II (the paper), not the
    reference code; ``reference()``, ``hpr()`` and ``rpr()`` give the other recipes."""

    model: Literal["pt", "mlp"] = "pt"
    """"pt": Preference Transformer (SPLC); "mlp": Markovian MLP reward (HPR, RPR)."""
    ensemble: int = 3
    """Members, trained independently, predictions averaged. 3 as in the reference; on a
    2-core CPU each member costs one full training run (see services/bench/reward_bench.py). Jobs (``splc reward
    train``, the pipeline) do not use this default: they run the reward learner's ``ensemble`` (1),
    which ``RewardLearnerConfig.train_config`` passes for every recipe."""
    optimizer: Literal["adamw", "adam"] = "adamw"
    """AdamW (Table II). "adam" = plain Adam, the reference's choice (weight_decay ignored)."""
    lr: float = 1e-4
    """Constant learning rate (Table II gives no schedule)."""
    weight_decay: float = 1e-4
    """AdamW decoupled weight decay (Table II)."""
    batch_size: int = 256
    """Queries per minibatch (Table II); capped at the number of training queries."""
    steps: int = 10_000
    """Gradient steps per member (Table II: 1e4)."""
    embed_dim: int = 256
    """PT width d (Table II)."""
    heads: int = 4
    """PT attention heads in the encoder (Table II)."""
    layers: int = 1
    """PT encoder layers (Table II)."""
    dropout: float = 0.1
    """PT dropout in the encoder layers (Table II)."""
    max_len: int = 100
    """PT maximum window length, the timestep table size (Table II "max trajectory segments length")."""
    aggregation: Literal["weighted_sum", "mean_tanh"] = "weighted_sum"
    """PT segment score: sum_t w_t r_t (paper eq. 7) or mean_t tanh(w_t r_t) (reference code)."""
    mlp_hidden: int = 256
    """MLP hidden width (HPR/RPR: 256)."""
    mlp_layers: int = 3
    """MLP hidden layers (HPR/RPR: 3)."""
    heldout_fraction: float = 0.1
    """Queries held out (seeded split) for the report's held-out loss and accuracy."""
    seed: int = 0
    """Seeds the split, shuffles, mixup draws, initial weights and dropout."""
    device: str = "cpu"
    """Torch device: "cpu" or "cuda" (bit-reproducibility is promised on CPU only)."""
    mixup: bool = False
    """RPR (MCP, Heo et al.): per member and minibatch one lambda ~ Beta(alpha, alpha) and one
    permutation; both segments' obs and actions and the labels are mixed; the loss is taken on
    the original and the mixed minibatch concatenated (MCP's original_concat)."""
    mixup_alpha: float = 8.0
    """Beta(alpha, alpha) for mixup. 8 is MCP's config default (its DMControl runs); MCP's
    MetaWorld scripts use 0.5. Nothing tunes it for crowd navigation, so the default stays MCP's."""
    neutral: Literal["keep", "zero_weight"] = "keep"
    """"keep": every query counts (the paper's eq. 8). "zero_weight": the reference's weight 0
    for y0 exactly 0.5; those rows stay in the mean's denominator, as in the reference."""
    early_stop_accuracy: float | None = None
    """Stop when a log interval's mean training accuracy exceeds this (reference: 0.968). None: never."""
    permute_peds: bool = False
    """Augmentation: in every minibatch, shuffle the order of the pedestrian rows of each segment (one
    permutation per segment, the same at all its steps). The joint state is a set of pedestrians whose
    row order carries no meaning, and no label depends on it; the model sees each query under new orders."""
    ped_features: int = 13
    """Features per pedestrian row of the observation (``permute_peds`` cuts obs_dim into rows of this size)."""
    action_frame: Literal["world", "goal"] = "world"
    """Frame of the actions the model reads (``splc_domain.control.action_frame.actions_in_frame``): "world", the stored
    velocities, or "goal", rotated into the observation's frame. Training does not convert: the caller
    gives queries in this frame, and relabelling converts the dataset's actions the same way."""
    validation_fraction: float = 0.0
    """Share of the *training* queries set aside to score the model: every ``log_every`` steps the ensemble
    is scored on them (logged), and with ``selection`` "validation" the state with the best validation accuracy
    (ties: lower loss) is kept. The held-out split is never used for any choice."""
    selection: Literal["validation", "auc", "last"] = "last"
    """Which logged state is kept. "last": the last state (Table II gives no selection; the reward-selection study,
    docs/experiments.md, "Which reward state to keep", found it gave the best policy); "validation": the best
    validation accuracy (ties: lower loss), when there is a validation split (``validation_fraction``), else the last
    state; "auc": the best label-free score that ``train_reward``'s ``label_free`` gives (the collision-vs-goal AUC on
    the dataset's episodes, ``adapters.learning.reward_selection``; ties: the earlier)."""
    patience: int | None = None
    """With a selection score (a validation split, or ``selection`` "auc"): stop once this many log steps in a row
    have not improved on the kept state (``steps`` stays the cap). None: train all ``steps`` (the reward learner's 0,
    converted in its ``train_config``)."""
    log_every: int = 100
    """Steps between ``progress`` calls (and history entries); the last step is always logged."""
    eval_batch: int = 1024
    """Queries per forward pass when evaluating the train and held-out sets."""
    num_threads: int | None = None
    """torch.set_num_threads for the run (restored afterwards); None leaves torch's setting."""

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> None:
            raise ValueError(f"RewardTrainConfig.{name}: {why} (got {getattr(self, name)!r})")
        if self.model not in ("pt", "mlp"):
            bad("model", 'must be "pt" or "mlp"')
        if self.optimizer not in ("adamw", "adam"):
            bad("optimizer", 'must be "adamw" or "adam"')
        if self.aggregation not in AGGREGATIONS:
            bad("aggregation", f"must be one of {AGGREGATIONS}")
        if self.action_frame not in ("world", "goal"):
            bad("action_frame", 'must be "world" or "goal"')
        if self.neutral not in ("keep", "zero_weight"):
            bad("neutral", 'must be "keep" or "zero_weight"')
        for name in ("ensemble", "batch_size", "steps", "embed_dim", "heads", "layers", "max_len",
                     "mlp_hidden", "mlp_layers", "log_every", "eval_batch"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                bad(name, "must be an integer >= 1")
        if not self.lr > 0:
            bad("lr", "must be > 0")
        if not self.weight_decay >= 0:
            bad("weight_decay", "must be >= 0")
        if not 0 <= self.dropout < 1:
            bad("dropout", "must be in [0, 1)")
        if not 0 <= self.heldout_fraction < 1:
            bad("heldout_fraction", "must be in [0, 1)")
        if not 0 <= self.validation_fraction < 1:
            bad("validation_fraction", "must be in [0, 1)")
        if not isinstance(self.ped_features, int) or self.ped_features < 1:
            bad("ped_features", "must be an integer >= 1")
        if not self.mixup_alpha > 0:
            bad("mixup_alpha", "must be > 0")
        if self.embed_dim % self.heads:
            bad("embed_dim", f"must be divisible by heads={self.heads}")
        if self.early_stop_accuracy is not None and not 0 < self.early_stop_accuracy <= 1:
            bad("early_stop_accuracy", "must be in (0, 1] or None")
        if self.patience is not None and (not isinstance(self.patience, int) or self.patience < 1):
            bad("patience", "must be an integer >= 1 or None")
        if self.selection not in SELECTIONS:
            bad("selection", f"must be one of {SELECTIONS}")
        if self.patience is not None and not self.selects:
            bad("patience", 'needs a selection score (validation_fraction > 0 with selection "validation", or "auc")')
        if self.num_threads is not None and self.num_threads < 1:
            bad("num_threads", "must be >= 1 or None")

    @property
    def selects(self) -> bool:
        """Whether a score picks the kept state (else the last one is kept)."""
        return self.selection == "auc" or (self.selection == "validation" and self.validation_fraction > 0)

    @classmethod
    def paper(cls, **overrides: Any) -> "RewardTrainConfig":
        """SPLC Table II (the defaults)."""
        return cls(**overrides)

    @classmethod
    def reference(cls, n_queries: int = 200, **overrides: Any) -> "RewardTrainConfig":
        """The reference code: ensemble 3 on Adam lr 5e-5, batch 64, 10 epochs, mean_tanh,
        weight 0 for y = 0.5, early stop at 0.968, no held-out split."""
        steps = 10 * math.ceil(n_queries / 64)
        base = dict(model="pt", ensemble=3, optimizer="adam", lr=5e-5, weight_decay=0.0, batch_size=64, steps=steps,
                    aggregation="mean_tanh", neutral="zero_weight", early_stop_accuracy=0.968, heldout_fraction=0.0,
                    log_every=max(1, math.ceil(n_queries / 64)))
        return cls(**{**base, **overrides})

    @classmethod
    def hpr(cls, **overrides: Any) -> "RewardTrainConfig":
        """HPR (NaviSTAR/PEBBLE-style): MLP 3x256, ensemble 3, Adam lr 3e-4."""
        return cls(**{**dict(model="mlp", ensemble=3, optimizer="adam", lr=3e-4, weight_decay=0.0), **overrides})

    @classmethod
    def rpr(cls, **overrides: Any) -> "RewardTrainConfig":
        """RPR (MCP): HPR's model and optimiser plus mixup."""
        return cls.hpr(**{**dict(mixup=True), **overrides})

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "RewardTrainConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown RewardTrainConfig fields {unknown}")
        return cls(**{"action_frame": "world", **dict(data)})  # files from before the field read world-frame actions


# -- helpers ------------------------------------------------------------------------------
def build_reward_model(cfg: RewardTrainConfig, obs_dim: int, act_dim: int) -> Ensemble:
    """The (untrained) ensemble the config describes; uses torch's global RNG for init."""
    def member() -> nn.Module:
        if cfg.model == "pt":
            return PreferenceTransformer(obs_dim, act_dim, embed_dim=cfg.embed_dim, heads=cfg.heads,
                                         layers=cfg.layers, dropout=cfg.dropout, max_len=cfg.max_len,
                                         aggregation=cfg.aggregation)
        return MLPReward(obs_dim, act_dim, hidden=cfg.mlp_hidden, layers=cfg.mlp_layers)
    return Ensemble([member() for _ in range(cfg.ensemble)])


@contextlib.contextmanager
def _reproducible(seed: int, device: torch.device, threads: int | None) -> Iterator[None]:
    """Seeded torch RNG, deterministic kernels and thread count, all restored on exit."""
    devices = [device.index if device.index is not None else torch.cuda.current_device()] if device.type == "cuda" else []
    was_det = torch.are_deterministic_algorithms_enabled()
    was_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    was_threads = torch.get_num_threads()
    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(seed)
        # warn_only: on CUDA some kernels (and cuBLAS without CUBLAS_WORKSPACE_CONFIG) have
        # no deterministic variant; CPU training uses none of those.
        torch.use_deterministic_algorithms(True, warn_only=True)
        if threads is not None:
            torch.set_num_threads(threads)
        try:
            yield
        finally:
            torch.use_deterministic_algorithms(was_det, warn_only=was_warn)
            torch.set_num_threads(was_threads)


def query_tensors(q: PreferenceQueries, device: torch.device) -> dict[str, Tensor]:
    """The queries as tensors on ``device`` (the fields a training step and an evaluation read)."""
    t = {k: torch.as_tensor(getattr(q, k), device=device) for k in ("obs0", "obs1", "act0", "act1", "timesteps", "y")}
    if q.mask is not None:
        t["mask"] = torch.as_tensor(q.mask, device=device)
    return t


def _arrays(q: PreferenceQueries) -> dict[str, np.ndarray]:
    return {k: getattr(q, k) for k in ("obs0", "obs1", "act0", "act1", "timesteps", "y", "mask") if getattr(q, k) is not None}


def segment_scores(model: nn.Module, b: Mapping[str, Tensor]) -> tuple[Tensor, Tensor]:
    """Both segments in one forward pass: (S0, S1), each (B,)."""
    mask = b.get("mask")
    both = model(torch.cat([b["obs0"], b["obs1"]]), torch.cat([b["act0"], b["act1"]]),
                 torch.cat([b["timesteps"], b["timesteps"]]), None if mask is None else torch.cat([mask, mask]))[0]
    return both.chunk(2)


def _accuracy(s0: Tensor, s1: Tensor, y: Tensor) -> tuple[int, int]:
    """(correct, counted) over pairs with y0 != y1: argmax of scores vs argmax of label."""
    counted = (y[:, 0] - y[:, 1]).abs() > 1e-6
    pred_one = s1 > s0
    correct = (pred_one == (y[:, 1] > y[:, 0])) & counted
    return int(correct.sum()), int(counted.sum())


def preference_loss(s0: Tensor, s1: Tensor, y: Tensor, weight: Tensor | None = None) -> Tensor:
    """Scalar minibatch loss: mean over queries of weight * eq. (8). Zero-weight rows stay in
    the denominator (the reference's convention for its y = 0.5 rows)."""
    ce = softmax_ce(s0, s1, y)
    return (ce if weight is None else weight * ce).mean()


def permute_rows(obs: Tensor, features: int, rng: np.random.Generator) -> Tensor:
    """(B, L, n*features) with each segment's n pedestrian rows in a random order, the same at all L steps."""
    b, length, dim = obs.shape
    n = dim // features
    order = torch.as_tensor(np.argsort(rng.random((b, n)), axis=1), device=obs.device)
    index = order[:, None, :, None].expand(b, length, n, features)
    return obs.view(b, length, n, features).gather(2, index).reshape(b, length, dim)


def _mix(b: dict[str, Tensor], lam: float, perm: Tensor) -> dict[str, Tensor]:
    """MCP mixup of a minibatch with its permutation; timesteps stay the original's."""
    out = {k: lam * b[k] + (1.0 - lam) * b[k][perm] for k in ("obs0", "obs1", "act0", "act1", "y", "weight")}
    out["timesteps"] = b["timesteps"]
    if "mask" in b:
        out["mask"] = b["mask"] & b["mask"][perm]
    return out


@torch.inference_mode()
def evaluate_reward(model: nn.Module, queries: PreferenceQueries | Mapping[str, np.ndarray], batch: int = 1024,
                    device: str | torch.device = "cpu") -> dict[str, Any]:
    """Eq. (8) loss (every query, unweighted) and accuracy on pairs with y0 != y1, in eval mode.

    For an Ensemble, the ensemble's averaged scores and each member's accuracy."""
    q = as_queries(queries)
    dev = torch.device(device)
    members = list(model.members) if isinstance(model, Ensemble) else [model]
    was = [m.training for m in members]
    model.eval()
    loss_sum, correct, counted = 0.0, 0, 0
    member_correct = [0] * len(members)
    try:
        for start in range(0, len(q), batch):
            b = query_tensors(q.take(np.arange(start, min(start + batch, len(q)))), dev)
            outs = [segment_scores(m, b) for m in members]
            s0 = torch.stack([o[0] for o in outs]).mean(0)
            s1 = torch.stack([o[1] for o in outs]).mean(0)
            loss_sum += float(softmax_ce(s0, s1, b["y"]).sum())
            c, n = _accuracy(s0, s1, b["y"])
            correct, counted = correct + c, counted + n
            for i, (m0, m1) in enumerate(outs):
                member_correct[i] += _accuracy(m0, m1, b["y"])[0]
    finally:
        for m, w in zip(members, was):
            m.train(w)
    return {"queries": len(q), "non_neutral": counted,
            "loss": loss_sum / len(q) if len(q) else None,
            "accuracy": correct / counted if counted else None,
            "member_accuracy": [c / counted for c in member_correct] if counted else None}


def _member_step(member: nn.Module, opt: torch.optim.Optimizer, data: Mapping[str, Tensor], index: np.ndarray,
                 cfg: RewardTrainConfig, rng: np.random.Generator) -> tuple[float, int, int]:
    """One gradient step of one member on the queries ``index``; (loss, correct, counted)."""
    idx = torch.as_tensor(index, device=data["y"].device)
    b = {k: v[idx] for k, v in data.items()}
    if cfg.permute_peds:
        b["obs0"] = permute_rows(b["obs0"], cfg.ped_features, rng)
        b["obs1"] = permute_rows(b["obs1"], cfg.ped_features, rng)
    if cfg.mixup:
        lam = float(rng.beta(cfg.mixup_alpha, cfg.mixup_alpha))
        perm = torch.as_tensor(rng.permutation(len(idx)), device=idx.device)
        mixed = _mix(b, lam, perm)
        # original first, so [:len(idx)] below is the unmixed minibatch
        b_loss = {k: torch.cat([b[k], mixed[k]]) for k in mixed}
    else:
        b_loss = b
    s0, s1 = segment_scores(member, b_loss)
    loss = preference_loss(s0, s1, b_loss["y"], b_loss["weight"])
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    c, n = _accuracy(s0[:len(idx)].detach(), s1[:len(idx)].detach(), b["y"])
    return float(loss.detach()), c, n


def train_reward(cfg: RewardTrainConfig, queries: PreferenceQueries | Mapping[str, np.ndarray],
                 progress: Progress | None = None, resume: str | Path | None = None,
                 resume_every: int = 0, should_stop: Callable[[], bool] | None = None,
                 on_resume: Callable[[int, str], None] | None = None,
                 label_free: Callable[[nn.Module], float] | None = None) -> tuple[Ensemble, dict[str, Any]]:
    """Train ``cfg.ensemble`` members for ``cfg.steps`` steps each; returns (model in eval mode, report).

    ``progress(step, loss, acc)`` is called every ``log_every`` steps with that interval's
    mean minibatch loss and accuracy (over members; accuracy on the unmixed pairs).
    ``resume``: a file for resume points (``adapters.learning.reward_resume``), written at the first log
    step ``resume_every`` steps after the last one (0: at every log step) and at the end. If it holds a point of this config
    and these queries, training continues from there; the report's ``resumed_from_step`` says where
    (0: from scratch) and ``resume_note`` why a file there was not used. ``should_stop`` is asked before
    every step; when it says yes, :class:`TrainingStopped` is raised (the last resume point stays).
    ``on_resume(step, note)`` hears, before the first step, where training goes on from and why a file was not used.
    ``label_free(model)``: a score of the model that needs no label (``reward_selection.approach_auc_scorer``), taken
    at every log step and logged as the history's sixth column (its fourth and fifth, the validation accuracy and
    loss, are None without a split); ``selection`` "auc" keeps its best state and needs it.

    History rows: [step, loss, accuracy] and, with a validation split or a label-free score, [validation accuracy,
    validation loss], then with a label-free score [score]."""
    if cfg.selection == "auc" and label_free is None:
        raise ValueError('RewardTrainConfig.selection "auc" needs a label_free score (the dataset\'s episodes)')
    q = as_queries(queries)
    if len(q) < 2 and cfg.heldout_fraction > 0:
        raise ValueError("need at least 2 queries for a held-out split")
    if q.length > cfg.max_len and cfg.model == "pt":
        raise ValueError(f"query length {q.length} exceeds max_len {cfg.max_len}")
    if cfg.permute_peds and q.obs_dim % cfg.ped_features:
        raise ValueError(f"RewardTrainConfig.ped_features: obs_dim {q.obs_dim} is not a multiple of {cfg.ped_features}")
    train_idx, held_idx = split_indices(len(q), cfg.heldout_fraction, cfg.seed)
    val_idx = np.empty(0, dtype=train_idx.dtype)
    if cfg.validation_fraction > 0:
        keep, val_pos = split_indices(len(train_idx), cfg.validation_fraction, cfg.seed + 1)
        train_idx, val_idx = train_idx[keep], train_idx[val_pos]
    if len(train_idx) == 0:
        raise ValueError("no training queries")
    device = torch.device(cfg.device)
    member_rngs = [np.random.default_rng(s) for s in np.random.SeedSequence([cfg.seed, 0xBA7C]).spawn(cfg.ensemble)]
    weight = np.ones(len(q), dtype=np.float32)
    if cfg.neutral == "zero_weight":
        weight[q.exactly_half()] = 0.0

    history: list[list[float]] = []
    resume_path = None if resume is None else Path(resume)
    fingerprint = reward_resume.queries_fingerprint(_arrays(q)) if resume_path is not None else ""
    resume_note, resumed_from = "", 0
    with _reproducible(cfg.seed, device, cfg.num_threads):
        model = build_reward_model(cfg, q.obs_dim, q.act_dim).to(device)
        model.train()
        data = query_tensors(q, device)
        data["weight"] = torch.as_tensor(weight, device=device)
        opt_cls = torch.optim.AdamW if cfg.optimizer == "adamw" else torch.optim.Adam
        opt_kw = {"weight_decay": cfg.weight_decay} if cfg.optimizer == "adamw" else {}
        optims = [opt_cls(m.parameters(), lr=cfg.lr, **opt_kw) for m in model.members]
        streams = [MinibatchStream(train_idx, cfg.batch_size, rng) for rng in member_rngs]
        acc_loss, acc_correct, acc_counted, acc_n = 0.0, 0, 0, 0
        early_stopped, step = False, 0
        val_q = q.take(val_idx) if len(val_idx) else None
        best: tuple[float, float] | None = None  # the selection's score of the kept state (_log_scores)
        best_state: dict[str, Tensor] | None = None
        best_step = 0
        train_before = 0.0
        if resume_path is not None:
            point, resume_note = reward_resume.load(resume_path, cfg.to_dict(), fingerprint,
                                                    complete=lambda c: RewardTrainConfig.from_dict(c).to_dict())
            if point is not None:
                model.load_state_dict(point.model)
                for opt, state in zip(optims, point.optimizers):
                    opt.load_state_dict(state)
                member_rngs = point.generators
                for stream, rng, queue in zip(streams, member_rngs, point.queues):
                    stream.restore(rng, [t.numpy() for t in queue])
                torch.set_rng_state(point.torch_rng)
                history, best, best_state, best_step = point.history, point.best, point.best_state, point.best_step
                early_stopped, step, train_before, resumed_from = point.early_stopped, point.step, point.train_s, point.step
            if on_resume is not None:
                on_resume(resumed_from, resume_note)
        last_saved = resumed_from
        t0 = time.perf_counter()
        first = cfg.steps + 1 if early_stopped else resumed_from + 1  # a point saved at an early stop is final
        for step in range(first, cfg.steps + 1):
            if should_stop is not None and should_stop():
                raise TrainingStopped(f"stopped before step {step} of {cfg.steps}")
            for member, opt, stream, rng in zip(model.members, optims, streams, member_rngs):
                loss, c, n = _member_step(member, opt, data, stream.next(), cfg, rng)
                acc_loss, acc_correct, acc_counted, acc_n = acc_loss + loss, acc_correct + c, acc_counted + n, acc_n + 1
            if step % cfg.log_every == 0 or step == cfg.steps:
                mean_loss = acc_loss / acc_n
                mean_acc = acc_correct / acc_counted if acc_counted else float("nan")
                history.append([step, mean_loss, mean_acc])
                score = _log_scores(model, val_q, label_free, cfg, device, history[-1])
                if score is not None and (best is None or score > best):
                    best, best_step = score, step
                    best_state = {k: t.detach().clone() for k, t in model.state_dict().items()}
                acc_loss, acc_correct, acc_counted, acc_n = 0.0, 0, 0, 0
                early_stopped = cfg.early_stop_accuracy is not None and mean_acc > cfg.early_stop_accuracy
                if cfg.patience is not None and best is not None and step - best_step >= cfg.patience * cfg.log_every:
                    early_stopped = True  # the selection score has not improved for `patience` log steps
                if resume_path is not None and (step - last_saved >= resume_every or step == cfg.steps or early_stopped):
                    reward_resume.save(resume_path, reward_resume.ResumePoint(
                        step=step, early_stopped=early_stopped, train_s=train_before + time.perf_counter() - t0,
                        model=model.state_dict(), optimizers=[o.state_dict() for o in optims],
                        queues=[[torch.as_tensor(b) for b in st.pending()] for st in streams], generators=member_rngs,
                        torch_rng=torch.get_rng_state(), history=history, best=best, best_state=best_state,
                        best_step=best_step), cfg.to_dict(), fingerprint)
                    last_saved = step
                if progress is not None:
                    progress(step, mean_loss, mean_acc)
                if early_stopped:
                    break
        train_s = train_before + time.perf_counter() - t0
        if best_state is not None:
            model.load_state_dict(best_state)
        model.eval()
        train_eval = evaluate_reward(model, q.take(train_idx), cfg.eval_batch, device)
        held_eval = evaluate_reward(model, q.take(held_idx), cfg.eval_batch, device) if len(held_idx) else None

    report: dict[str, Any] = {
        "format": FORMAT,
        "seed": cfg.seed,
        "config": cfg.to_dict(),
        "counts": {"queries": len(q), "train": int(len(train_idx)), "validation": int(len(val_idx)),
                   "heldout": int(len(held_idx)),
                   "train_non_neutral": int(q.non_neutral()[train_idx].sum()),
                   "heldout_non_neutral": int(q.non_neutral()[held_idx].sum()),
                   "zero_weight": int((weight == 0).sum()), "segment_length": q.length},
        "steps": step, "early_stopped": early_stopped, "resumed_from_step": resumed_from, "resume_note": resume_note,
        "selected_step": best_step if best_state is not None else step,
        **_selected_scores(cfg, history, best_step if best_state is not None else step),
        "train_seconds": train_s, "steps_per_s": step / train_s if train_s > 0 else None,
        "train_loss": train_eval["loss"], "train_accuracy": train_eval["accuracy"],
        "heldout_loss": None if held_eval is None else held_eval["loss"],
        "heldout_accuracy": None if held_eval is None else held_eval["accuracy"],
        "heldout_member_accuracy": None if held_eval is None else held_eval["member_accuracy"],
        "history": history,
        "device": str(device), "torch": str(torch.__version__),
    }
    return model, report


def _log_scores(model: nn.Module, val_q: PreferenceQueries | None, label_free: Callable[[nn.Module], float] | None,
                cfg: RewardTrainConfig, device: torch.device, row: list[Any]) -> tuple[float, float] | None:
    """Scores ``model`` at a log step, appends them to its history ``row``; the selection's score (higher is better)."""
    v = evaluate_reward(model, val_q, cfg.eval_batch, device) if val_q is not None else None  # restores training mode
    if v is not None or label_free is not None:
        row += [None, None] if v is None else [v["accuracy"], v["loss"]]
    auc = None
    if label_free is not None:
        auc = float(label_free(model))  # relabel restores training mode and draws no random number
        row.append(auc)
    if cfg.selection == "auc" and auc is not None:  # train_reward refuses "auc" without a score
        return auc, (-(v["loss"] or 0.0) if v is not None else 0.0)
    if cfg.selection == "validation" and v is not None:
        return (v["accuracy"] if v["accuracy"] is not None else 0.0), -(v["loss"] or 0.0)
    return None


def _selected_scores(cfg: RewardTrainConfig, history: list[list[Any]], step: int) -> dict[str, Any]:
    """The kept step's logged scores (None where not logged): what the report says the state was chosen on."""
    row = next((h for h in history if int(h[0]) == step), [])
    return {"selection": cfg.selection,
            "validation_accuracy": row[3] if len(row) > 3 else None,
            "validation_loss": row[4] if len(row) > 4 else None,
            "selected_auc": row[5] if len(row) > 5 else None}


# -- persistence ---------------------------------------------------------------------------
def _plain(value: Any) -> Any:
    """The report as built-in types only, so that weights_only loading accepts it."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if value is None or isinstance(value, str):
        return None if value is None else str(value)
    raise TypeError(f"report values must be plain data, got {type(value).__name__}")


def save_reward_model(path: str | Path, model: nn.Module, cfg: RewardTrainConfig, report: Mapping[str, Any]) -> Path:
    """One torch.save file of plain data only (loadable with weights_only=True): the format
    tag, the architecture, the config dict, the report and the CPU state_dict."""
    p = Path(path)
    report = _plain(report)
    p.parent.mkdir(parents=True, exist_ok=True)
    blob = {"format": FORMAT, "architecture": architecture(model), "config": cfg.to_dict(), "report": dict(report),
            "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()}}
    tmp = p.with_name(p.name + ".tmp")
    torch.save(blob, tmp)
    tmp.replace(p)  # never leave a half-written model where a reader expects one
    return p


def load_reward_model(path: str | Path, device: str | torch.device = "cpu") -> tuple[nn.Module, RewardTrainConfig,
                                                                                     dict[str, Any]]:
    """(model in eval mode on ``device``, config, report) from ``save_reward_model``'s file."""
    blob = torch.load(Path(path), map_location="cpu", weights_only=True)
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} file")
    model = build_model(blob["architecture"])
    model.load_state_dict(blob["state_dict"], strict=True)
    model.to(torch.device(device)).eval()
    return model, RewardTrainConfig.from_dict(blob["config"]), dict(blob["report"])


__all__ = ["RewardTrainConfig", "TrainingStopped", "train_reward", "evaluate_reward", "preference_loss", "build_reward_model", "save_reward_model",
           "load_reward_model"]
