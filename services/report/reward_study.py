"""The reward-selection study's table and plot (``deploy/reward_study.sh``): each reward variant's own metrics
(held-out accuracy, the validation accuracy it was kept on, the collision-vs-goal AUC) next to the test success of
the IQL policy trained on it, and a plot of each metric against that success.

    python -m services.report.reward_study STUDY_DIR     # writes study.json, study.md, study.png there

A variant is a ``reward-NAME`` directory (its ``report.json``) with the JSON results of its policy's training and test,
``iql-NAME.json`` and ``eval-NAME.json`` (what the script's ``splc train`` and ``splc evaluate`` print), and
``eval-sK-NAME.json`` for each further IQL seed K on the same reward (the script's ``IQL_SEEDS``). Variants whose
policy has not been evaluated yet are listed without a success, so the table can be read while the study runs.
"""
from __future__ import annotations

import json
import re
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from services.reward_learner.service import REPORT_FILE

METRICS = (("heldout_accuracy", "held-out accuracy (200 queries)"),
           ("validation_accuracy", "validation accuracy of the kept state"),
           ("auc_collision_vs_goal", "collision-vs-goal AUC (whole dataset)"))
"""Reward metrics the plot sets against policy success: what a selection rule could read, and the held-out split."""


def _read(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _int(value: Any) -> int | None:
    return None if value is None else int(value)  # the trainer's metrics are floats, a step is not


def variant_row(study: Path, name: str) -> dict[str, Any]:
    """One variant's figures (None where a step has not finished)."""
    report = _read(study / f"reward-{name}" / REPORT_FILE) or {}
    config = report.get("config", {})
    train = (_read(study / f"iql-{name}.json") or {}).get("metrics", {})
    test = _read(study / f"eval-{name}.json") or {}
    others = {}
    for f in study.glob(f"eval-s*-{name}.json"):
        seed = re.fullmatch(rf"eval-s(\d+)-{re.escape(name)}\.json", f.name)
        result = _read(f) if seed else None
        if result is not None and result.get("success") is not None:
            others[int(seed.group(1))] = result["success"]
    successes = [test["success"], *others.values()] if test.get("success") is not None else []
    return {"variant": name, "action_frame": config.get("action_frame"), "selection": report.get("selection"),
            "batch_size": config.get("batch_size"), "ensemble": config.get("ensemble"),
            "reward_steps": report.get("steps"), "selected_step": report.get("selected_step"),
            "heldout_accuracy": report.get("heldout_accuracy"), "validation_accuracy": report.get("validation_accuracy"),
            "selected_auc": report.get("selected_auc"), "auc_collision_vs_goal": report.get("auc_collision_vs_goal"),
            "policy_kept_step": _int(train.get("selected_step")), "validation_success": train.get("selected_success"),
            "success": test.get("success"), "collision": test.get("collision"), "timeout": test.get("timeout"),
            "other_seeds": dict(sorted(others.items())),
            "mean_success": statistics.fmean(successes) if successes else None}


def study_rows(study: Path) -> list[dict[str, Any]]:
    """Every variant of ``study``, in name order."""
    names = sorted(p.name.removeprefix("reward-") for p in study.glob("reward-*") if p.is_dir())
    return [variant_row(study, n) for n in names]


def _fmt(value: Any, pct: bool = False) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{100 * value:.1f}%" if pct else f"{value:.3f}"
    return str(value)


def study_markdown(rows: Sequence[dict[str, Any]]) -> str:
    head = ("| variant | actions | batch (members) | kept by | reward steps (kept) | held-out acc. | validation acc. |"
            " AUC (dataset) | IQL kept step | test success | collision | other IQL seeds | mean success |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        others = ", ".join(f"s{k} {_fmt(v, True)}" for k, v in r["other_seeds"].items()) or "-"
        mean = _fmt(r["mean_success"], True) if r["other_seeds"] else "-"
        lines.append(f"| {r['variant']} | {_fmt(r['action_frame'])} | {_fmt(r['batch_size'])} ({_fmt(r['ensemble'])}) | "
                     f"{_fmt(r['selection'])} | {_fmt(r['reward_steps'])} ({_fmt(r['selected_step'])}) | "
                     f"{_fmt(r['heldout_accuracy'])} | {_fmt(r['validation_accuracy'])} | {_fmt(r['auc_collision_vs_goal'])} | "
                     f"{_fmt(r['policy_kept_step'])} | {_fmt(r['success'], True)} | {_fmt(r['collision'], True)} | "
                     f"{others} | {mean} |")
    return "\n".join(lines) + "\n"


def study_figure(rows: Sequence[dict[str, Any]], path: Path, curves: dict[str, list[list[Any]]] | None = None) -> Path:
    """One panel per reward metric: the metric (x) against the policy's test success (y), a labelled point per variant;
    with ``curves`` (variant -> its reward training's history), a last panel of the label-free AUC (solid) and the
    validation accuracy (dashed) over the reward's training steps."""
    panels = len(METRICS) + (1 if curves else 0)
    fig = Figure(figsize=(4.2 * panels, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    done = [r for r in rows if r["success"] is not None]
    if curves:
        ax = fig.add_subplot(1, panels, panels)
        for k, (name, history) in enumerate(sorted(curves.items())):
            logged = [h for h in history if len(h) > 5]
            colour = f"C{k % 10}"
            ax.plot([h[0] for h in logged], [h[5] for h in logged], color=colour, label=name)
            ax.plot([h[0] for h in logged if h[3] is not None], [h[3] for h in logged if h[3] is not None], color=colour,
                    linestyle="--")
        ax.set_xlabel("reward training step")
        ax.set_ylabel("AUC (solid), validation accuracy (dashed)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    for i, (key, label) in enumerate(METRICS):
        ax = fig.add_subplot(1, panels, i + 1)
        points = [(r[key], 100 * r["success"], r["variant"]) for r in done if r[key] is not None]
        ax.scatter([p[0] for p in points], [p[1] for p in points], color="tab:blue")
        for x, y, name in points:
            ax.annotate(name, (x, y), textcoords="offset points", xytext=(4, 3), fontsize=8)
        ax.set_xlabel(label)
        ax.set_ylabel("IQL test success (%)" if i == 0 else "")
        ax.grid(alpha=0.3)
    fig.suptitle("Reward variants on the paper's labels: reward metric against the IQL policy's success (one seed)")
    fig.savefig(path, dpi=120)
    return path


def write_study(study: Path) -> dict[str, Path]:
    rows = study_rows(study)
    if not rows:
        raise FileNotFoundError(f"{study}: no reward-* variant directory")
    (study / "study.json").write_text(json.dumps(rows, indent=2))
    (study / "study.md").write_text(study_markdown(rows))
    curves = {r["variant"]: (_read(study / f"reward-{r['variant']}" / REPORT_FILE) or {}).get("history", []) for r in rows}
    figure = study_figure(rows, study / "study.png", {k: v for k, v in curves.items() if any(len(h) > 5 for h in v)})
    return {"json": study / "study.json", "markdown": study / "study.md", "figure": figure}


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1 or not Path(args[0]).is_dir():
        print("usage: python -m services.report.reward_study STUDY_DIR (a deploy/reward_study.sh output directory)")
        return 2
    try:
        paths = write_study(Path(args[0]))
    except FileNotFoundError as exc:
        print(f"reward_study: {exc}")
        return 2
    print(Path(paths["markdown"]).read_text(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
