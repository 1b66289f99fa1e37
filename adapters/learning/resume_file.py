"""What the reward learner's and the trainer's resume points share: the data fingerprint, the atomic
write, and the checks a file must pass before a run continues from it."""
from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

RESUME_FILE = "resume.pt"
"""Name of the resume points the reward learner and the trainer write in their output directory."""


def fingerprint(named: Iterable[tuple[str, np.ndarray]]) -> str:
    """sha256 over (name, array) pairs in the given order, shapes and dtypes included."""
    h = hashlib.sha256()
    for name, a in named:
        a = np.ascontiguousarray(a)
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_atomic(path: Path, blob: dict[str, Any]) -> None:
    import torch  # here: the cluster node reads RESUME_FILE without torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(blob, tmp)
    tmp.replace(path)  # a kill while writing leaves the previous point intact


def load_checked(path: Path, fmt: str, wanted: dict[str, Any], fingerprint: str, what_differs: str,
                 comparable: Callable[[dict[str, Any]], dict[str, Any]]) -> tuple[dict[str, Any] | None, str]:
    """(the file's contents, ""), (None, "") when there is none, or (None, why it cannot be used).

    ``comparable`` turns the saved config into the form ``wanted`` is in (drops unchecked fields, fills
    defaults); it may raise TypeError or ValueError for a config this version cannot read."""
    import torch

    path = Path(path)
    if not path.exists():
        return None, ""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or foreign file: start afresh, say why
        return None, f"unreadable resume point {path}: {exc}"
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        return None, f"{path} is not a {fmt} file"
    try:
        saved = comparable(dict(blob["config"]))
    except (TypeError, ValueError) as exc:
        return None, f"resume point {path} has a config this version cannot read: {exc}"
    if saved != wanted:
        changed = sorted(k for k in set(saved) | set(wanted) if saved.get(k) != wanted.get(k))
        return None, f"resume point {path} has another config ({', '.join(changed)})"
    if blob["fingerprint"] != fingerprint:
        return None, f"resume point {path} was made on {what_differs}"
    return blob, ""


def progress_of(path: Path) -> tuple[int, int, float] | None:
    """(steps done, steps in all, seconds the run has trained) of a reward learner's or a trainer's resume point
    (they name the length ``steps`` and ``max_steps``, the clock ``train_s`` and ``time_s``); None when the file
    cannot be read as one. Only for reports: nothing here checks that the point fits a run."""
    import torch

    try:
        blob = torch.load(Path(path), map_location="cpu", weights_only=True)
        config = blob["config"]
        total = config.get("steps", config.get("max_steps"))
        seconds = blob.get("train_s", blob.get("time_s"))
        return int(blob["step"]), int(total), float(seconds)
    except Exception:  # a file being replaced, truncated or foreign: the report says so rather than fails
        return None
