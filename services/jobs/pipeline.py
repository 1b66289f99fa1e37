"""``splc pipeline``: collect, label, reward, relabel, train and evaluate, each step its own
service processes over the bus through the launcher, ending in a run directory with the
results table, figures and a manifest (config, git revision, package versions, artifact hashes).
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Callable

from adapters.bus import BusConfig
from adapters.cluster import Executor, LocalExecutor
from services.jobs import cells
from services.jobs.run_dir import Run, manifest, run_config
from services.jobs.sizes import METHOD_LABELS, PipelineSizes, pipeline_perception, relabel_config, sizes_for
from services.report import PAPER_TABLE_III, paper_row, results_markdown
from services.perceive.service import PerceiveConfig
from services.runtime import build_config
from services.trainer.service import TrainerConfig
from splc_domain.crowd.config import DEFAULT_PROFILE


def shared_data(run: Run, sizes: PipelineSizes, world: str, methods: list[str], seed: int,
                device: str = "cpu", *, bus_config: BusConfig, human_labels: str = "",
                executor: Executor | None = None) -> dict[str, Any]:
    """Dataset, label sets, reward models and every reward column, shared by all trainings; the reward
    models train on ``device``. Each step reads the paths the steps before it returned. Method ``human``
    takes its labels from ``human_labels`` (a label-ui session or a JSON-lines file) of the same dataset.
    Each step is a cell of ``executor`` (default: here, on ``bus_config``)."""
    ex = executor or LocalExecutor(bus_config)
    root = run.root
    col = run.step("collect", lambda: ex.execute(cells.collect_cell(root, world, sizes.transitions)))
    dataset = Path(col["dataset"])
    labels = {}
    for label_set in sorted({METHOD_LABELS[m][0] for m in methods if m in METHOD_LABELS}):
        people = human_labels if label_set == "human" else ""
        if people:  # refused before a process starts when they label another dataset (one line, exit 2)
            from adapters.dataset_store import load
            from services.labeller.service import LabellerConfig, read_human_labels

            data = load(dataset)
            read_human_labels(people, data.id, data.transitions, LabellerConfig.length)
        labels[label_set] = run.step(f"label-{label_set}", lambda ls=label_set, h=people: ex.execute(
            cells.label_cell(root, dataset, ls, sizes.queries, seed, h)))
    columns = {}
    for m in methods:
        if m == "hr":
            columns[m] = run.step("relabel-hr", lambda: ex.execute(cells.relabel_cell(root, "hr", relabel_config(dataset, "hr"))))
            continue
        label_set, reward_method = METHOD_LABELS[m]
        rw = run.step(cells.reward_step(m), lambda lbl=label_set, rm=reward_method, m=m: ex.execute(cells.reward_cell(
            root, m, sizes.reward_config(Path(labels[lbl]["out"]), rm, dataset, seed, device))))
        # A Bradley-Terry model on equal-length segments cannot see a constant added to every step's reward,
        # yet the offline RL return depends on it through episode ends (a positive offset rewards surviving
        # to the time limit). z-scoring fixes the offset at zero; measured in the first quick runs
        # (docs/experiments.md, "Earlier: the reward's offset").
        columns[m] = run.step(f"relabel-{m}", lambda m=m, model=rw["out"]: ex.execute(cells.relabel_cell(
            root, m, relabel_config(dataset, m, Path(model), sizes.reward_window))))
    # Every relabelling adds its column to the one dataset directory: the last one returned holds them all.
    data = columns[methods[-1]]["out"]
    return {"dataset": str(dataset), "data": data, "columns": columns, "collect": col}


def train_and_evaluate(run: Run, sizes: PipelineSizes, trainer: TrainerConfig, instance: str = "", *,
                       bus_config: BusConfig, executor: Executor | None = None) -> dict[str, Any]:
    """Trains ``trainer`` and tests its policy on ``sizes.eval_episodes`` episodes of the world it trained for;
    ``instance``: see :func:`services.jobs.learning.train_policy` (concurrent cells on one bus)."""
    ex = executor or LocalExecutor(bus_config)
    method, algo, seed, world = trainer.reward, trainer.algo, trainer.seed, trainer.eval_profile
    robust = trainer.perception != "truth"
    tag = f"{method}-{algo}-s{seed}" + (f"-{trainer.perception}" if robust else "")
    root = run.root
    tr = run.step(cells.train_step(tag), lambda: ex.execute(cells.train_cell(root, tag, trainer, instance)))
    label = f"{method.upper()}-{algo.upper()}" + (" (trained for the tracker)" if robust else "")
    ev = run.step(f"evaluate-{tag}", lambda: ex.execute(cells.evaluate_cell(
        root, tag, tr["out"], sizes.eval_episodes, world, label, instance)))
    if robust:  # the same policy on the leg tracker's pedestrians, as on the robot
        tracked = run.step(f"evaluate-{tag}-on-tracker", lambda: ex.execute(cells.evaluate_cell(
            root, f"{tag}-on-tracker", tr["out"], sizes.eval_episodes, world, f"{label} [tracker]", instance, "tracker")))
        ev = {**ev, "tracker_success": tracked["success"], "tracker_collision": tracked["collision"]}
    return {"method": method, "algo": algo, "seed": seed, "label": label, "tag": tag, "policy": tr["out"], "eval": ev}


def pipeline(size: str, out: Path, world: str = DEFAULT_PROFILE, algo: str = "iql", method: str = "splc", seed: int = 0,
             resume: bool = False, say: Callable[[str], None] = print, device: str = "cpu",
             perception: str = "", *, bus_config: BusConfig,
             executor: Executor | None = None) -> dict[str, Any]:
    """``perception`` other than truth (default: the world's, :func:`pipeline_perception`): the policy learns on
    observations as the leg tracker gives them (``TrainerConfig.perception``) and is tested on ground truth and on the
    tracker (``tracker_success``). ``executor``: where the steps run (default: here, on ``bus_config``)."""
    perception = perception or pipeline_perception(world)
    ex = executor or LocalExecutor(bus_config)
    sizes = sizes_for(size, world)
    run = Run(out, resume, say, run_config(sizes, world, seed))
    out = run.root
    t0 = time.perf_counter()
    shared = shared_data(run, sizes, world, [method], seed, device=device, bus_config=bus_config, executor=ex)
    data = Path(shared["data"])
    if perception == "tracker-replay":  # the leg tracker's view of the recorded episodes joins the data
        view = build_config(PerceiveConfig, {"dataset": str(data)})
        data = Path(run.step("perceive", lambda: ex.execute(cells.perceive_cell(out, view)))["out"])
    trainer = sizes.trainer_config(data, method, algo, seed, world, ex.threads, device=device, perception=perception)
    trained = train_and_evaluate(run, sizes, trainer, bus_config=bus_config, executor=ex)
    behaviour = run.step("evaluate-behaviour", lambda: ex.execute(cells.evaluate_cell(
        out, "behaviour", "behaviour", sizes.eval_episodes, world, "behaviour (dataset policy)")))
    # This run's policy first, then any other policies evaluated in this directory (an earlier
    # ``--method hr --resume``, a compare's cells), then the behaviour policy: one table for the directory.
    own = {f"evaluate-{trained['tag']}", "evaluate-behaviour"}
    others = [v for k, v in run.steps.items() if k.startswith("evaluate-") and k not in own and not k.endswith("-on-tracker")]
    rows = [trained["eval"], *others, behaviour]
    labels = [r.get("method", "") for r in rows]
    wall = time.perf_counter() - t0
    results = {"profile": size, "world": world, "sizes": sizes.as_dict(), "wall_s": wall, "methods": rows,
               "paper": {k: paper_row(k) for k in PAPER_TABLE_III if k in labels},
               "steps": {k: v.get("wall_s", 0.0) for k, v in run.steps.items()}}
    (out / "results.json").write_text(json.dumps(results, indent=2, default=str))
    paper_rows = [{"method": f"{k} (paper)", "success": v[0], "collision": v[1], "timeout": v[2], "nav_time_s": v[3],
                   "path_length_m": float("nan"), "discomfort": float("nan"), "min_separation_m": float("nan"), "jerk": float("nan")}
                  for k, v in PAPER_TABLE_III.items() if k in labels]
    steps_s = sum(v.get("wall_s", 0.0) for v in run.steps.values())
    (out / "results.md").write_text(f"# splc pipeline ({size}, {world})\n\n" + results_markdown(rows + paper_rows)
                                    + f"\nWall time: {wall / 60:.1f} min; the directory's steps took {steps_s / 60:.1f} min"
                                    + " (several at once in a compare, and over several runs with --resume).\n")
    from services.report.figures import comparison_figures

    comparison_figures(out, [(r.get("method", ""), Path(r["out"]) / "trajectories") for r in rows])
    (out / "manifest.json").write_text(json.dumps(manifest(run, {"profile": size, "world": world, "algo": algo,
                                                                  "method": method, "seed": seed, "device": device, "perception": perception,
                                                                  **sizes.as_dict()}, ex), indent=2))
    return results
