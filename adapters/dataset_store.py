"""On-disk offline datasets: a directory of .npy arrays plus meta.json.

    DATASET/meta.json            format, size, fields (dtype, shape, meaning), sources, world profile, dt
    DATASET/<field>.npy          one array per field, N rows, loadable memory-mapped
    DATASET/reward_<name>.npy    a relabelled reward column (``add_reward_column``)
    DATASET/observations_<view>.npy, next_observations_<view>.npy
                                 the observations as another sensor saw them (``add_observation_view``;
                                 ``tracker``: the leg tracker's, ``splc perceive``)

``load(path)`` opens a :class:`Dataset` and memory-maps every array, so a 500k-transition
dataset opens in milliseconds and only the rows touched are read.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from adapters.recording import iter_contracts
from contracts import ContractError, TransitionBatch
from splc_domain.dataset import FIELDS, order_and_cut
from contracts.errors import SplcError

FORMAT = "splc-dataset/1"
META_FILE = "meta.json"
"""A dataset directory's description (fields, world, dt, content hash, added columns and views): its mark."""
DEFAULT_WORLD = "reference"
"""The world profile of a dataset whose meta.json names none (``splc dataset build`` before it recorded one)."""
_REWARD_FILE = "reward_{}.npy"
"""A relabelled reward column's file, by the column's name."""
_VIEW_FILES = {"observations": "observations_{}.npy", "next_observations": "next_observations_{}.npy"}
"""An observation view's files, by field, by the view's name."""


class DatasetError(SplcError, ValueError):
    """A directory is not a dataset, or lacks what is asked of it; the message names the directory."""


@dataclasses.dataclass(frozen=True, eq=False)
class Dataset:
    """An offline dataset as :func:`load` opens it: its arrays (memory-mapped), its meta.json and its directory."""

    root: Path
    arrays: dict[str, np.ndarray]
    meta: Mapping[str, Any]

    @property
    def transitions(self) -> int:
        return int(self.meta["transitions"])

    @property
    def id(self) -> str:
        """Short content id (its arrays, not where it lives)."""
        return str(self.meta["content_sha256"])[:16]

    @property
    def world(self) -> str:
        """The world profile the transitions were recorded in."""
        return str(self.meta.get("profile") or DEFAULT_WORLD)

    @property
    def dt(self) -> float:
        """Seconds per step: meta.json's ``dt``, else (a dataset written before it held one) its world profile's."""
        if "dt" in self.meta:
            return float(self.meta["dt"])
        from splc_domain.crowd import get_profile  # here: the crowd package compiles its kernels on import (~2 s)

        return get_profile(self.world).dt

    def reward_column(self, name: str) -> np.ndarray:
        """The reward to learn from: ``env`` (the simulator's) or a relabelled column."""
        if name == "env":
            return np.asarray(self.arrays["rewards"], dtype=np.float32)
        f = reward_column_file(self.root, name)
        if not f.exists():
            raise DatasetError(f"dataset {self.root} has no reward column {name!r} "
                               f"(has: {', '.join(reward_columns(self.root))})")
        return np.load(f, mmap_mode="r")

    def observation_view(self, name: str) -> dict[str, np.ndarray]:
        """``observations`` and ``next_observations`` as the view ``name`` saw them (``add_observation_view``)."""
        files = {k: self.root / pattern.format(name) for k, pattern in _VIEW_FILES.items()}
        if not all(f.exists() for f in files.values()):
            have = ", ".join(sorted(self.meta.get("observation_views", {}))) or "none"
            raise DatasetError(f"dataset {self.root} has no observation view {name!r} (has: {have}; `splc perceive` adds "
                               "the tracker's)")
        return {k: np.load(f, mmap_mode="r") for k, f in files.items()}


def is_dataset(path: str | Path) -> bool:
    """Whether ``path`` is a dataset directory (it holds a meta.json)."""
    return (Path(path) / META_FILE).exists()


def dataset_root(path: str | Path) -> Path:
    """The dataset a user names: a dataset directory, or a collection (``splc collect --out``) holding ``dataset/``."""
    p = Path(path)
    return p / "dataset" if is_dataset(p / "dataset") else p


def reward_column_file(path: str | Path, name: str) -> Path:
    """Where the dataset at ``path`` keeps its relabelled reward column ``name``."""
    return Path(path) / _REWARD_FILE.format(name)


def reward_columns(path: str | Path) -> list[str]:
    """The reward columns of the dataset at ``path``, read from its files as :meth:`Dataset.reward_column` reads them:
    ``env`` first, then the relabelled names, sorted. Not meta.json's ``reward_columns``, which keeps only the last
    writer's entry when relabellings into one directory overlap."""
    prefix, suffix = _REWARD_FILE.split("{}")
    names = (f.name[len(prefix):-len(suffix)] for f in Path(path).glob(_REWARD_FILE.format("*")))
    return ["env", *sorted(names)]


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
        raise DatasetError("no TransitionBatch messages in the recordings")
    arrays = {k: np.concatenate(v).astype(FIELDS[k][0], copy=False) for k, v in parts.items()}
    return arrays, messages, len(errors)


def save(path: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
    """Write a dataset; ``meta`` must give its ``dt``, so that every reader has the time step from the data."""
    out = Path(path)
    if "dt" not in meta:
        raise DatasetError(f"{out}: the meta of a new dataset needs its dt (seconds per step)")
    out.mkdir(parents=True, exist_ok=True)
    n = {v.shape[0] for v in arrays.values()}
    if len(n) != 1:
        raise DatasetError(f"fields have different lengths: {sorted(n)}")
    fields = {}
    content = hashlib.sha256()
    for name in sorted(arrays):
        arr = np.ascontiguousarray(arrays[name])
        np.save(out / f"{name}.npy", arr, allow_pickle=False)
        content.update(name.encode() + str(arr.dtype).encode() + str(arr.shape).encode() + arr.tobytes())
        fields[name] = {"dtype": str(arr.dtype), "shape": list(arr.shape), "meaning": FIELDS.get(name, ("", (), ""))[2]}
    full = {"format": FORMAT, "transitions": int(n.pop()), "fields": fields, **meta,
            "content_sha256": content.hexdigest()}
    (out / META_FILE).write_text(json.dumps(full, indent=2, sort_keys=True))
    return out


def load(path: str | Path, mmap: bool = True) -> Dataset:
    root = Path(path)
    meta_path = root / META_FILE
    if not meta_path.exists():
        raise DatasetError(f"{root} is not a dataset (no meta.json)")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{meta_path}: unreadable ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise DatasetError(f"{root}: format {meta.get('format') if isinstance(meta, dict) else None!r}, expected {FORMAT!r}")
    arrays = {}
    for name, spec in meta.get("fields", {}).items():
        path = root / f"{name}.npy"
        try:  # a cut file cannot be mapped: numpy says so with OSError or ValueError
            arrays[name] = np.load(path, mmap_mode="r" if mmap else None, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise DatasetError(f"{path}: unreadable ({exc}); the dataset is incomplete") from None
        if list(arrays[name].shape) != list(spec.get("shape", arrays[name].shape)):
            raise DatasetError(f"{path}: shape {list(arrays[name].shape)}, meta.json says {spec['shape']}")
    return Dataset(root, arrays, meta)


def build(recordings: Iterable[str | Path], out: str | Path, capacity: int | None, meta: dict[str, Any]) -> dict[str, Any]:
    arrays, messages, rejected = transitions_from_recordings(recordings)
    recorded = int(arrays["episode"].size)
    arrays = order_and_cut(arrays, capacity)
    info = {"recorded_transitions": recorded, "messages": messages, "rejected_messages": rejected, **meta}
    save(out, arrays, info)
    return info


def linked_copy(src: str | Path, dst: str | Path) -> Path:
    """A new dataset directory sharing the arrays of ``src`` (hard links, copies across filesystems).

    ``dst`` may already hold the same dataset (a second relabelling into one directory): the columns and views it
    gained there stay listed in its meta.json. One holding another dataset is refused, not overwritten."""
    import os
    import shutil

    s, d = Path(src), Path(dst)
    if s.resolve() == d.resolve():
        return d
    kept = _derived_entries(s, d)
    d.mkdir(parents=True, exist_ok=True)
    for f in s.iterdir():
        if f.is_dir():  # a job's own directory (its run logs): not the dataset's
            continue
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
    if any(kept.values()):
        meta = json.loads((d / META_FILE).read_text())
        for key, entries in kept.items():
            meta[key] = {**entries, **meta.get(key, {})}  # the source's own entries describe the files just linked
        (d / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
    return d


_DERIVED = {"reward_columns": (_REWARD_FILE,), "observation_views": tuple(_VIEW_FILES.values())}
"""meta.json's lists of arrays added after recording, and the files each entry names."""


def _derived_entries(src: Path, dst: Path) -> dict[str, dict[str, Any]]:
    """The columns and views ``dst`` holds (listed in its meta.json, files present), when it holds ``src``'s dataset."""
    if not (dst / META_FILE).exists():
        return {}
    theirs = json.loads((dst / META_FILE).read_text())
    ours = json.loads((src / META_FILE).read_text())
    if theirs.get("content_sha256") != ours.get("content_sha256"):
        raise DatasetError(f"{dst} holds another dataset (id {str(theirs.get('content_sha256'))[:16]}, not "
                           f"{str(ours.get('content_sha256'))[:16]} of {src}): choose another output directory")
    return {key: {name: info for name, info in theirs.get(key, {}).items()
                  if all((dst / pattern.format(name)).exists() for pattern in files)}
            for key, files in _DERIVED.items()}


def _save_new(path: Path, array: np.ndarray) -> None:
    """Write ``array`` to a new file at ``path``: one there may be a hard link into another dataset (``linked_copy``),
    which writing in place would change too."""
    path.unlink(missing_ok=True)
    np.save(path, array, allow_pickle=False)


def add_reward_column(path: str | Path, name: str, rewards: np.ndarray, info: dict[str, Any]) -> Path:
    """Store ``reward_<name>.npy`` next to the dataset's arrays and record it in meta.json."""
    root = Path(path)
    meta = json.loads((root / META_FILE).read_text())
    n = int(meta["transitions"])
    r = np.ascontiguousarray(rewards, dtype=np.float32)
    if r.shape != (n,):
        raise DatasetError(f"reward column {name!r} has shape {r.shape}, the dataset has {n} transitions")
    if not np.isfinite(r).all():
        raise DatasetError(f"reward column {name!r} holds NaN or Inf")
    _save_new(reward_column_file(root, name), r)
    meta.setdefault("reward_columns", {})[name] = info
    (root / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
    return root


def add_observation_view(path: str | Path, name: str, observations: np.ndarray, next_observations: np.ndarray,
                         info: dict[str, Any]) -> Path:
    """Store ``observations_<name>.npy`` and ``next_observations_<name>.npy`` (same shape as the dataset's own) next
    to the dataset's arrays and record the view in meta.json."""
    root = Path(path)
    meta = json.loads((root / META_FILE).read_text())
    shape = tuple(meta["fields"]["observations"]["shape"])
    views = {"observations": observations, "next_observations": next_observations}
    for field, value in views.items():
        a = np.ascontiguousarray(value, dtype=np.float32)
        if a.shape != shape:
            raise DatasetError(f"observation view {name!r}: {field} has shape {a.shape}, the dataset's have {shape}")
        if not np.isfinite(a).all():
            raise DatasetError(f"observation view {name!r}: {field} holds NaN or Inf")
        views[field] = a
    for field, a in views.items():
        _save_new(root / _VIEW_FILES[field].format(name), a)
    meta.setdefault("observation_views", {})[name] = info
    (root / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
    return root
