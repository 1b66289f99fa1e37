"""On-disk offline datasets: a directory of .npy arrays plus meta.json.

    DATASET/meta.json            format, size, fields (dtype, shape, meaning), sources, world config
    DATASET/<field>.npy          one array per field, N rows, loadable memory-mapped

``load(path)`` memory-maps every array, so a 500k-transition dataset opens in
milliseconds and only the rows touched are read.
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from adapters.recording import iter_contracts
from contracts import ContractError, TransitionBatch
from splc_domain.dataset import FIELDS, order_and_cut

FORMAT = "splc-dataset/1"


def rows_of(msg: TransitionBatch) -> dict[str, np.ndarray]:
    """The dataset fields of one TransitionBatch (the one place that maps the contract to the format)."""
    out = msg.outcome
    return {"observations": msg.obs, "next_observations": msg.next_obs, "actions": msg.action, "rewards": msg.reward,
            "terminals": out != 0, "timeouts": out == 3, "outcome": out, "episode": msg.episode, "step": msg.step,
            "danger": msg.danger, "dmin": msg.dmin, "goal_dist": msg.goal_dist, "robot_pos": msg.robot_pos,
            "next_robot_pos": msg.next_robot_pos, "robot_goal": msg.robot_goal}


def transitions_from_recordings(paths: Iterable[str | Path]) -> tuple[dict[str, np.ndarray], int, int]:
    """Concatenate every TransitionBatch in the recordings; returns (arrays, messages, rejected)."""
    parts: dict[str, list[np.ndarray]] = {k: [] for k in FIELDS}
    errors: list[ContractError] = []
    messages = 0
    for _rec, msg in iter_contracts(paths, TransitionBatch, errors=errors):
        messages += 1
        for name, value in rows_of(msg).items():
            parts[name].append(value)
    if messages == 0:
        raise ValueError("no TransitionBatch messages in the recordings")
    arrays = {k: np.concatenate(v).astype(FIELDS[k][0], copy=False) for k, v in parts.items()}
    return arrays, messages, len(errors)


def save(path: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
    out = Path(path)
    out.mkdir(parents=True, exist_ok=True)
    n = {v.shape[0] for v in arrays.values()}
    if len(n) != 1:
        raise ValueError(f"fields have different lengths: {sorted(n)}")
    fields = {}
    content = hashlib.sha256()
    for name in sorted(arrays):
        arr = np.ascontiguousarray(arrays[name])
        np.save(out / f"{name}.npy", arr, allow_pickle=False)
        content.update(name.encode() + str(arr.dtype).encode() + str(arr.shape).encode() + arr.tobytes())
        fields[name] = {"dtype": str(arr.dtype), "shape": list(arr.shape), "meaning": FIELDS.get(name, ("", (), ""))[2]}
    full = {"format": FORMAT, "transitions": int(n.pop()), "fields": fields, **meta,
            "content_sha256": content.hexdigest()}
    (out / "meta.json").write_text(json.dumps(full, indent=2, sort_keys=True))
    return out


def dataset_id(meta: dict[str, Any]) -> str:
    """Short content id of a dataset (its arrays, not where it lives)."""
    return str(meta["content_sha256"])[:16]


def load(path: str | Path, mmap: bool = True) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    root = Path(path)
    meta_path = root / "meta.json"
    if not meta_path.exists():
        raise FileNotFoundError(f"{root} is not a dataset (no meta.json)")
    meta = json.loads(meta_path.read_text())
    if meta.get("format") != FORMAT:
        raise ValueError(f"{root}: format {meta.get('format')!r}, expected {FORMAT!r}")
    arrays = {name: np.load(root / f"{name}.npy", mmap_mode="r" if mmap else None, allow_pickle=False)
              for name in meta["fields"]}
    return arrays, meta


def build(recordings: Iterable[str | Path], out: str | Path, capacity: int | None, meta: dict[str, Any]) -> dict[str, Any]:
    arrays, messages, rejected = transitions_from_recordings(recordings)
    recorded = int(arrays["episode"].size)
    arrays = order_and_cut(arrays, capacity)
    info = {"recorded_transitions": recorded, "messages": messages, "rejected_messages": rejected, **meta}
    save(out, arrays, info)
    return info


def linked_copy(src: str | Path, dst: str | Path) -> Path:
    """A new dataset directory sharing the arrays of ``src`` (hard links, copies across filesystems)."""
    import os
    import shutil

    s, d = Path(src), Path(dst)
    if s.resolve() == d.resolve():
        return d
    d.mkdir(parents=True, exist_ok=True)
    for f in s.iterdir():
        target = d / f.name
        if target.exists():
            target.unlink()
        if f.suffix == ".npy":
            try:
                os.link(f, target)
                continue
            except OSError:
                pass
        shutil.copyfile(f, target)
    return d


def add_reward_column(path: str | Path, name: str, rewards: np.ndarray, info: dict[str, Any]) -> Path:
    """Store ``reward_<name>.npy`` next to the dataset's arrays and record it in meta.json."""
    root = Path(path)
    meta = json.loads((root / "meta.json").read_text())
    n = int(meta["transitions"])
    r = np.ascontiguousarray(rewards, dtype=np.float32)
    if r.shape != (n,):
        raise ValueError(f"reward column {name!r} has shape {r.shape}, the dataset has {n} transitions")
    if not np.isfinite(r).all():
        raise ValueError(f"reward column {name!r} holds NaN or Inf")
    np.save(root / f"reward_{name}.npy", r, allow_pickle=False)
    meta.setdefault("reward_columns", {})[name] = info
    (root / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
    return root


def reward_column(arrays: dict[str, np.ndarray], meta: dict[str, Any], root: str | Path, name: str) -> np.ndarray:
    """The reward to learn from: ``env`` (the simulator's) or a relabelled column."""
    if name == "env":
        return np.asarray(arrays["rewards"], dtype=np.float32)
    f = Path(root) / f"reward_{name}.npy"
    if not f.exists():
        have = ["env", *sorted(meta.get("reward_columns", {}))]
        raise ValueError(f"dataset {root} has no reward column {name!r} (has: {', '.join(have)})")
    return np.load(f, mmap_mode="r")
