"""Preference datasets on disk, built from recordings of the labeller's query stream.

    DIR/preferences.npz    obs0, act0, obs1, act1 (M, L, ...), y (M, 2), start0/1, episode0/1, alpha, branch
    DIR/preferences.json   label set id, method, dataset id, label statistics, query count
"""
from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from adapters.recording import iter_contracts
from contracts import LabelSetFinished, PreferenceQuery


def queries_from_recordings(paths: Iterable[str | Path]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    paths = list(paths)
    queries = {m.index: m for _r, m in iter_contracts(paths, PreferenceQuery)}
    finished = [m for _r, m in iter_contracts(paths, LabelSetFinished)]
    if not queries:
        raise ValueError("no PreferenceQuery messages in the recordings")
    if not finished:
        raise ValueError("the recordings hold no LabelSetFinished: the label set is incomplete")
    done = finished[-1]
    ordered = [queries[i] for i in sorted(queries)]
    if len(ordered) != done.queries or sorted(queries) != list(range(done.queries)):
        raise ValueError(f"the recordings hold {len(ordered)} queries of {done.queries}: some are missing")
    arrays = {
        "obs0": np.stack([q.obs0 for q in ordered]), "act0": np.stack([q.act0 for q in ordered]),
        "obs1": np.stack([q.obs1 for q in ordered]), "act1": np.stack([q.act1 for q in ordered]),
        "y": np.array([[q.y0, q.y1] for q in ordered]), "alpha": np.array([q.alpha for q in ordered]),
        "start0": np.array([q.start0 for q in ordered]), "start1": np.array([q.start1 for q in ordered]),
        "episode0": np.array([q.episode0 for q in ordered]), "episode1": np.array([q.episode1 for q in ordered]),
        "branch": np.array([q.branch for q in ordered]),
    }
    meta = {"label_set": done.label_set, "method": done.method, "dataset": done.dataset, "queries": done.queries,
            "stats": done.stats, "length": int(arrays["obs0"].shape[1])}
    return arrays, meta


ARRAYS_FILE = "preferences.npz"
"""A preference dataset's arrays (the queries, their labels and where they come from)."""
META_FILE = "preferences.json"
"""A preference dataset's description (label set, method, dataset id, statistics, segment length)."""
FILES = (ARRAYS_FILE, META_FILE)


def is_preferences(directory: str | Path) -> bool:
    """Whether ``directory`` holds a preference dataset."""
    return (Path(directory) / ARRAYS_FILE).exists()


def save(directory: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    np.savez(d / ARRAYS_FILE, **arrays)
    (d / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True))
    return d


def load(directory: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    d = Path(directory)
    if not is_preferences(d):
        raise FileNotFoundError(f"{d} holds no {ARRAYS_FILE} (run splc label first)")
    with np.load(d / ARRAYS_FILE, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, json.loads((d / META_FILE).read_text())
