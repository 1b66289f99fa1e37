"""Agreement of a labelling session: between annotators, and between people and the SPLC criteria.

Kappa is scikit-learn's Cohen's kappa over the three answers (left, right, equal). Between
annotators it is computed for every two who share at least two pairs, and summarised as their
mean (Light's kappa). People against SPLC: every standing label against SPLC's label of the same
pair, pooled and per annotator, and split by the criterion that decided SPLC's label (its branch:
collision, progress, final_distance, neutral). Kappa is None where it is undefined (fewer than
two pairs, or both sides always giving one and the same answer).
"""
from __future__ import annotations

import itertools
import warnings
from collections import defaultdict
from pathlib import Path
from typing import Any

from services.label_ui.session import read_events, read_session_info
from splc_domain.preferences.annotation import CHOICE_LABELS, AnnotationBook

ANSWERS = sorted(CHOICE_LABELS.values())


def cohen_kappa(a: list[int], b: list[int]) -> float | None:
    if len(a) < 2:
        return None
    from sklearn.metrics import cohen_kappa_score

    with warnings.catch_warnings():  # undefined kappa (one answer on both sides) comes back as nan with a warning
        warnings.simplefilter("ignore")
        k = float(cohen_kappa_score(a, b, labels=ANSWERS))
    return None if k != k else k


def _compare(a: list[int], b: list[int]) -> dict[str, Any]:
    n = len(a)
    return {"n": n, "agreement": (sum(x == y for x, y in zip(a, b)) / n) if n else None, "kappa": cohen_kappa(a, b)}


def session_agreement(out: Path) -> dict[str, Any]:
    """Agreement figures of the labelling session in ``out`` (a ``splc label-ui --out`` directory)."""
    info = read_session_info(out)
    pairs = len(info["start0"])
    book = AnnotationBook.replay(pairs, 1, read_events(Path(out) / "events.jsonl"))
    given: dict[str, dict[int, int]] = defaultdict(dict)  # annotator -> pair -> label value
    for a in book.labels():
        given[a.annotator][a.pair] = CHOICE_LABELS[a.choice]  # type: ignore[index]  # labels() has no skips
    between = []
    for x, y in itertools.combinations(sorted(given), 2):
        common = sorted(set(given[x]) & set(given[y]))
        if common:
            between.append({"annotators": [x, y], **_compare([given[x][p] for p in common], [given[y][p] for p in common])})
    kappas = [b["kappa"] for b in between if b["kappa"] is not None]
    splc = info["splc_label"]
    branch = info["splc_branch"]
    pooled_h, pooled_s = [], []
    by_branch: dict[str, tuple[list[int], list[int]]] = defaultdict(lambda: ([], []))
    per_annotator = {}
    for who, answers in sorted(given.items()):
        h = [answers[p] for p in sorted(answers)]
        s = [splc[p] for p in sorted(answers)]
        per_annotator[who] = _compare(h, s)
        pooled_h += h
        pooled_s += s
        for p in sorted(answers):
            by_branch[branch[p]][0].append(answers[p])
            by_branch[branch[p]][1].append(splc[p])
    return {
        "dataset": info["dataset"], "pairs": pairs, "labels": len(book.labels()), "annotators": sorted(given),
        "between_annotators": {"pairs_of_annotators": between, "mean_kappa": sum(kappas) / len(kappas) if kappas else None},
        "people_vs_splc": {"all": _compare(pooled_h, pooled_s), "by_annotator": per_annotator,
                           "by_criterion": {k: _compare(*v) for k, v in sorted(by_branch.items())}},
    }
