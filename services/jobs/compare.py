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
networks). ``--executor ray`` runs every step as a cell on a Ray cluster instead
(``adapters.cluster.ray_executor``; docs/cluster.md), with the same run directory as a result.
"""
from __future__ import annotations

import dataclasses
import json
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from collections.abc import Mapping
from typing import Any, Callable

from adapters.bus import BusConfig
from adapters.cluster import Executor, LocalExecutor
from services.jobs.cells import evaluate_cell, reward_step
from services.jobs.pipeline import shared_data, train_and_evaluate
from services.jobs.run_dir import Run, manifest, run_config
from services.jobs.runner import allow_jobs, stop_jobs
from services.jobs.sizes import SIZES, PipelineSizes
from services.trainer.service import ALGOS
from services.report import aggregate, paired_differences, pairs_markdown, plain, table_markdown
from splc_domain.crowd.config import DEFAULT_PROFILE

METHODS = ("hr", "hpr", "rpr", "splc", "human")
"""Every reward a comparison can hold; human (people's labels from splc label-ui, HPR's model) needs human_labels."""


@dataclasses.dataclass(frozen=True)
class CompareSpec:
    methods: tuple[str, ...] = ("hr", "hpr", "rpr", "splc")
    algos: tuple[str, ...] = ("iql", "td3bc")
    seeds: tuple[int, ...] = (0, 1, 2)
    method_seeds: Mapping[str, tuple[int, ...]] = dataclasses.field(default_factory=dict)
    """Seeds of the methods that depart from ``seeds`` (Table III: HPR and RPR over one seed where three do not fit)."""
    sizes: PipelineSizes = SIZES["quick"]
    world: str = DEFAULT_PROFILE
    workers: int = 1
    """Cells at once with the local executor (a cluster's executor places them itself)."""
    threads: int = 0   # torch threads per trainer; 0: the executor's (1 with several local workers, else torch's default)
    device: str = "cpu"
    """torch device of the reward models and the policies (cpu, cuda)."""
    human_labels: str = ""  # method human: a splc label-ui session directory or a JSON-lines label file

    def __post_init__(self) -> None:
        for name, values, allowed in (("methods", self.methods, METHODS), ("algos", self.algos, ALGOS)):
            bad = [v for v in values if v not in allowed]
            if bad or not values:
                raise ValueError(f"{name}: {bad or 'empty'} not in {allowed}")
        for name, seeds in (("seeds", self.seeds), *((f"method_seeds[{m}]", s) for m, s in self.method_seeds.items())):
            if not seeds or len(set(seeds)) != len(seeds):
                raise ValueError(f"{name}: need distinct seeds, got {seeds}")
        if set(self.method_seeds) - set(self.methods):
            raise ValueError(f"method_seeds: {sorted(set(self.method_seeds) - set(self.methods))} not among the methods")
        if ("human" in self.methods) != bool(self.human_labels):
            raise ValueError("human_labels: method human needs --human-labels, and --human-labels needs method human")
        if self.workers < 1:
            raise ValueError(f"workers: at least 1, got {self.workers}")
        if self.threads < 0:  # the trainer's bound, checked before any step runs
            raise ValueError(f"threads: must be >= 0, got {self.threads}")

    def seeds_of(self, method: str) -> tuple[int, ...]:
        """The RL seeds of ``method``'s cells."""
        return tuple(self.method_seeds.get(method, self.seeds))


def compare(spec: CompareSpec, out: Path, resume: bool = False, say: Callable[[str], None] = print, *,
            bus_config: BusConfig, executor: Executor | None = None) -> dict[str, Any]:
    """``executor``: where the cells run (default: here, ``spec.workers`` at once, on ``bus_config``). With an
    executor that fails fast (a cluster's), the first failed cell ends the run with its error; else it is
    reported in ``failed`` and the others go on."""
    ex = executor or LocalExecutor(bus_config, spec.workers)
    sizes = spec.sizes
    run = Run(out, resume, say, run_config(sizes, spec.world, 0))
    out = run.root
    t0 = time.perf_counter()
    shared = shared_data(run, sizes, spec.world, list(spec.methods), seed=0, device=spec.device, bus_config=bus_config,
                         human_labels=spec.human_labels, executor=ex)
    data_dir = Path(shared["data"])
    rewards: dict[str, dict[str, float]] = {}
    for m in spec.methods:
        metrics = dict(shared["columns"][m]["metrics"])
        if m != "hr":
            metrics["heldout_accuracy"] = run.steps[reward_step(m)]["metrics"].get("heldout_accuracy", float("nan"))
        rewards[m] = {k: float(v) for k, v in metrics.items() if isinstance(v, (int, float))}
    threads = spec.threads or ex.threads
    plan = [(m, a, s) for a in spec.algos for m in spec.methods for s in spec.seeds_of(m)]
    cells: list[dict[str, Any]] = []
    failed: list[dict[str, str]] = []
    with ThreadPoolExecutor(max_workers=min(ex.workers, len(plan))) as pool:
        futures = {pool.submit(train_and_evaluate, run, sizes,
                               sizes.trainer_config(data_dir, m, a, s, spec.world, threads, device=spec.device),
                               instance=ex.instance(i), bus_config=bus_config, executor=ex): (m, a, s)
                   for i, (m, a, s) in enumerate(plan)}
        try:
            for fut in as_completed(futures):
                m, a, s = futures[fut]
                try:
                    cell = fut.result()
                except Exception as exc:  # one failed cell is reported, the others go on (unless the executor fails fast)
                    if ex.fail_fast:
                        raise
                    failed.append({"method": m, "algo": a, "seed": str(s), "error": str(exc)})
                    say(f"{m}-{a}-s{s} failed: {exc}")
                    continue
                cells.append(cell)
                e = cell["eval"]
                say(f"{cell['label']} seed {s}: success {e['success']:.1%}, collision {e['collision']:.1%}, timeout {e['timeout']:.1%}")
        except BaseException:  # Ctrl-C, SIGTERM, a failed cell of a fail-fast executor: the cells under way stop too
            ex.cancel()  # a cluster's
            stop_jobs()  # this process's, in the pool's threads
            try:
                pool.shutdown(wait=True, cancel_futures=True)  # the queued cells never start
            finally:
                allow_jobs()
            raise
    behaviour = run.step("evaluate-behaviour", lambda: ex.execute(evaluate_cell(
        out, "behaviour", "behaviour", sizes.eval_episodes, spec.world, "behaviour (dataset policy)")))
    order = {(m, a): i for i, (m, a) in enumerate((m, a) for a in spec.algos for m in spec.methods)}
    cells.sort(key=lambda c: (order[(c["method"], c["algo"])], c["seed"]))
    rows = aggregate(cells)
    try:
        figures = _case_figures(out, cells, behaviour)
    except Exception as exc:  # a figure is not worth the table: compare.json and compare.md are still written
        say(f"the Fig. 4 panels were not drawn: {exc}")
        figures = []
    wall = time.perf_counter() - t0
    pairs = paired_differences(cells)  # the paper's claim, learned reward against each baseline, seed by seed
    results = {"spec": {**dataclasses.asdict(spec), "sizes": sizes.as_dict()}, "wall_s": wall, "table": rows,
               "rewards": rewards, "cells": [{k: c[k] for k in ("method", "algo", "seed", "label", "policy")} | {"eval": c["eval"]} for c in cells],
               "paired": pairs, "failed": failed, "behaviour": behaviour, "figures": figures}
    (out / "compare.json").write_text(json.dumps(plain(results), indent=2, default=str))
    steps = ", ".join(f"{a.upper()} {sizes.rl_steps_of(a):,}" for a in spec.algos)
    steps_s = sum(v.get("wall_s", 0.0) for v in run.steps.values())  # over every run that added to the directory
    (out / "compare.md").write_text(f"# splc compare ({spec.world}, {len(cells)} runs)\n\n"
                                    f"Wall time: {wall / 60:.1f} min for this run; the directory's steps took "
                                    f"{steps_s / 60:.1f} min (over every --resume, several at once with --workers).\n\n"
                                    f"RL steps per cell: {steps}; reward steps {sizes.reward_steps:,}.\n\n"
                                    + table_markdown(rows, rewards, behaviour)
                                    + (f"\n{pairs_markdown(pairs)}" if pairs else "")
                                    + (f"\nFailed cells: {failed}\n" if failed else "")
                                    + "".join(f"\n![{Path(f).stem}]({f})\n" for f in figures))
    (out / "manifest.json").write_text(json.dumps(manifest(run, {"compare": results["spec"]}, ex), indent=2, default=str))
    return results


def _case_figures(out: Path, cells: list[dict[str, Any]], behaviour: dict[str, Any]) -> list[str]:
    """Fig. 4: every method (its lowest seed's policy) and the behaviour policy on the same test cases, in
    ``out/figures``; the paths written, relative to ``out``. ``cells`` are in the table's order."""
    from services.report.figures import comparison_figures

    first: dict[str, dict[str, Any]] = {}
    for c in sorted(cells, key=lambda c: c["seed"]):
        first.setdefault(c["label"], c)
    panels = [(label, Path(c["eval"]["out"]) / "trajectories") for label, c in first.items()]
    panels.append((str(behaviour.get("method", "behaviour")), Path(behaviour["out"]) / "trajectories"))
    for old in (out / "figures").glob("test_case_*.png"):  # an earlier run's (other methods): not this table's
        old.unlink()
    comparison_figures(out, panels)
    return sorted(str(p.relative_to(out)) for p in (out / "figures").glob("test_case_*.png"))
