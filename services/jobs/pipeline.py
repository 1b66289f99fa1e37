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
from contracts import JobFinished
from services.jobs.run_dir import Run, manifest, run_config
from services.jobs.sizes import METHOD_LABELS, SIZES, PipelineSizes, relabel_config
from services.report import PAPER_TABLE_III, paper_row, plain, results_markdown
from services.trainer.service import TrainerConfig


def shared_data(run: Run, sizes: PipelineSizes, world: str, methods: list[str], seed: int,
                device: str = "cpu", *, bus_config: BusConfig, human_labels: str = "") -> dict[str, Any]:
    """Dataset, label sets, reward models and every reward column, shared by all trainings; the reward
    models train on ``device``. Each step reads the paths the steps before it returned. Method ``human``
    takes its labels from ``human_labels`` (a label-ui session or a JSON-lines file) of the same dataset."""
    from services.jobs.collect import collect
    from services.jobs.label import label
    from services.jobs.learning import relabel, train_reward

    root = run.root
    col = run.step("collect", lambda: plain(collect(world, sizes.transitions, root / "collect", progress=False, bus_config=bus_config)))
    dataset = Path(col["dataset"])
    data_dir = root / "data"
    labels = {}
    for label_set in sorted({METHOD_LABELS[m][0] for m in methods if m in METHOD_LABELS}):
        people = {"human_labels": human_labels} if label_set == "human" else {}
        if people:  # refused before a process starts when they label another dataset (one line, exit 2)
            from adapters.dataset_store import load
            from services.labeller.service import LabellerConfig, read_human_labels

            data = load(dataset)
            read_human_labels(human_labels, data.id, data.transitions, LabellerConfig.length)
        labels[label_set] = run.step(f"label-{label_set}", lambda ls=label_set, kw=people: plain(
            label(dataset, ls, sizes.queries, root / "labels" / ls, seed=seed, bus_config=bus_config, **kw)))
    columns = {}
    for m in methods:
        if m == "hr":
            r = run.step("relabel-hr", lambda: _job_result(relabel(relabel_config(dataset, "hr"), data_dir, bus_config), "dataset"))
            columns[m] = r
            continue
        label_set, reward_method = METHOD_LABELS[m]
        rw = run.step(f"reward-{m}", lambda lbl=label_set, rm=reward_method, m=m: _job_result(train_reward(
            sizes.reward_config(Path(labels[lbl]["out"]), rm, dataset, seed, device), root / "reward" / m, bus_config), "model"))
        # A Bradley-Terry model on equal-length segments cannot see a constant added to every step's reward,
        # yet the offline RL return depends on it through episode ends (a positive offset rewards surviving
        # to the time limit). z-scoring fixes the offset at zero; measured in the first quick runs
        # (docs/experiments.md, "Earlier: the reward's offset").
        columns[m] = run.step(f"relabel-{m}", lambda m=m, model=rw["out"]: _job_result(
            relabel(relabel_config(dataset, m, Path(model)), data_dir, bus_config), "dataset"))
    # Every relabelling adds its column to the one dataset directory: the last one returned holds them all.
    data = columns[methods[-1]]["out"]
    return {"dataset": str(dataset), "data": data, "columns": columns, "collect": col}


def _job_result(msg: JobFinished, out: str) -> dict[str, Any]:
    """A job step's record; ``out`` names the output the step stands for (said on --resume, read by the next steps)."""
    return {"outputs": dict(msg.outputs), "metrics": dict(msg.metrics), "out": msg.outputs[out]}


def train_and_evaluate(run: Run, sizes: PipelineSizes, trainer: TrainerConfig, instance: str = "", *,
                       bus_config: BusConfig) -> dict[str, Any]:
    """Trains ``trainer`` and tests its policy on ``sizes.eval_episodes`` episodes of the world it trained for;
    ``instance``: see :func:`services.jobs.learning.train_policy` (concurrent cells)."""
    from services.jobs.evaluate import evaluate
    from services.jobs.learning import train_policy

    method, algo, seed, world = trainer.reward, trainer.algo, trainer.seed, trainer.eval_profile
    robust = trainer.perception == "tracker"
    tag = f"{method}-{algo}-s{seed}" + ("-tracker" if robust else "")
    tr = run.step(f"train-{tag}", lambda: _job_result(train_policy(trainer, run.root / "policy" / tag, bus_config,
                                                                   instance=instance), "policy"))
    label = f"{method.upper()}-{algo.upper()}" + (" (trained for the tracker)" if robust else "")
    ev = run.step(f"evaluate-{tag}", lambda: plain(evaluate(
        tr["out"], run.root / "eval" / tag, sizes.eval_episodes, world, label=label, instance=instance, bus_config=bus_config)))
    if robust:  # the same policy on the leg tracker's pedestrians, as on the robot
        tracked = run.step(f"evaluate-{tag}-on-tracker", lambda: plain(evaluate(
            tr["out"], run.root / "eval" / f"{tag}-on-tracker", sizes.eval_episodes, world, label=f"{label} [tracker]",
            instance=instance, perception="tracker", bus_config=bus_config)))
        ev = {**ev, "tracker_success": tracked["success"], "tracker_collision": tracked["collision"]}
    return {"method": method, "algo": algo, "seed": seed, "label": label, "tag": tag, "policy": tr["out"], "eval": ev}


def pipeline(size: str, out: Path, world: str = "reference", algo: str = "iql", method: str = "splc", seed: int = 0,
             resume: bool = False, say: Callable[[str], None] = print, device: str = "cpu", perception: str = "truth", *,
             bus_config: BusConfig) -> dict[str, Any]:
    """``perception="tracker"``: the policy learns on observations as the leg tracker gives them
    (``TrainerConfig.perception``) and is tested on ground truth and on the tracker (``tracker_success``)."""
    from services.jobs.evaluate import evaluate

    sizes = SIZES[size]
    run = Run(out, resume, say, run_config(sizes, world, seed))
    t0 = time.perf_counter()
    shared = shared_data(run, sizes, world, [method], seed, device=device, bus_config=bus_config)
    trainer = sizes.trainer_config(Path(shared["data"]), method, algo, seed, world, device=device, perception=perception)
    trained = train_and_evaluate(run, sizes, trainer, bus_config=bus_config)
    behaviour = run.step("evaluate-behaviour", lambda: plain(evaluate(
        "behaviour", out / "eval" / "behaviour", sizes.eval_episodes, world, label="behaviour (dataset policy)", bus_config=bus_config)))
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
                                                                  **sizes.as_dict()}), indent=2))
    return results
