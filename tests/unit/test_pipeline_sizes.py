"""``splc pipeline``'s profiles: the paper's sizes, and what each reward step is asked to do."""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from adapters.bus import BusConfig
from services.jobs import pipeline
from services.jobs.pipeline import shared_data
from services.jobs.run_dir import Run
from services.jobs.sizes import SIZES

pytestmark = pytest.mark.unit


def test_the_paper_profile_has_the_paper_sizes() -> None:
    paper = SIZES["paper"]
    assert (paper.transitions, paper.queries, paper.reward_steps, paper.reward_batch, paper.rl_steps) == (
        500_000, 2000, 10_000, 256, 100_000)
    assert paper.eval_episodes == 500 and paper.keep_best and (paper.reward_validation, paper.reward_patience) == (0.1, 20)
    quick = SIZES["quick"]
    assert quick.eval_episodes == 500 and (quick.reward_validation, quick.reward_patience) == (0.0, 0)  # the measured 90.8% recipe
    assert {s.reward_action_frame for s in SIZES.values()} == {"world"}


def test_each_reward_step_gets_the_profile_settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import services.jobs.collect
    import services.jobs.label
    import services.jobs.learning

    calls: dict[str, list[dict[str, Any]]] = {"reward": [], "relabel": []}

    def finished(**outputs: Path) -> SimpleNamespace:
        return SimpleNamespace(outputs={k: str(v) for k, v in outputs.items()}, metrics={})

    monkeypatch.setattr(services.jobs.collect, "collect",
                        lambda world, n, out, progress, bus_config: {"transitions": n, "dataset": str(out / "dataset")})
    monkeypatch.setattr(services.jobs.label, "label", lambda dataset, ls, n, out, seed, bus_config: {"queries": n, "out": str(out)})
    monkeypatch.setattr(services.jobs.learning, "train_reward",
                        lambda labels, out, method, dataset, bus_config, **kw: calls["reward"].append({"method": method, **kw})
                        or finished(model=out / "reward_model.pt"))
    monkeypatch.setattr(services.jobs.learning, "relabel",
                        lambda dataset, out, column, model=None, *, bus_config, **kw: calls["relabel"].append({"column": column, **kw})
                        or finished(dataset=out))
    run = Run(tmp_path, resume=False, say=lambda _: None)
    shared_data(run, SIZES["paper"], "reference", ["splc", "hr"], seed=3, bus_config=BusConfig())
    (reward,) = calls["reward"]
    assert reward == {"method": "splc", "steps": 10_000, "ensemble": 1, "batch_size": 256, "validation_fraction": 0.1,
                      "action_frame": "world", "patience": 20, "seed": 3, "device": "cpu"}
    assert sorted(c["column"] for c in calls["relabel"]) == ["hr", "splc"]
    assert [c.get("normalise") for c in calls["relabel"] if c["column"] == "splc"] == [pipeline.REWARD_NORMALISATION]


def test_resume_reuses_a_directory_only_with_the_same_sizes_world_and_data_seed(tmp_path: Path) -> None:
    from services.jobs.run_dir import RunConfigError, run_config

    quiet = lambda _: None  # noqa: E731
    paper = run_config(SIZES["paper"], "reference", 0)
    run = Run(tmp_path, resume=False, say=quiet, config=paper)
    run.step("collect", lambda: {"out": "c"})
    again = Run(tmp_path, resume=True, say=quiet, config=run_config(SIZES["paper"], "reference", 0))
    assert again.step("collect", lambda: pytest.fail("a finished step ran again"))["out"] == "c"
    with pytest.raises(RunConfigError, match=r"another config \(sizes: .*transitions"):
        Run(tmp_path, resume=True, say=quiet, config=run_config(SIZES["quick"], "reference", 0))
    with pytest.raises(RunConfigError, match="data_seed: 0 there, 1 now"):
        Run(tmp_path, resume=True, say=quiet, config=run_config(SIZES["paper"], "reference", 1))
    # without --resume the directory starts over, under the new config
    Run(tmp_path, resume=False, say=quiet, config=run_config(SIZES["quick"], "reference", 1))
    Run(tmp_path, resume=True, say=quiet, config=run_config(SIZES["quick"], "reference", 1))


def test_a_directory_from_before_run_json_is_resumed_as_it_is(tmp_path: Path) -> None:
    from services.jobs.run_dir import run_config

    (tmp_path / "steps.json").write_text('{"collect": {"out": "c"}}')
    run = Run(tmp_path, resume=True, say=lambda _: None, config=run_config(SIZES["paper"], "reference", 0))
    assert run.steps["collect"]["out"] == "c" and (tmp_path / "run.json").exists()


def test_results_show_every_policy_evaluated_in_the_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``splc pipeline --method hr --resume`` in a directory that holds SPLC-IQL: results.md has both, and the paper's rows."""
    import json

    import services.jobs.evaluate
    import services.report.figures
    from services.jobs.run_dir import run_config

    def evaluation(label: str, success: float) -> dict[str, Any]:
        return {"out": str(tmp_path / "eval" / label), "method": label, "episodes": 500.0, "success": success,
                "collision": 1 - success, "timeout": 0.0, "nav_time_s": 11.0, "path_length_m": 9.0, "discomfort": 0.2,
                "min_separation_m": 0.1, "jerk": 0.5}

    Run(tmp_path, resume=False, say=lambda _: None, config=run_config(SIZES["paper"], "reference", 0))
    (tmp_path / "steps.json").write_text(json.dumps({"evaluate-splc-iql-s0": evaluation("SPLC-IQL", 0.9)}))

    def train_and_evaluate(run: Run, sizes: Any, world: str, method: str, algo: str, seed: int, data: Path, **kw: Any) -> dict[str, Any]:
        ev = run.step(f"evaluate-{method}-{algo}-s{seed}", lambda: evaluation("HR-IQL", 0.8))
        return {"method": method, "algo": algo, "seed": seed, "label": "HR-IQL", "policy": "p.pt", "eval": ev}

    panels: list[list[tuple[str, Path]]] = []
    monkeypatch.setattr(pipeline, "shared_data", lambda *a, **kw: {"data": str(tmp_path / "data")})
    monkeypatch.setattr(pipeline, "train_and_evaluate", train_and_evaluate)
    monkeypatch.setattr(services.report.figures, "comparison_figures", lambda out, p: panels.append(p))
    monkeypatch.setattr(services.jobs.evaluate, "evaluate", lambda *a, **kw: evaluation("behaviour (dataset policy)", 0.76))
    results = pipeline.pipeline("paper", tmp_path, method="hr", resume=True, say=lambda _: None, bus_config=BusConfig())
    assert [r["method"] for r in results["methods"]] == ["HR-IQL", "SPLC-IQL", "behaviour (dataset policy)"]
    assert set(results["paper"]) == {"HR-IQL", "SPLC-IQL"}
    md = (tmp_path / "results.md").read_text()
    assert "SPLC-IQL (paper)" in md and "HR-IQL (paper)" in md and "94.6" in md
    assert [label for label, _ in panels[0]] == ["HR-IQL", "SPLC-IQL", "behaviour (dataset policy)"]


def test_each_step_reads_the_paths_the_steps_before_it_returned(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Not paths rebuilt from the run directory, nor the first of a job's outputs: the named output of each step."""
    import services.jobs.collect
    import services.jobs.label
    import services.jobs.learning

    seen: dict[str, Any] = {}
    elsewhere = tmp_path / "elsewhere"
    bus = BusConfig(hub="tcp/127.0.0.1:7999")

    def job(**outputs: Path) -> SimpleNamespace:
        return SimpleNamespace(outputs={"report": str(elsewhere / "first.json"), **{k: str(v) for k, v in outputs.items()}}, metrics={})

    def train_reward(labels: Path, out: Path, method: str, dataset: Path, bus_config: BusConfig, **kw: Any) -> SimpleNamespace:
        seen.update(labels=labels, reward_dataset=dataset, bus=bus_config)
        return job(model=elsewhere / "model.pt")

    def relabel(dataset: Path, out: Path, column: str, model: Path | None = None, *, bus_config: BusConfig, **kw: Any) -> SimpleNamespace:
        seen.setdefault("models", []).append(model)
        return job(dataset=elsewhere / "relabelled")

    monkeypatch.setattr(services.jobs.collect, "collect", lambda *a, **kw: {"dataset": str(elsewhere / "dataset")})
    monkeypatch.setattr(services.jobs.label, "label", lambda *a, **kw: {"out": str(elsewhere / "labels")})
    monkeypatch.setattr(services.jobs.learning, "train_reward", train_reward)
    monkeypatch.setattr(services.jobs.learning, "relabel", relabel)
    shared = shared_data(Run(tmp_path, resume=False, say=lambda _: None), SIZES["quick"], "reference", ["splc"], seed=0,
                         bus_config=bus)
    assert seen == {"labels": elsewhere / "labels", "reward_dataset": elsewhere / "dataset", "bus": bus,
                    "models": [elsewhere / "model.pt"]}
    assert shared["dataset"] == str(elsewhere / "dataset") and shared["data"] == str(elsewhere / "relabelled")
