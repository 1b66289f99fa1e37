"""Resume points of an offline RL training: what ``train`` needs to go on as if never stopped.

100,000 IQL steps take about an hour on a 2-core CPU, so the trainer writes one of these every few
thousand steps (after that step's evaluation, if any). A run started again on the same data and config
loads it and continues; on CPU the result is bit-identical to an uninterrupted run: the agent's
networks, targets, optimisers, schedules and generator, the replay buffer's sampling generator, the
history and the best policy so far travel with it.

The file is plain torch.save data and loads with ``weights_only=True``. It names the config and the
data's fingerprint; a file that does not match the run at hand is ignored (the caller says why) rather
than mixed in.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import torch

from adapters.learning import resume_file

FORMAT = "splc-offline-rl-resume/1"
UNCHECKED = ("device",)
"""Config fields a resumed run may change. Only CPU resumes are bit-identical; a CUDA point is still
continued from, and the agent's generator restarts from its seed when the device differs."""


def data_fingerprint(arrays: Mapping[str, np.ndarray], rewards: np.ndarray, keys: tuple[str, ...] = (
        "observations", "next_observations", "actions", "terminals", "timeouts")) -> str:
    """sha256 over the reward column and the arrays training reads (shapes and dtypes included)."""
    return resume_file.fingerprint([("rewards", rewards), *((k, arrays[k]) for k in keys if k in arrays)])


@dataclass
class ResumePoint:
    """The loop's state after ``step`` (a log step, after its evaluation: nothing is half done)."""

    step: int
    time_s: float
    agent: dict[str, Any]
    buffer_generator: torch.Tensor
    torch_rng: torch.Tensor
    history: dict[str, list[dict[str, Any]]]
    best: dict[str, Any] | None = None
    """``BestPolicy`` fields (step, record, state, key), or None when the run keeps no best."""
    augment_generator: torch.Tensor | None = None
    """The tracker augmentation's generator state (``perception = "tracker"``), else None."""


@dataclass
class ResumeFile:
    """Where ``train`` keeps its resume points, how often, and what they must match.

    ``config`` holds everything that decides the run's numbers besides the data: the algorithm's config
    and, from the caller, the evaluation settings. ``on_load(step, note)`` is called once at the start:
    (step, "") when continuing, (0, why) when a file was there but could not be used, (0, "") when none."""

    path: Path
    every: int
    config: dict[str, Any]
    fingerprint: str
    on_load: Callable[[int, str], None] = lambda step, note: None
    resumed_from: int = field(default=0, init=False)
    note: str = field(default="", init=False)

    def load(self) -> ResumePoint | None:
        point, self.note = load(self.path, self.config, self.fingerprint)
        self.resumed_from = point.step if point is not None else 0
        self.on_load(self.resumed_from, self.note)
        return point

    def save(self, point: ResumePoint) -> None:
        save(self.path, point, self.config, self.fingerprint)


def _comparable(config: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in config.items() if k not in UNCHECKED}


def save(path: Path, point: ResumePoint, config: Mapping[str, Any], fingerprint: str) -> None:
    blob = {"format": FORMAT, "config": _comparable(config), "fingerprint": fingerprint, "step": point.step,
            "time_s": point.time_s, "agent": point.agent, "buffer_generator": point.buffer_generator,
            "torch_rng": point.torch_rng, "history": point.history, "best": point.best,
            "augment_generator": point.augment_generator}
    resume_file.save_atomic(path, blob)


def load(path: Path, config: Mapping[str, Any], fingerprint: str) -> tuple[ResumePoint | None, str]:
    """(the point, ""), (None, "") when there is no file, or (None, why it cannot be used)."""
    blob, why = resume_file.load_checked(path, FORMAT, _comparable(config), fingerprint,
                                         "other data or another reward column", dict)
    if blob is None:
        return None, why
    return ResumePoint(step=int(blob["step"]), time_s=float(blob["time_s"]), agent=blob["agent"],
                       buffer_generator=blob["buffer_generator"], torch_rng=blob["torch_rng"],
                       history=blob["history"], best=blob["best"], augment_generator=blob.get("augment_generator")), ""
