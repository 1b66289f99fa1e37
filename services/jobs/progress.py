"""Where a run directory stands: the steps it finished (``steps.json``) and those under way (their resume points).

A paper-size ``splc compare`` runs for days and over several sessions; this says, without the bus and without
touching the run, what is done, how far each unfinished training got and at what rate, so a user knows how
long the rest takes and whether a run is still moving (the age of its last resume point)."""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from contracts.errors import SplcError

class RunDirectoryError(SplcError, ValueError):
    """The directory is not a run directory (no steps.json, run.json or resumable training in it)."""


@dataclass(frozen=True)
class UnderWay:
    """A training with a resume point and no entry in steps.json."""

    step: str
    done: int
    total: int
    train_s: float
    age_s: float
    """Seconds since its last resume point was written."""

    @property
    def steps_per_s(self) -> float:
        return self.done / self.train_s if self.train_s > 0 else float("nan")

    @property
    def remaining_s(self) -> float:
        """The rest of the training at the rate so far (periodic evaluations included, the final test not)."""
        return (self.total - self.done) / self.steps_per_s if self.done else float("nan")


@dataclass(frozen=True)
class Started:
    """A training whose folder exists, with neither a resume point yet nor an entry in steps.json (or one that failed
    before its first point: ``age_s`` tells which)."""

    step: str
    age_s: float
    """Seconds since anything in its folder (its logs) was last written."""


def run_progress(root: Path, now: float | None = None) -> dict[str, Any]:
    """{"root", "config" (run.json, or {}), "finished": [{"step", "wall_s", "trained_s", "result"}],
    "under_way": [UnderWay], "started": [Started], "unreadable": [resume points that could not be read]}."""
    from adapters.learning.resume_file import RESUME_FILE, progress_of
    from services.jobs.cells import RESUMABLE
    from services.jobs.run_dir import CONFIG_FILE, STEPS_FILE

    root = Path(root)
    steps_file, config_file = root / STEPS_FILE, root / CONFIG_FILE
    resume_points = sorted(p for folder in RESUMABLE for p in (root / folder).glob(f"*/{RESUME_FILE}"))
    if not (steps_file.exists() or config_file.exists() or resume_points):
        raise RunDirectoryError(f"{root} is not a run directory (no steps.json, run.json or resume point)")
    steps, config = _json_or_empty(steps_file), _json_or_empty(config_file)
    now = time.time() if now is None else now
    under_way, unreadable = [], []
    for point in resume_points:
        name = RESUMABLE[point.parent.parent.name] + point.parent.name
        if name in steps:
            continue  # finished: a trainer keeps its last step's point
        try:
            written = point.stat().st_mtime  # before reading: a point deleted meanwhile (a cleared run) is skipped here
        except OSError:
            continue
        read = progress_of(point)
        if read is None:
            unreadable.append(str(point))
            continue
        done, total, train_s = read
        under_way.append(UnderWay(name, done, total, train_s, max(0.0, now - written)))
    with_points = {p.parent for p in resume_points}
    started = [Started(RESUMABLE[folder] + d.name, max(0.0, now - _last_written(d)))
               for folder in RESUMABLE for d in sorted((root / folder).glob("*/"))
               if d.is_dir() and d not in with_points and RESUMABLE[folder] + d.name not in steps]
    finished = [{"step": name, "wall_s": float(s.get("wall_s", float("nan"))), "trained_s": _trained_s(s),
                 "result": _result(s)} for name, s in steps.items()]
    return {"root": str(root.resolve()), "config": config, "finished": finished, "under_way": under_way,
            "started": started, "unreadable": unreadable}


def _number(mapping: object, key: str) -> float | None:
    """``mapping[key]`` as a float where ``mapping`` is a dict holding a number there (not a bool), else None."""
    value = mapping.get(key) if isinstance(mapping, dict) else None
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _trained_s(step: dict[str, Any]) -> float:
    """A training step's time over every run it took (resumed ones too), from its metrics: the trainer's history
    ``time_s``, the reward learner's ``train_seconds``; NaN for a step that is no training. ``wall_s`` is only the
    last run's."""
    for key in ("time_s", "train_seconds"):
        value = _number(step.get("metrics"), key)
        if value is not None:
            return value
    return float("nan")


def _result(step: dict[str, Any]) -> str | None:
    """What a finished step gave, in a few words, so a run that takes days can be read as its cells come in: an
    evaluation's test success, a policy's kept step and its validation success, a reward model's held-out accuracy;
    None for a step with no such figure (collect, label, relabel)."""
    success, collision = _number(step, "success"), _number(step, "collision")
    if success is not None:  # an evaluate step's entry is its results
        return f"test success {success:.1%}" + (f", collision {collision:.1%}" if collision is not None else "")
    metrics = step.get("metrics")
    kept, validation = _number(metrics, "selected_step"), _number(metrics, "selected_success")
    if kept is not None and validation is not None:
        return f"kept step {kept:,.0f} (validation success {validation:.1%})"
    heldout = _number(metrics, "heldout_accuracy")
    if heldout is not None and math.isfinite(heldout):
        return f"held-out accuracy {heldout:.3f}"
    return None


def _last_written(folder: Path) -> float:
    """The newest modification time of a file under ``folder`` (the folder's own where it holds none)."""
    times = []
    for p in folder.rglob("*"):
        try:
            if p.is_file():
                times.append(p.stat().st_mtime)
        except OSError:  # removed while we looked
            pass
    return max(times) if times else folder.stat().st_mtime


def _json_or_empty(path: Path) -> dict[str, Any]:
    if not path.exists():
        return {}
    try:
        return dict(json.loads(path.read_text()))
    except (OSError, ValueError, TypeError) as exc:
        raise RunDirectoryError(f"{path}: {exc}") from None


def progress_markdown(progress: dict[str, Any]) -> str:
    """The report as text: finished steps with their wall times, then the trainings under way."""
    lines = [f"run directory {progress['root']}"]
    config = progress["config"]
    if config:
        sizes = config.get("sizes", {})
        lines.append(f"world {config.get('world', '?')}; " + ", ".join(f"{k} {v:,}" if type(v) is int else f"{k} {v}"
                                                                    for k, v in sorted(sizes.items())))
    finished = progress["finished"]
    # each step's time over all its runs where its metrics know it (a resumed training), else its last run's wall time
    spent = [max((t for t in (f["wall_s"], f["trained_s"]) if math.isfinite(t)), default=0.0) for f in finished]
    hours = sum(spent) / 3600  # a step logged without either time counts none
    lines.append(f"finished ({len(finished)}, {hours:.1f} h):")
    width = max([len(f["step"]) for f in finished] + [len(u.step) for u in (*progress["under_way"], *progress["started"])] + [4])
    lines += [f"  {f['step']:<{width}}  {f['wall_s'] / 60:7.1f} min"
              + (f" (trained {f['trained_s'] / 60:.1f} min over its runs)" if f["trained_s"] > f["wall_s"] * 1.05 else "")
              + (f"; {f['result']}" if f.get("result") else "")
              for f in finished]
    lines.append(f"under way ({len(progress['under_way']) + len(progress['started'])}):")
    for u in progress["under_way"]:
        lines.append(f"  {u.step:<{width}}  step {u.done:,} of {u.total:,} ({u.done / max(u.total, 1):.0%}), "
                     f"{u.steps_per_s:.2f} steps/s, {u.remaining_s / 3600:.1f} h to go; "
                     f"last resume point {u.age_s / 60:.0f} min ago")
    lines += [f"  {t.step:<{width}}  started, no resume point yet; last written {t.age_s / 60:.0f} min ago"
              for t in progress["started"]]
    lines += [f"  unreadable resume point: {p}" for p in progress["unreadable"]]
    return "\n".join(lines) + "\n"
