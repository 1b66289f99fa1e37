"""Does a learned reward beat a baseline reward? The paper's claim, cell by cell of Table III, answered over seeds.

Two methods' cells with the same algorithm and RL seed share the dataset, the test cases and the seed, so the
question is asked of the per-seed differences (paired), not of two means whose intervals happen to overlap: the mean
difference in success points and its 95% Student-t interval. The verdict says what that interval allows: ``ahead``
(it lies above zero), ``behind`` (below), ``undecided`` (it holds zero, or fewer than two seeds are shared)."""
from __future__ import annotations

import math
from typing import Any

from services.report.tables import mean_ci95

LEARNED = "splc"
BASELINES = ("hr", "hpr", "rpr")


def paired_differences(cells: list[dict[str, Any]], learned: str = LEARNED,
                       baselines: tuple[str, ...] = BASELINES, metric: str = "success") -> list[dict[str, Any]]:
    """One entry per (algorithm, baseline) that has cells of both ``learned`` and the baseline: the seeds both
    have, ``learned`` minus baseline per seed (``metric``, a rate: shown in points by the table), their mean and the
    half-width of its 95% interval (nan for one seed), and the verdict. Cells as in ``compare.json``: ``method``,
    ``algo``, ``seed`` and ``eval``."""
    by_cell = {(c["method"], c["algo"], int(c["seed"])): c["eval"].get(metric) for c in cells}
    out = []
    for algo in dict.fromkeys(c["algo"] for c in cells):  # in the table's order
        for base in baselines:
            # the seeds where both cells have a figure, so that seeds and differences stay aligned
            seeds = sorted(s for (m, a, s), v in by_cell.items()
                           if m == learned and a == algo and _number(v) and _number(by_cell.get((base, algo, s))))
            diffs = [float(by_cell[(learned, algo, s)]) - float(by_cell[(base, algo, s)]) for s in seeds]
            if not diffs:
                continue
            mean, half = mean_ci95(diffs)
            out.append({"algo": algo, "learned": learned, "baseline": base, "metric": metric, "seeds": seeds,
                        "differences": diffs, "mean": mean, "ci95": half, "verdict": _verdict(mean, half)})
    return out


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _verdict(mean: float, half: float) -> str:
    if not math.isfinite(half):
        return "undecided"
    if mean - half > 0:
        return "ahead"
    if mean + half < 0:
        return "behind"
    return "undecided"


def pairs_markdown(pairs: list[dict[str, Any]]) -> str:
    """``pairs`` as a table in success points, with a line on how to read it; empty for no pairs."""
    if not pairs:
        return ""
    lines = ["| learned vs baseline | algorithm | seeds | difference per seed (points) | mean ± 95% CI (points) | verdict |",
             "|---|---|---|---|---|---|"]
    for p in pairs:
        per_seed = ", ".join(f"{d * 100:+.1f}" for d in p["differences"])
        ci = f" ± {p['ci95'] * 100:.1f}" if math.isfinite(p["ci95"]) else ""
        lines.append(f"| {p['learned'].upper()} vs {p['baseline'].upper()} | {p['algo'].upper()} | "
                     f"{', '.join(map(str, p['seeds']))} | {per_seed} | {p['mean'] * 100:+.1f}{ci} | {p['verdict']} |")
    return ("\n".join(lines) + "\n\nPaired by RL seed (the two cells of a seed share the data, the test cases and the "
            "seed): the learned reward's success minus the baseline's, in percentage points. ahead / behind: the 95% "
            "interval lies above / below zero; undecided: it holds zero, or only one seed is shared.\n")
