"""Publishes the labelled queries of one label set on a lossless stream, then LabelSetFinished.

Methods: ``splc`` (the social preference feedback mechanism), ``hpr`` (a
simulated human-style annotator on the same pairs), ``human`` (labels read from
a JSON-lines file of ``{"start0": row, "start1": row, "label": 0 | 1 | -1}``).
A recording of the stream is the preference dataset.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from adapters.dataset_store import is_dataset, load
from contracts import LabelSetFinished, PreferenceQuery, keys
from services.runtime import ConfigError, Service, ServiceConfig, opt
from splc_domain.preferences import SegmentPairs, Segment, TeacherParams, load_human_labels
from splc_domain.preferences.labelling import LabelRequest, LabelledQueries, draw_pairs, label, too_few_pairs


@dataclasses.dataclass(frozen=True)
class LabellerConfig(ServiceConfig):
    dataset: str = ""
    """Dataset directory (from splc collect or splc dataset build)."""
    method: str = opt("splc", choices=("splc", "hpr", "human"))
    """splc: social preference criteria; hpr: simulated annotator (Boltzmann beta, mistakes, myopia); human: labels from human_labels."""
    queries: int = opt(2000, ge=1)
    """Number of labelled queries (the paper: 2000)."""
    sampling: str = opt("reference", choices=("reference", "uniform"))
    """reference: one pair per 5 consecutive episodes (e = 0 mod 5 and e+1); uniform: random pairs of random windows."""
    length: int = opt(15, ge=2, le=100)
    """Segment length L."""
    rules: str = opt("paper", choices=("paper", "reference"))
    """SPLC rule set: the paper's (default) or the reference code's variants."""
    seed: int = opt(0, ge=0)
    """Seed of the pair sampling (SPLC and HPR with the same seed label the same pairs)."""
    teacher_beta: float = opt(1.0, gt=0)
    """HPR: Boltzmann rationality."""
    teacher_gamma: float = opt(0.9, gt=0, le=1)
    """HPR: myopia (later steps weigh more)."""
    teacher_mistake: float = opt(0.1, ge=0, le=1)
    """HPR: probability of flipping a label."""
    human_labels: str = ""
    """JSON-lines file of human labels for method human (or a splc label-ui session directory)."""
    require_recorder: bool = True
    """Wait for a recorder on the query stream before publishing (no query is lost at start)."""
    start_timeout_s: float = opt(60.0, gt=0)
    """How long to wait for the recorder."""
    exit_when_done: bool = False
    """Exit after publishing (otherwise stay up until stopped)."""

    def validate(self) -> None:
        if not self.dataset:
            raise ConfigError("dataset: give the dataset directory")
        if not is_dataset(self.dataset):
            raise ConfigError(f"dataset: {self.dataset!r} is not a dataset directory (no meta.json)")
        if self.method == "human" and not self.human_labels:
            raise ConfigError("human_labels: needed with method = human")


HUMAN_LABELS_FILE = "human_labels.jsonl"
"""A labelling session's answers as JSON lines ``{start0, start1, label}`` (``splc label-ui --out`` writes it)."""


def human_label_file(path: str | Path) -> Path:
    """The JSON-lines file of human labels that ``path`` names: the file itself, or a ``splc label-ui --out``
    directory's human_labels.jsonl."""
    p = Path(path)
    return p / HUMAN_LABELS_FILE if p.is_dir() else p


def read_human_labels(path: str | Path, dataset_id: str, transitions: int, length: int) -> list[dict[str, object]]:
    """The rows of a human label file, checked against the dataset they must index into: a row that names its
    dataset (the labelling page's do) must name this one, and every segment must lie inside it."""
    file = human_label_file(path)
    try:
        text = file.read_text()
    except OSError as exc:
        raise ConfigError(f"human_labels: cannot read {file} ({exc.strerror or exc})") from None
    rows = []
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"human_labels: {file} line {i} is not JSON ({exc.msg})") from None
        if not isinstance(row, dict):
            raise ConfigError(f"human_labels: {file} line {i} is not an object")
        if "dataset" in row and row["dataset"] != dataset_id:
            raise ConfigError(f"human_labels: {file} holds labels of dataset {row['dataset']}, not of this one ({dataset_id})")
        for key in ("start0", "start1"):
            v = row.get(key)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= transitions - length:
                raise ConfigError(f"human_labels: {file} line {i}: {key} {v!r} is not a segment start of this dataset "
                                  f"(0..{transitions - length})")
        rows.append(row)
    if not rows:
        raise ConfigError(f"human_labels: {file} holds no labels")
    return rows


def human_queries(arrays: dict[str, np.ndarray], rows: list[dict[str, object]], length: int) -> LabelledQueries:
    y = load_human_labels(rows)
    episode = np.asarray(arrays["episode"])
    pairs = SegmentPairs.from_pairs([(Segment(int(episode[r["start0"]]), int(r["start0"]), length),
                                      Segment(int(episode[r["start1"]]), int(r["start1"]), length)) for r in rows], length)
    return LabelledQueries(pairs, np.asarray(y, dtype=np.float64), ("human",) * len(rows), np.zeros(len(rows)), {}, {"queries": float(len(rows))})


class LabellerService(Service[LabellerConfig]):
    """Labels segment pairs of an offline dataset and publishes them as PreferenceQuery messages."""

    kind = "labeller"
    Config = LabellerConfig

    def setup(self) -> None:
        cfg = self.config
        data = load(cfg.dataset)
        self.arrays, self.dt, self.dataset = data.arrays, data.dt, data.id
        self.label_set = f"{cfg.method}-{self.dataset}-q{cfg.queries}-L{cfg.length}-{cfg.sampling}-{cfg.rules}-s{cfg.seed}"
        self.pub = self.bus.publisher(PreferenceQuery, keys.stream(cfg.robot, PreferenceQuery.STREAM))
        self.done_pub = self.bus.publisher(LabelSetFinished, keys.stream(cfg.robot, LabelSetFinished.STREAM))
        self.published = 0

    def _label(self) -> LabelledQueries:
        cfg = self.config
        if cfg.method == "human":
            rows = read_human_labels(cfg.human_labels, self.dataset, len(self.arrays["episode"]), cfg.length)
            return human_queries(self.arrays, rows, cfg.length)
        teacher = TeacherParams(beta=cfg.teacher_beta, gamma=cfg.teacher_gamma, eps_mistake=cfg.teacher_mistake)
        request = LabelRequest(cfg.method, cfg.queries, cfg.sampling, cfg.length, cfg.rules, cfg.seed, teacher)
        pairs = draw_pairs(self.arrays, request)
        if len(pairs) < cfg.queries:  # a setting this dataset cannot serve: no retry helps (exit 2, as a bad config)
            raise ConfigError(f"queries: {too_few_pairs(len(pairs), request)}")
        return label(self.arrays, request, self.dt, pairs)

    def run(self) -> None:
        cfg = self.config
        if cfg.require_recorder and not self.pub.wait_for_subscribers(cfg.start_timeout_s, self.stopping):
            self.message = "no recorder subscribed"
            self.log.error("nobody subscribed to the query stream within %.0f s", cfg.start_timeout_s)
            self.stopping.wait()
            return
        lq = self._label()
        obs, act = self.arrays["observations"], self.arrays["actions"]
        L = lq.pairs.length
        for i in range(len(lq.pairs)):
            if self.stopping.is_set():
                return
            s0, s1 = int(lq.pairs.starts(0)[i]), int(lq.pairs.starts(1)[i])
            self.pub.publish(PreferenceQuery(
                index=i, label_set=self.label_set, method=cfg.method, dataset=self.dataset, start0=s0, start1=s1,
                episode0=int(lq.pairs.episode0[i]), episode1=int(lq.pairs.episode1[i]),
                obs0=obs[s0:s0 + L], act0=act[s0:s0 + L], obs1=obs[s1:s1 + L], act1=act[s1:s1 + L],
                y0=float(np.clip(lq.y[i, 0], 0, 1)), y1=float(np.clip(lq.y[i, 1], 0, 1)), branch=lq.branch[i],
                alpha=float(lq.alpha[i]), features={k: float(v[i]) for k, v in lq.features.items()}))
            self.published += 1
        self.done_pub.publish(LabelSetFinished(label_set=self.label_set, method=cfg.method, dataset=self.dataset,
                                               queries=self.published, stats=lq.stats))
        self.message = f"published {self.published} queries of {self.label_set}"
        self.log.info("%s; statistics: %s", self.message, json.dumps(lq.stats))
        if not cfg.exit_when_done:
            self.stopping.wait()

    def detail(self) -> dict[str, float]:
        return {"published": float(getattr(self, "published", 0))}
