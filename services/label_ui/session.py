"""A labelling session on disk: the pairs, the event log (the truth) and the outputs made from it.

    DIR/session.json        dataset (path, content id), sampling settings, the pairs, SPLC's labels for them
    DIR/events.jsonl        every answer as given (appended and fsync'd before the page hears "saved")
    DIR/human_labels.jsonl  the standing labels, one row per (pair, annotator): what ``splc label --method human`` reads
    DIR/preferences.npz     the preference dataset ``splc reward train --labels DIR`` reads (and preferences.json)

A killed server loses nothing: the log is written before an answer is acknowledged, and a restart
replays it (an event cut off mid-line by the kill was never acknowledged and is dropped). The two
outputs are rewritten from the log, each atomically (a temporary file renamed over the old one);
the preference dataset at most once a second while people label, and on every start and stop.
"""
from __future__ import annotations

import json
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from adapters import dataset_store, preference_store
from contracts.errors import SplcError
from services.label_ui.scenes import segment_scene
from services.labeller.service import HUMAN_LABELS_FILE, LabellerConfig
from splc_domain.crowd.config import get_profile
from splc_domain.preferences.annotation import CHOICE_LABELS, AnnotationBook
from splc_domain.preferences.labelling import LabelRequest, label
from splc_domain.preferences.teacher import load_human_labels

FORMAT = "splc-label-ui/1"
PREFERENCES_EVERY_S = 1.0


class SessionError(SplcError, ValueError):
    """The session directory cannot be used with this dataset or these settings; the message says why."""


@dataclass(frozen=True)
class SessionSettings:
    """How the pairs are drawn (as ``splc label``: same sampler, same seed, same pairs) and how often each is wanted."""

    queries: int = 100
    sampling: str = LabellerConfig.sampling
    length: int = LabellerConfig.length
    rules: str = LabellerConfig.rules
    seed: int = LabellerConfig.seed
    per_pair: int = 1

    def request(self) -> LabelRequest:
        return LabelRequest("splc", self.queries, self.sampling, self.length, self.rules, self.seed)


def _splc_choice(y0: float, y1: float) -> int:
    return CHOICE_LABELS["left"] if y0 > y1 else CHOICE_LABELS["right"] if y1 > y0 else CHOICE_LABELS["equal"]


def _write_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_events(path: Path) -> list[dict[str, Any]]:
    """The log's events; a last line without its newline (a write cut by a kill) is dropped."""
    if not path.exists():
        return []
    text = path.read_text()
    lines = text.split("\n")
    complete, tail = lines[:-1], lines[-1]  # tail is "" when the file ends with a newline
    events = []
    for i, line in enumerate(complete, 1):
        if not line.strip():
            continue
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise SessionError(f"{path}: line {i} is not JSON ({exc.msg})") from None
    if tail.strip():  # never acknowledged: cut it off so that the next append starts on a line of its own
        with open(path, "r+") as f:
            f.truncate(len(text.encode()) - len(tail.encode()))
    return events


def read_session_info(out: Path) -> dict[str, Any]:
    """``out/session.json`` of a labelling session, or SessionError saying why it is not one."""
    path = Path(out) / "session.json"
    try:
        info = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SessionError(f"{out}: not a labelling session ({exc.__class__.__name__}: {exc})") from None
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        raise SessionError(f"{out}: not a labelling session (format {info.get('format') if isinstance(info, dict) else None!r})")
    return info


class LabelSession:
    """The labelling session in ``out``: pairs of ``dataset`` sampled by ``settings``, answers from several people at once."""

    def __init__(self, dataset: Path, out: Path, settings: SessionSettings) -> None:
        try:
            self.data = dataset_store.load(dataset)
        except (dataset_store.DatasetError, FileNotFoundError, OSError) as exc:
            raise SessionError(f"{dataset}: not a dataset ({exc})") from None
        self.dataset, self.out, self.settings = Path(dataset).resolve(), Path(out), settings
        self.discomfort_m = get_profile(self.data.world).discomfort_dist
        self.out.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._looking: dict[str, int] = {}      # annotator -> the pair on their screen (not kept across restarts)
        self._info = self._open_session_file()
        self.pairs = len(self._info["start0"])
        self.book = AnnotationBook.replay(self.pairs, settings.per_pair, read_events(self.events_path))
        self._log = open(self.events_path, "a")
        self._dirty = threading.Event()
        self._closing = threading.Event()
        self._write_outputs(preferences=True)
        self._writer = threading.Thread(target=self._write_preferences_when_dirty, name="preferences-writer", daemon=True)
        self._writer.start()

    # ------------------------------------------------------------------ files

    @property
    def events_path(self) -> Path:
        return self.out / "events.jsonl"

    @property
    def labels_path(self) -> Path:
        return self.out / HUMAN_LABELS_FILE

    def _open_session_file(self) -> dict[str, Any]:
        path = self.out / "session.json"
        s = self.settings
        if path.exists():
            info = read_session_info(self.out)
            if info["dataset_id"] != self.data.id:
                raise SessionError(f"{self.out} holds labels of dataset {info['dataset_id']} ({info['dataset']}), "
                                   f"not of {self.dataset} ({self.data.id})")
            drawn = {k: info[k] for k in ("queries", "sampling", "length", "rules", "seed")}
            asked = {k: getattr(s, k) for k in drawn}
            if drawn != asked:
                changed = ", ".join(f"{k} {drawn[k]} (asked {asked[k]})" for k in drawn if drawn[k] != asked[k])
                raise SessionError(f"{self.out} was drawn with other settings: {changed}")
            return info
        if self.events_path.exists() or self.labels_path.exists():
            raise SessionError(f"{self.out} holds labels but no session.json: not a directory of this page's")
        try:
            lq = label(self.data.arrays, s.request(), self.data.dt)
        except ValueError as exc:
            raise SessionError(f"{self.dataset}: {exc}") from None
        p = lq.pairs
        info = {"format": FORMAT, "dataset": str(self.dataset), "dataset_id": self.data.id, "world": self.data.world,
                "queries": s.queries, "sampling": s.sampling, "length": s.length, "rules": s.rules, "seed": s.seed,
                "start0": p.start0.tolist(), "start1": p.start1.tolist(),
                "episode0": p.episode0.tolist(), "episode1": p.episode1.tolist(),
                "splc_label": [_splc_choice(y0, y1) for y0, y1 in lq.y], "splc_branch": list(lq.branch),
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        _write_atomically(path, json.dumps(info))
        return info

    def label_rows(self) -> list[dict[str, Any]]:
        """The standing labels as ``splc label --method human`` reads them (Uni-RLHF's values), in the order given."""
        i = self._info
        return [{"pair": a.pair, "annotator": a.annotator, "label": CHOICE_LABELS[a.choice],
                 "start0": i["start0"][a.pair], "start1": i["start1"][a.pair],
                 "episode0": i["episode0"][a.pair], "episode1": i["episode1"][a.pair], "dataset": i["dataset_id"]}
                for a in self.book.labels() if a.choice is not None]

    def _write_outputs(self, preferences: bool) -> None:
        rows = self.label_rows()
        _write_atomically(self.labels_path, "".join(json.dumps(r) + "\n" for r in rows))
        if preferences:
            self._write_preferences(rows)

    def _write_preferences(self, rows: list[dict[str, Any]]) -> None:
        if not rows:
            return
        L = self.settings.length
        arr = self.data.arrays
        s0 = np.array([r["start0"] for r in rows], dtype=np.int64)
        s1 = np.array([r["start1"] for r in rows], dtype=np.int64)
        window = np.arange(L)
        y = load_human_labels(rows)
        arrays = {"obs0": np.asarray(arr["observations"][s0[:, None] + window]), "act0": np.asarray(arr["actions"][s0[:, None] + window]),
                  "obs1": np.asarray(arr["observations"][s1[:, None] + window]), "act1": np.asarray(arr["actions"][s1[:, None] + window]),
                  "y": y, "alpha": np.zeros(len(rows)), "start0": s0, "start1": s1,
                  "episode0": np.array([r["episode0"] for r in rows]), "episode1": np.array([r["episode1"] for r in rows]),
                  "branch": np.array(["human"] * len(rows))}
        meta = {"label_set": f"human-{self._info['dataset_id']}-q{self.settings.queries}-L{L}-{self.settings.sampling}-s{self.settings.seed}",
                "method": "human", "dataset": self._info["dataset_id"], "queries": len(rows), "length": L,
                "stats": {"queries": float(len(rows)), "annotators": float(len(self.book.annotators())),
                          "prefer0": float(sum(r["label"] == 0 for r in rows)), "prefer1": float(sum(r["label"] == 1 for r in rows)),
                          "equal": float(sum(r["label"] == -1 for r in rows))}}
        tmp = self.out / ".preferences.tmp"
        preference_store.save(tmp, arrays, meta)
        for name in preference_store.FILES:
            os.replace(tmp / name, self.out / name)
        tmp.rmdir()

    def _write_preferences_when_dirty(self) -> None:
        while not self._closing.is_set():
            self._dirty.wait()
            if self._closing.wait(PREFERENCES_EVERY_S):  # closing writes its own
                return
            self._dirty.clear()
            with self._lock:
                rows = self.label_rows()
            self._write_preferences(rows)

    def close(self) -> None:
        self._closing.set()
        self._dirty.set()
        self._writer.join(timeout=10)
        with self._lock:
            self._write_outputs(preferences=True)
            self._log.close()

    # ------------------------------------------------------------------ what the page asks

    def next_for(self, annotator: str) -> dict[str, Any]:
        """The pair ``annotator`` should see now (the one on their screen, if it still wants them) and their progress."""
        with self._lock:
            current = self._looking.get(annotator)
            others = {a: p for a, p in self._looking.items() if a != annotator}
            if current is not None and current not in self.book.answered_by(annotator):
                counts = self.book.label_counts()[current]
                if counts < self.settings.per_pair:
                    pair: int | None = current
                else:
                    pair = self.book.next_pair(annotator, others)
            else:
                pair = self.book.next_pair(annotator, others)
            if pair is None:
                self._looking.pop(annotator, None)
            else:
                self._looking[annotator] = pair
            return {"pair": pair, "progress": self.book.progress(annotator)}

    def scene(self, pair: int) -> dict[str, Any]:
        if not 0 <= pair < self.pairs:
            raise ValueError(f"pair: an index in [0, {self.pairs}), got {pair}")
        i, L, dt = self._info, self.settings.length, self.data.dt
        return {"pair": pair, "left": segment_scene(self.data.arrays, i["start0"][pair], L, dt, self.discomfort_m),
                "right": segment_scene(self.data.arrays, i["start1"][pair], L, dt, self.discomfort_m)}

    def answer(self, event: dict[str, Any]) -> dict[str, Any]:
        """Applies an answer (label, skip or undo), logs it durably, and says what it did."""
        with self._lock:
            e = self.book.check(event)
            if e["kind"] == "undo":
                e["pair"] = self.book.last_answer(e["annotator"]).pair  # type: ignore[union-attr]  # check() saw one
            e["t"] = round(time.time(), 3)
            self._log.write(json.dumps(e) + "\n")
            self._log.flush()
            os.fsync(self._log.fileno())
            self.book.apply(e)
            if e["kind"] == "undo":
                self._looking[e["annotator"]] = e["pair"]  # the page shows the pair taken back
            else:
                self._looking.pop(e["annotator"], None)
            self._write_outputs(preferences=False)
            self._dirty.set()
            return {"saved": e, "progress": self.book.progress(e["annotator"])}

    def summary(self) -> dict[str, Any]:
        with self._lock:
            return {"dataset": self._info["dataset"], "dataset_id": self._info["dataset_id"], "pairs": self.pairs,
                    "per_pair": self.settings.per_pair, "length": self.settings.length, "dt": self.data.dt,
                    "annotators": self.book.annotators(), "progress": self.book.progress()}
