"""Resume points of a reward-model training: everything the loop needs to go on as if never stopped.

A Table II training (10,000 steps at batch 256) takes hours on a 2-core CPU, so ``train_reward`` writes
one of these every few hundred steps and at its end. A run started again on the same queries and config
loads it and continues; on CPU the result is bit-identical to an uninterrupted run, because the
weights, the optimiser moments, the minibatch queues and every generator's state travel with it.

The file is plain torch.save data (tensors, lists, dicts, numbers, strings: it loads with
``weights_only=True``). It names its config and the queries' fingerprint; a file that does not match
the run at hand is ignored (the caller logs it) rather than mixed in.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from adapters.learning import resume_file

FORMAT = "splc-reward-resume/1"
UNCHECKED = ("num_threads", "device", "patience")
"""Config fields a resumed run may change: where and on how many threads it runs, and when it stops early
(the steps up to the stop are the same)."""


def queries_fingerprint(arrays: dict[str, np.ndarray]) -> str:
    """sha256 over the queries' arrays in a fixed order (segments, actions, labels, timesteps)."""
    return resume_file.fingerprint((key, arrays[key]) for key in sorted(arrays))


def comparable(config: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in config.items() if k not in UNCHECKED}


@dataclass
class ResumePoint:
    """The loop's state after ``step`` (a log step: the interval accumulators are empty)."""

    step: int
    early_stopped: bool
    train_s: float
    model: dict[str, Tensor]
    optimizers: list[dict[str, Any]]
    queues: list[list[Tensor]]
    generators: list[dict[str, Any]]
    torch_rng: Tensor
    history: list[list[float]]
    best: tuple[float, float] | None
    best_state: dict[str, Tensor] | None
    best_step: int


def save(path: Path, point: ResumePoint, config: dict[str, Any], fingerprint: str) -> None:
    blob = {"format": FORMAT, "config": comparable(config), "fingerprint": fingerprint,
            "step": point.step, "early_stopped": point.early_stopped, "train_s": point.train_s,
            "model": {k: v.detach().cpu().clone() for k, v in point.model.items()},
            "optimizers": point.optimizers, "queues": point.queues,
            "generators": [_generator_state(g) for g in point.generators], "torch_rng": point.torch_rng,
            "history": point.history, "best": None if point.best is None else list(point.best),
            "best_state": point.best_state, "best_step": point.best_step}
    resume_file.save_atomic(path, blob)


def load(path: Path, config: dict[str, Any], fingerprint: str,
         complete: Callable[[dict[str, Any]], dict[str, Any]] = lambda c: c) -> tuple[ResumePoint | None, str]:
    """(the point, ""), (None, "") when there is no file, or (None, why it cannot be used).

    ``complete`` fills in the saved config's missing fields with their defaults, so that a point written
    before a config field existed still matches a run that leaves that field at its default."""
    blob, why = resume_file.load_checked(path, FORMAT, comparable(config), fingerprint, "other queries",
                                         lambda saved: comparable(complete(saved)))
    if blob is None:
        return None, why
    best = blob["best"]
    return ResumePoint(step=int(blob["step"]), early_stopped=bool(blob["early_stopped"]), train_s=float(blob["train_s"]),
                       model=blob["model"], optimizers=blob["optimizers"], queues=blob["queues"],
                       generators=[_generator_from(s) for s in blob["generators"]], torch_rng=blob["torch_rng"],
                       history=blob["history"], best=None if best is None else (float(best[0]), float(best[1])),
                       best_state=blob["best_state"], best_step=int(blob["best_step"])), ""


def _generator_state(g: Any) -> dict[str, Any]:
    # PCG64's 128-bit state and increment as decimal strings: plain data for weights_only loading.
    st = g.bit_generator.state
    return {"bit_generator": st["bit_generator"], "state": str(st["state"]["state"]), "inc": str(st["state"]["inc"]),
            "has_uint32": int(st["has_uint32"]), "uinteger": int(st["uinteger"])}


def _generator_from(s: dict[str, Any]) -> np.random.Generator:
    if s["bit_generator"] != "PCG64":
        raise ValueError(f"unsupported bit generator {s['bit_generator']}")
    bg = np.random.PCG64()
    bg.state = {"bit_generator": "PCG64", "state": {"state": int(s["state"]), "inc": int(s["inc"])},
                "has_uint32": s["has_uint32"], "uinteger": s["uinteger"]}
    return np.random.Generator(bg)
