"""``splc pipeline``'s sizes: the paper's, and what each reward and training step is asked to do."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from adapters.bus import BusConfig
from services.jobs import pipeline
from services.jobs.pipeline import shared_data
from services.jobs.run_dir import Run
from services.reward_learner.service import RewardLearnerConfig
from services.jobs.sizes import LEARNED_REWARD_SCALE, REWARD_NORMALISATION, SIZES



def fake_relabelled(d: Path, meta: str = "{}") -> None:
    """A fake relabelled dataset in ``d``: a meta.json and the reward columns' files the trainer's config checks for."""
    d.mkdir(parents=True, exist_ok=True)
    (d / "meta.json").write_text(meta)
    for column in ("hr", "hpr", "rpr", "splc"):
        (d / f"reward_{column}.npy").write_bytes(b"")

pytestmark = pytest.mark.unit


def test_the_paper_size_has_the_papers_sizes() -> None:
    paper = SIZES["paper"]
    assert (paper.transitions, paper.queries, paper.reward_steps, paper.reward_batch, paper.rl_steps) == (
        500_000, 2000, 10_000, 256, 100_000)
    assert paper.eval_episodes == 500 and paper.keep_best and (paper.reward_validation, paper.reward_patience) == (0.0, 0)
    assert RewardLearnerConfig.selection == "last"  # all 10k steps, the last state: what the reward study supports
    quick = SIZES["quick"]
    assert quick.eval_episodes == 500 and (quick.reward_validation, quick.reward_patience) == (0.0, 0)  # the measured 90.8% recipe
    assert {s.reward_action_frame for s in SIZES.values()} == {"world"}


def test_each_reward_step_gets_the_sizes_settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import services.jobs.collect
    import services.jobs.label
    import services.jobs.learning
    from services.relabel.service import RelabelConfig
    from services.reward_learner.service import RewardLearnerConfig

    calls: dict[str, list[Any]] = {"reward": [], "relabel": []}

    # The fakes leave the files each step's config is checked against: a dataset, labels, a model.
    def collected(world: str, n: int, out: Path, progress: bool, bus_config: BusConfig) -> dict[str, Any]:
        (out / "dataset").mkdir(parents=True)
        fake_relabelled(out / "dataset")
        return {"transitions": n, "dataset": str(out / "dataset")}

    def labelled(dataset: Path, ls: str, n: int, out: Path, seed: int, bus_config: BusConfig) -> dict[str, Any]:
        out.mkdir(parents=True)
        (out / "preferences.npz").write_bytes(b"")
        return {"queries": n, "out": str(out)}

    def trained(cfg: RewardLearnerConfig, out: Path, bus_config: BusConfig) -> SimpleNamespace:
        calls["reward"].append(cfg)
        out.mkdir(parents=True)
        (out / "reward_model.pt").write_bytes(b"")
        return SimpleNamespace(outputs={"model": str(out / "reward_model.pt")}, metrics={})

    def relabelled(cfg: RelabelConfig, out: Path, bus_config: BusConfig) -> SimpleNamespace:
        calls["relabel"].append(cfg)
        return SimpleNamespace(outputs={"dataset": str(out)}, metrics={})

    monkeypatch.setattr(services.jobs.collect, "collect", collected)
    monkeypatch.setattr(services.jobs.label, "label", labelled)
    monkeypatch.setattr(services.jobs.learning, "train_reward", trained)
    monkeypatch.setattr(services.jobs.learning, "relabel", relabelled)
    run = Run(tmp_path, resume=False, say=lambda _: None)
    shared_data(run, SIZES["paper"], "reference", ["splc", "hr"], seed=3, bus_config=BusConfig())
    (reward,) = calls["reward"]
    asked = {"method": "splc", "steps": 10_000, "ensemble": 1, "batch_size": 256, "validation_fraction": 0.0,
             "action_frame": "world", "patience": 0, "seed": 3, "device": "cpu",
             "labels": str(tmp_path / "labels" / "splc"), "dataset": str(tmp_path / "collect" / "dataset")}
    assert reward == dataclasses.replace(RewardLearnerConfig(), **asked)  # every other setting is the service's default
    columns = {c.column: c for c in calls["relabel"]}
    assert sorted(columns) == ["hr", "splc"]
    assert columns["splc"].normalise == REWARD_NORMALISATION and columns["splc"].reward_model.endswith("reward_model.pt")
    assert columns["splc"].window == SIZES["paper"].reward_window == "episode" != RelabelConfig.window  # the pipeline's, not the service's
    assert columns["hr"] == RelabelConfig(dataset=str(tmp_path / "collect" / "dataset"), column="hr")


def test_each_training_gets_the_sizes_settings(tmp_path: Path) -> None:
    from services.trainer.service import TrainerConfig

    fake_relabelled(tmp_path)
    quick = SIZES["quick"]
    cfg = quick.trainer_config(tmp_path, "splc", "td3bc", 2, "paper", threads=1)
    asked = {"dataset": str(tmp_path), "reward": "splc", "algo": "td3bc", "seed": 2, "eval_profile": "paper",
             "kinematics": "unicycle", "steps": 24_000, "encoder": "deepsets", "eval_every": 4000, "eval_episodes": 200,
             "keep_best": True, "reward_scale": LEARNED_REWARD_SCALE, "threads": 1, "critic_layer_norm": True}
    assert cfg == dataclasses.replace(TrainerConfig(), **asked)
    assert quick.trainer_config(tmp_path, "hr", "iql", 0, "reference").reward_scale == 1.0  # the handcrafted reward as it is
    no_periodic = dataclasses.replace(quick, eval_every=0)  # splc compare --eval-every 0: the last state, nothing to choose from
    assert not no_periodic.trainer_config(tmp_path, "splc", "iql", 0, "reference").keep_best
    robust = quick.trainer_config(tmp_path, "splc", "iql", 0, "reference", perception="tracker")
    assert robust == dataclasses.replace(quick.trainer_config(tmp_path, "splc", "iql", 0, "reference"), perception="tracker",
                                         eval_perception="tracker")  # chosen on what the robot will see
    assert robust.rl_config().perception == "tracker" and cfg.rl_config().perception == "truth"
    fake_relabelled(tmp_path, '{"observation_views": {"tracker": {}}}')  # what splc perceive adds
    replayed = quick.trainer_config(tmp_path, "splc", "iql", 0, "reference", perception="tracker-replay")
    assert (replayed.perception, replayed.eval_perception) == ("tracker-replay", "tracker")


def test_a_turtlebot4_policy_learns_in_its_robots_box_and_crowd(tmp_path: Path) -> None:
    from services.jobs.sizes import sizes_for

    fake_relabelled(tmp_path)
    rl = SIZES["quick"].trainer_config(tmp_path, "splc", "iql", 0, "turtlebot4").rl_config()
    assert (rl.kinematics, rl.world_profile, rl.obs_dim, rl.num_peds) == ("unicycle", "turtlebot4", 65, 5)
    # Its episodes are three times longer in steps: three times the transitions for the same episodes.
    assert sizes_for("quick", "turtlebot4").transitions == 3 * SIZES["quick"].transitions
    assert sizes_for("paper", "reference") == SIZES["paper"]


def test_a_cells_library_config_is_the_trainer_jobs(tmp_path: Path) -> None:
    fake_relabelled(tmp_path)
    paper = SIZES["paper"]
    assert paper.rl_config("splc", "cql", 1) == paper.trainer_config(tmp_path, "splc", "cql", 1, "reference").rl_config()
    reward = paper.reward_train_config("hpr")
    assert reward.model == "mlp" and reward.steps == paper.reward_steps and reward.batch_size == paper.reward_batch


def test_resume_reuses_a_directory_only_with_the_same_sizes_world_and_data_seed(tmp_path: Path) -> None:
    from services.jobs.run_dir import RunConfigError, run_config

    quiet = lambda _: None  # noqa: E731
    paper = run_config(SIZES["paper"], "reference", 0)
    run = Run(tmp_path, resume=False, say=quiet, config=paper)
    run.step("collect", lambda: {"out": "c"})
    again = Run(tmp_path, resume=True, say=quiet, config=run_config(SIZES["paper"], "reference", 0))
    assert again.step("collect", lambda: pytest.fail("a finished step ran again"))["out"] == "c"
    with pytest.raises(RunConfigError, match=r"another config \(sizes\.eval_every: 5000 there, 4000 now, .*"
                                             r"sizes\.transitions: 500000 there, 200000 now\)"):
        Run(tmp_path, resume=True, say=quiet, config=run_config(SIZES["quick"], "reference", 0))
    with pytest.raises(RunConfigError, match="data_seed: 0 there, 1 now"):
        Run(tmp_path, resume=True, say=quiet, config=run_config(SIZES["paper"], "reference", 1))
    # without --resume the directory starts over, under the new config
    Run(tmp_path, resume=False, say=quiet, config=run_config(SIZES["quick"], "reference", 1))
    Run(tmp_path, resume=True, say=quiet, config=run_config(SIZES["quick"], "reference", 1))


def test_an_algorithm_may_train_for_fewer_steps_than_the_size_gives(tmp_path: Path) -> None:
    from services.jobs.run_dir import RunConfigError, run_config

    fake_relabelled(tmp_path / "data")
    paper = SIZES["paper"]
    cheaper = dataclasses.replace(paper, algo_rl_steps={"cql": 25_000})
    steps = {a: cheaper.trainer_config(tmp_path / "data", "splc", a, 0, "reference").steps for a in ("iql", "cql", "td3bc")}
    assert steps == {"iql": 100_000, "cql": 25_000, "td3bc": 100_000}
    assert cheaper.rl_config("hr", "cql").max_steps == 25_000 and paper.rl_steps_of("cql") == 100_000
    for bad in ({"sac": 10}, {"cql": 0}):
        with pytest.raises(ValueError, match=r"algo_rl_steps: .* positive step count"):
            dataclasses.replace(paper, algo_rl_steps=bad)
    # a directory made before per-algorithm steps existed (its run.json as that code wrote it) resumes with none, and
    # with steps equal to the size's; it refuses steps that differ, naming the setting
    quiet = lambda _: None  # noqa: E731
    old = {"sizes": {k: v for k, v in dataclasses.asdict(paper).items() if k not in ("resume_every", "algo_rl_steps")},
           "world": "reference", "data_seed": 0}
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "run.json").write_text(json.dumps(old))
    Run(tmp_path / "run", resume=True, say=quiet, config=run_config(paper, "reference", 0))
    same = dataclasses.replace(paper, algo_rl_steps={"cql": 100_000})
    Run(tmp_path / "run", resume=True, say=quiet, config=run_config(same, "reference", 0))
    with pytest.raises(RunConfigError, match=r"another config \(sizes\.algo_rl_steps: None there, \{'cql': 25000\} now\)"):
        Run(tmp_path / "run", resume=True, say=quiet, config=run_config(cheaper, "reference", 0))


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

    def train_and_evaluate(run: Run, sizes: Any, trainer: Any, **kw: Any) -> dict[str, Any]:
        method, algo, seed = trainer.reward, trainer.algo, trainer.seed
        ev = run.step(f"evaluate-{method}-{algo}-s{seed}", lambda: evaluation("HR-IQL", 0.8))
        return {"method": method, "algo": algo, "seed": seed, "label": "HR-IQL", "tag": f"{method}-{algo}-s{seed}",
                "policy": "p.pt", "eval": ev}

    panels: list[list[tuple[str, Path]]] = []
    (tmp_path / "data").mkdir()
    fake_relabelled(tmp_path / "data")  # the relabelled dataset the trainer's config names
    monkeypatch.setattr(pipeline, "shared_data", lambda *a, **kw: {"data": str(tmp_path / "data")})
    monkeypatch.setattr(pipeline, "train_and_evaluate", train_and_evaluate)
    monkeypatch.setattr(services.report.figures, "comparison_figures", lambda out, p: panels.append(p))
    monkeypatch.setattr(services.jobs.evaluate, "evaluate", lambda *a, **kw: evaluation("behaviour (dataset policy)", 0.76))
    results = pipeline.pipeline("paper", tmp_path, method="hr", resume=True, say=lambda _: None, bus_config=BusConfig(),
                                perception="tracker")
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

    # The steps' outputs lie elsewhere than the run directory, with the files each next config is checked against.
    (elsewhere / "dataset").mkdir(parents=True)
    fake_relabelled(elsewhere / "dataset")
    (elsewhere / "labels").mkdir()
    (elsewhere / "labels" / "preferences.npz").write_bytes(b"")
    (elsewhere / "model.pt").write_bytes(b"")

    def job(**outputs: Path) -> SimpleNamespace:
        return SimpleNamespace(outputs={"report": str(elsewhere / "first.json"), **{k: str(v) for k, v in outputs.items()}}, metrics={})

    def train_reward(cfg: Any, out: Path, bus_config: BusConfig) -> SimpleNamespace:
        seen.update(labels=Path(cfg.labels), reward_dataset=Path(cfg.dataset), bus=bus_config)
        return job(model=elsewhere / "model.pt")

    def relabel(cfg: Any, out: Path, bus_config: BusConfig) -> SimpleNamespace:
        seen.setdefault("models", []).append(Path(cfg.reward_model))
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


def test_the_reference_worlds_policy_learns_on_the_replayed_tracker_view(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """By default the reference world's pipeline adds a perceive step on the relabelled data, and trains on its output."""
    import services.jobs.learning
    from services.jobs.sizes import pipeline_perception

    assert pipeline_perception("reference") == "tracker-replay" and pipeline_perception("turtlebot4") == "tracker"
    relabelled, viewed = tmp_path / "data", tmp_path / "viewed"
    for d, meta in ((relabelled, "{}"), (viewed, '{"observation_views": {"tracker": {}}}')):
        fake_relabelled(d, meta)
    asked: dict[str, Any] = {}

    def perceive(cfg: Any, out: Path, bus_config: BusConfig) -> SimpleNamespace:
        asked["perceive"] = Path(cfg.dataset)
        return SimpleNamespace(outputs={"dataset": str(viewed)}, metrics={})

    def train_and_evaluate(run: Run, sizes: Any, trainer: Any, **kw: Any) -> dict[str, Any]:
        asked["train"] = (Path(trainer.dataset), trainer.perception, trainer.eval_perception)
        raise RuntimeError("enough")

    monkeypatch.setattr(pipeline, "shared_data", lambda *a, **kw: {"data": str(relabelled)})
    monkeypatch.setattr(services.jobs.learning, "perceive", perceive)
    monkeypatch.setattr(pipeline, "train_and_evaluate", train_and_evaluate)
    with pytest.raises(RuntimeError, match="enough"):
        pipeline.pipeline("quick", tmp_path / "run", say=lambda _: None, bus_config=BusConfig())
    assert asked == {"perceive": relabelled, "train": (viewed, "tracker-replay", "tracker")}


@pytest.mark.parametrize("field,value,why", [("eval_episodes", 0, "must be >= 1"), ("transitions", 0, "must be >= 1"),
                                             ("queries", -3, "must be >= 1"), ("rl_steps", 0, "must be >= 1"),
                                             ("reward_steps", 0, "must be >= 1"), ("reward_validation", 1.0, "must be < 1"),
                                             ("periodic_episodes", 0, "must be >= 1"), ("reward_ensemble", 11, "must be <= 10"),
                                             ("encoder", "cnn", "'cnn' is not one of"),
                                             ("reward_window", "whole", "'whole' is not one of")])
def test_a_size_no_run_could_finish_is_refused_by_its_own_field(field: str, value: Any, why: str) -> None:
    # the reward learner's and the trainer's bounds, named by the size's field (reward_steps, not the learner's steps)
    with pytest.raises(ValueError, match=rf"^{field}: {why}"):
        dataclasses.replace(SIZES["quick"], **{field: value})
    assert dataclasses.replace(SIZES["quick"], eval_episodes=1, rl_steps=1, reward_steps=1).rl_steps == 1
