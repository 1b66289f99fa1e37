"""``splc compare``: the paper's Table III, {HR, HPR, RPR, SPLC} x {IQL, CQL, TD3+BC} x seeds.

Every cell is a training job and an evaluation job (separate service processes over the
bus, as in ``splc pipeline``). The cells share what the paper's comparison shares: one
dataset, one label set per labelling method (SPLC's criteria; the simulated annotator for
HPR and RPR), one reward model per method and one relabelled dataset holding every reward
column. Seeds vary the policy's training (initialisation and minibatches), not the dataset
or the reward models, so the confidence intervals are over RL seeds.

``--workers N`` runs N cells at once, each under its own service names and robot
namespaces on the same bus, with ``threads`` torch threads per trainer (1 by default when
N > 1: two 1-thread trainers use two cores better than one 2-thread trainer with small
networks).
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Callable

import numpy as np

from services.pipeline import (PAPER_TABLE_III, SIZES, PipelineSizes, Run, _plain, manifest, run_config, shared_data,
                              train_and_evaluate)

METHODS = ("hr", "hpr", "rpr", "splc")
ALGOS = ("iql", "cql", "td3bc")
METRICS = ("success", "collision", "timeout", "nav_time_s", "discomfort", "min_separation_m")


@dataclasses.dataclass(frozen=True)
class CompareSpec:
    methods: tuple[str, ...] = METHODS
    algos: tuple[str, ...] = ("iql", "td3bc")
    seeds: tuple[int, ...] = (0, 1, 2)
    sizes: PipelineSizes = SIZES["quick"]
    world: str = "reference"
    workers: int = 1
    threads: int = 0   # torch threads per trainer; 0: 1 with several workers, else torch's default

    def __post_init__(self) -> None:
        for name, values, allowed in (("methods", self.methods, METHODS), ("algos", self.algos, ALGOS)):
            bad = [v for v in values if v not in allowed]
            if bad or not values:
                raise ValueError(f"{name}: {bad or 'empty'} not in {allowed}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds: need distinct seeds, got {self.seeds}")
        if self.workers < 1:
            raise ValueError(f"workers: at least 1, got {self.workers}")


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
        paper = PAPER_TABLE_III.get(label)
        if paper:
            row["paper"] = dict(zip(("success", "collision", "timeout", "nav_time_s"), paper))
        rows.append(row)
    return rows


def _pm(mean: float, half: float, pct: bool) -> str:
    if not math.isfinite(mean):
        return "-"
    scale, unit = (100.0, "%") if pct else (1.0, "")
    text = f"{mean * scale:.1f}{unit}" if pct else f"{mean:.2f}"
    return text + (f" ± {half * scale:.1f}" if pct and math.isfinite(half) else f" ± {half:.2f}" if math.isfinite(half) else "")


def table_markdown(rows: list[dict[str, Any]], rewards: dict[str, dict[str, float]], behaviour: dict[str, Any] | None) -> str:
    out = ["| method | seeds | success | collision | timeout | time (s) | paper success | paper coll. | paper timeout | paper time (s) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        p = r.get("paper")
        paper = (f"{p['success']:.1%} | {p['collision']:.1%} | {p['timeout']:.1%} | {p['nav_time_s']:.2f}" if p else "- | - | - | -")
        out.append(f"| {r['method']} | {r['n']} | {_pm(r['success'], r['success_ci95'], True)} | {_pm(r['collision'], r['collision_ci95'], True)} | "
                   f"{_pm(r['timeout'], r['timeout_ci95'], True)} | {_pm(r['nav_time_s'], r['nav_time_s_ci95'], False)} | {paper} |")
    if behaviour:
        out.append(f"| behaviour (dataset policy) | - | {behaviour['success']:.1%} | {behaviour['collision']:.1%} | {behaviour['timeout']:.1%} | "
                   f"{behaviour.get('nav_time_s') or float('nan'):.2f} | 76.2% | 23.6% | 0.2% | 11.70 |")
    text = "\n".join(out) + "\n\nMeans over seeds ± the half-width of the 95% confidence interval (Student's t); paper: Table III (one run).\n"
    if rewards:
        text += "\n| reward | held-out accuracy | AUC collision vs goal | mean r, last 1 s before goal | mean r, last 1 s before collision |\n|---|---|---|---|---|\n"
        for m, info in rewards.items():
            text += (f"| {m.upper()} | {_num(info, 'heldout_accuracy')} | {_num(info, 'auc_collision_vs_goal')} | "
                     f"{_num(info, 'mean_reward_goal_approach')} | {_num(info, 'mean_reward_before_collision')} |\n")
        text += "\nHR is handcrafted: it has no held-out preference accuracy (-).\n" if "hr" in rewards else ""
        text += "\nAUC on the reward column the policies trained on (after normalisation; a rank statistic, so z-scoring does not change it).\n"
    return text


def _num(info: dict[str, float], key: str) -> str:
    """A table cell: the value to 3 decimals, or "-" where the reward has no such figure (HR's held-out accuracy)."""
    v = info.get(key)
    return "-" if v is None or v != v else f"{v:.3f}"


def compare(spec: CompareSpec, out: Path, resume: bool = False, say: Callable[[str], None] = print) -> dict[str, Any]:
    from services.evaluate import evaluate

    sizes = spec.sizes
    run = Run(out, resume, say, run_config(sizes, spec.world, 0))
    t0 = time.perf_counter()
    shared = shared_data(run, sizes, spec.world, list(spec.methods), seed=0)
    data_dir = Path(shared["data"])
    rewards: dict[str, dict[str, float]] = {}
    for m in spec.methods:
        metrics = dict(shared["columns"][m]["metrics"])
        if m in ("hpr", "rpr", "splc"):
            metrics["heldout_accuracy"] = run.steps[f"reward-{m}"]["metrics"].get("heldout_accuracy", float("nan"))
        rewards[m] = {k: float(v) for k, v in metrics.items() if isinstance(v, (int, float))}
    threads = spec.threads or (1 if spec.workers > 1 else 0)
    plan = [(m, a, s) for a in spec.algos for m in spec.methods for s in spec.seeds]
    cells: list[dict[str, Any]] = []
    failed: list[dict[str, str]] = []
    with ThreadPoolExecutor(max_workers=spec.workers) as pool:
        futures = {pool.submit(train_and_evaluate, run, sizes, spec.world, m, a, s, data_dir,
                               instance=f"c{i}" if spec.workers > 1 else "", threads=threads): (m, a, s)
                   for i, (m, a, s) in enumerate(plan)}
        for fut in as_completed(futures):
            m, a, s = futures[fut]
            try:
                cell = fut.result()
            except Exception as exc:  # one failed cell is reported, the others go on
                failed.append({"method": m, "algo": a, "seed": str(s), "error": str(exc)})
                say(f"{m}-{a}-s{s} failed: {exc}")
                continue
            cells.append(cell)
            e = cell["eval"]
            say(f"{cell['label']} seed {s}: success {e['success']:.1%}, collision {e['collision']:.1%}, timeout {e['timeout']:.1%}")
    behaviour = run.step("evaluate-behaviour", lambda: {"out": str(out / "eval" / "behaviour"), **_plain(evaluate(
        "behaviour", out / "eval" / "behaviour", sizes.eval_episodes, spec.world, label="behaviour (dataset policy)"))})
    order = {(m, a): i for i, (m, a) in enumerate((m, a) for a in spec.algos for m in spec.methods)}
    cells.sort(key=lambda c: (order[(c["method"], c["algo"])], c["seed"]))
    rows = aggregate(cells)
    wall = time.perf_counter() - t0
    results = {"spec": {**dataclasses.asdict(spec), "sizes": sizes.as_dict()}, "wall_s": wall, "table": rows,
               "rewards": rewards, "cells": [{k: c[k] for k in ("method", "algo", "seed", "label", "policy")} | {"eval": c["eval"]} for c in cells],
               "failed": failed, "behaviour": behaviour}
    (out / "compare.json").write_text(json.dumps(_plain(results), indent=2, default=str))
    (out / "compare.md").write_text(f"# splc compare ({spec.world}, {len(cells)} runs, {wall / 60:.1f} min)\n\n"
                                    + table_markdown(rows, rewards, behaviour)
                                    + (f"\nFailed cells: {failed}\n" if failed else ""))
    (out / "manifest.json").write_text(json.dumps(manifest(run, {"compare": results["spec"]}), indent=2, default=str))
    return results
