"""Tables of the run directories: one evaluation's row, a pipeline's ``results.md``, Table III over
seeds (``compare.md``), next to the paper's numbers."""
from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

PAPER_TABLE_III: dict[str, tuple[float, float, float, float]] = {  # success, collision, timeout, time s
    "HR-IQL": (0.934, 0.062, 0.004, 11.95), "HPR-IQL": (0.932, 0.068, 0.000, 11.10),
    "RPR-IQL": (0.922, 0.078, 0.000, 11.06), "SPLC-IQL": (0.946, 0.054, 0.000, 11.37),
    "HR-CQL": (0.364, 0.636, 0.000, 11.05), "HPR-CQL": (0.826, 0.174, 0.000, 10.86),
    "RPR-CQL": (0.862, 0.138, 0.000, 10.75), "SPLC-CQL": (0.954, 0.046, 0.000, 11.18),
    "HR-TD3BC": (0.824, 0.130, 0.046, 13.70), "HPR-TD3BC": (0.622, 0.070, 0.308, 16.74),
    "RPR-TD3BC": (0.790, 0.126, 0.084, 14.63), "SPLC-TD3BC": (0.906, 0.074, 0.020, 11.90),
}
PAPER_BEHAVIOUR = (0.762, 0.236, 0.002, 11.70)  # the paper's behaviour policy: success, collision, timeout, time s
METRICS = ("success", "collision", "timeout", "nav_time_s", "discomfort", "min_separation_m")
_RATES = ("success", "collision", "timeout")  # shown as percentages
_FINE = ("discomfort", "min_separation_m")  # shown to 3 decimals


def plain(value: Any) -> Any:
    """``value`` as strict JSON data: paths and numpy scalars as text and numbers, a figure that is no finite
    number (NaN: a mean time of no success, a rate before its first step) as null, which every JSON reader takes."""
    return _finite(json.loads(json.dumps(value, default=str)))


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def paper_row(label: str) -> dict[str, float] | None:
    """The paper's Table III figures of ``label`` (e.g. ``SPLC-IQL``), or None."""
    v = PAPER_TABLE_III.get(label)
    return dict(zip(("success", "collision", "timeout", "nav_time_s"), v)) if v else None


def results_markdown(rows: list[dict[str, object]]) -> str:
    """Table III's columns, and a last one for success on the leg tracker's pedestrians when a row has it."""
    tracked = any("tracker_success" in r for r in rows)
    head = "| method | success | collision | timeout | time (s) | path (m) | discomfort | min sep. (m) | jerk (m/s³) |"
    head += " success on the tracker |\n" if tracked else "\n"
    head += "|---|---|---|---|---|---|---|---|---|" + ("---|\n" if tracked else "\n")
    lines = []
    for r in rows:
        f = lambda k: float("nan") if r.get(k) is None else float(r[k])  # type: ignore[arg-type]  # noqa: E731
        line = (f"| {r['method']} | {f('success'):.1%} | {f('collision'):.1%} | {f('timeout'):.1%} | {f('nav_time_s'):.2f} | "
                f"{f('path_length_m'):.2f} | {f('discomfort'):.3f} | {f('min_separation_m'):.3f} | {f('jerk'):.2f} |")
        if tracked:
            line += f" {f('tracker_success'):.1%} |" if "tracker_success" in r else "  |"
        lines.append(line)
    return head + "\n".join(lines) + "\n"


def mean_ci95(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95% confidence interval (Student's t over seeds; nan for one seed)."""
    from scipy import stats

    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if len(x) == 0:
        return float("nan"), float("nan")
    if len(x) == 1:
        return float(x[0]), float("nan")
    half = float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return float(x.mean()), half


def aggregate(cells: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (method, algo): mean and 95% CI half-width of each metric over the seeds that finished."""
    rows = []
    groups: dict[str, list[dict[str, Any]]] = {}
    for c in cells:
        groups.setdefault(c["label"], []).append(c)
    for label, group in groups.items():
        row: dict[str, Any] = {"method": label, "seeds": sorted(c["seed"] for c in group), "n": len(group)}
        for m in METRICS:
            mean, half = mean_ci95([c["eval"].get(m) for c in group])
            row[m], row[f"{m}_ci95"] = mean, half
        paper = paper_row(label)
        if paper:
            row["paper"] = paper
        rows.append(row)
    return rows


def _pm(mean: float, half: float, pct: bool, digits: int = 2) -> str:
    """``mean ± half`` (a percentage to one decimal, else ``digits`` decimals); "-" for no value, no ± for one seed."""
    if not math.isfinite(mean):
        return "-"
    if pct:
        return f"{mean * 100:.1f}%" + (f" ± {half * 100:.1f}" if math.isfinite(half) else "")
    return f"{mean:.{digits}f}" + (f" ± {half:.{digits}f}" if math.isfinite(half) else "")


def table_markdown(rows: list[dict[str, Any]], rewards: dict[str, dict[str, float]], behaviour: dict[str, Any] | None) -> str:
    out = ["| method | seeds | success | collision | timeout | time (s) | discomfort | min sep. (m) "
           "| paper success | paper coll. | paper timeout | paper time (s) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        p = r.get("paper")
        paper = (f"{p['success']:.1%} | {p['collision']:.1%} | {p['timeout']:.1%} | {p['nav_time_s']:.2f}" if p else "- | - | - | -")
        ours = " | ".join(_pm(r.get(m, float("nan")), r.get(f"{m}_ci95", float("nan")), m in _RATES, 3 if m in _FINE else 2)
                          for m in METRICS)
        out.append(f"| {r['method']} | {r['n']} | {ours} | {paper} |")
    if behaviour:
        ours = " | ".join(_pm(float("nan") if behaviour.get(m) is None else float(behaviour[m]), float("nan"), m in _RATES,
                              3 if m in _FINE else 2) for m in METRICS)
        out.append(f"| behaviour (dataset policy) | - | {ours} | "
                   + " | ".join(f"{v:.1%}" for v in PAPER_BEHAVIOUR[:3]) + f" | {PAPER_BEHAVIOUR[3]:.2f} |")
    text = "\n".join(out) + ("\n\nMeans over seeds ± the half-width of the 95% confidence interval (Student's t); paper: "
                             "Table III (one run; it gives no discomfort or separation). Discomfort: the share of time a "
                             "pedestrian is within the danger distance; min sep.: the smallest clearance (boundary to boundary) of an episode, mean over episodes.\n")
    if rewards:
        text += ("\n| reward | held-out accuracy | AUC collision vs goal | AUC episode returns | mean r, last 1 s before goal "
                 "| mean r, last 1 s before collision |\n|---|---|---|---|---|---|\n")
        for m, info in rewards.items():
            text += (f"| {m.upper()} | {_num(info, 'heldout_accuracy')} | {_num(info, 'auc_collision_vs_goal')} | "
                     f"{_num(info, 'auc_episode_return')} | "
                     f"{_num(info, 'mean_reward_goal_approach')} | {_num(info, 'mean_reward_before_collision')} |\n")
        text += "\nHR is handcrafted: it has no held-out preference accuracy (-).\n" if "hr" in rewards else ""
        text += ("\nAUC on the reward column the policies trained on (after normalisation; a rank statistic, so z-scoring does "
                 "not change it): of the steps in the last second before a goal over those before a collision, and of the "
                 "goal episodes' returns over the collision episodes'.\n")
    return text


def _num(info: dict[str, float], key: str) -> str:
    """A table cell: the value to 3 decimals, or "-" where the reward has no such figure (HR's held-out accuracy)."""
    v = info.get(key)
    return "-" if v is None or v != v else f"{v:.3f}"
