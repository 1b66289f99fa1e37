"""Policy checkpoints: one file with the algorithm, its config and every state."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch

from adapters.learning.offline_rl.agent import OfflineAgent
from adapters.learning.offline_rl.config import CONFIGS
from adapters.learning.offline_rl.registry import make_agent

CHECKPOINT_FORMAT = "splc-offline-rl/1"


def save_checkpoint(path: str | Path, agent: OfflineAgent, extra: Mapping[str, Any] | None = None) -> Path:
    """One file with the algorithm, its config and every state (networks, targets, optimisers, stats)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"format": CHECKPOINT_FORMAT, "algo": agent.algo, "config": asdict(agent.cfg),
                "state": agent.state_dict(), "extra": dict(extra or {})}, out)
    return out


def checkpoint_world(path: str | Path) -> str:
    """The world profile a checkpoint's policy was trained in (``reference`` for checkpoints from before the field)."""
    blob = torch.load(Path(path), map_location="cpu", weights_only=True)
    if blob.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: format {blob.get('format')!r}, expected {CHECKPOINT_FORMAT!r}")
    return str(blob["config"].get("world_profile", "reference"))


def load_checkpoint(path: str | Path, device: str | None = None) -> OfflineAgent:
    """Rebuild the agent a checkpoint was saved from; ``device`` overrides the saved one."""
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
