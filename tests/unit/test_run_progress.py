"""``splc progress``: a run directory's finished steps and its trainings under way, from their resume points."""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import torch

from adapters.learning import reward_resume
from adapters.learning.offline_rl import resume as rl_resume
from services.cli.main import main
from services.jobs.progress import RunDirectoryError, run_progress

pytestmark = pytest.mark.unit


def _trainer_point(path: Path, step: int, total: int, seconds: float) -> None:
    point = rl_resume.ResumePoint(step=step, time_s=seconds, agent={}, buffer_generator=torch.zeros(1),
                                  torch_rng=torch.get_rng_state(), history={"train": [], "eval": []})
    rl_resume.save(path, point, {"algo": "iql", "max_steps": total}, "f" * 64)


def _reward_point(path: Path, step: int, total: int, seconds: float) -> None:
    point = reward_resume.ResumePoint(step=step, early_stopped=False, train_s=seconds, model={}, optimizers=[], queues=[],
                                      generators=[], torch_rng=torch.get_rng_state(), history=[], best=None,
                                      best_state=None, best_step=0)
    reward_resume.save(path, point, {"model": "pt", "steps": total}, "f" * 64)


@pytest.fixture()
def run_dir(tmp_path: Path) -> Path:
    root = tmp_path / "run"
    (root / "policy" / "hr-iql-s0").mkdir(parents=True)
    (root / "run.json").write_text(json.dumps({"sizes": {"rl_steps": 100_000}, "world": "reference", "data_seed": 0}))
    (root / "steps.json").write_text(json.dumps({"collect": {"wall_s": 42.0}, "train-hr-iql-s0": {"wall_s": 3600.0}}))
    _trainer_point(root / "policy" / "hr-iql-s0" / "resume.pt", 100_000, 100_000, 3500.0)  # finished: not under way
    _trainer_point(root / "policy" / "splc-iql-s0" / "resume.pt", 25_000, 100_000, 1000.0)
    _reward_point(root / "reward" / "splc" / "resume.pt", 2_000, 10_000, 1000.0)
    (root / "policy" / "splc-cql-s0").mkdir()
    (root / "policy" / "splc-cql-s0" / "resume.pt").write_bytes(b"not a torch file")
    return root


def test_finished_steps_and_trainings_under_way_with_their_rates(run_dir: Path) -> None:
    point = run_dir / "policy" / "splc-iql-s0" / "resume.pt"
    os.utime(point, (1_000_000.0, 1_000_000.0))
    progress = run_progress(run_dir, now=1_000_600.0)
    assert [f["step"] for f in progress["finished"]] == ["collect", "train-hr-iql-s0"]
    under_way = {u.step: u for u in progress["under_way"]}
    assert set(under_way) == {"reward-splc", "train-splc-iql-s0"}
    policy = under_way["train-splc-iql-s0"]
    assert (policy.done, policy.total, policy.steps_per_s) == (25_000, 100_000, 25.0)
    assert policy.remaining_s == pytest.approx(3000.0) and policy.age_s == pytest.approx(600.0)
    reward = under_way["reward-splc"]
    assert (reward.done, reward.total, reward.remaining_s) == (2_000, 10_000, pytest.approx(4000.0))
    assert progress["unreadable"] == [str(run_dir / "policy" / "splc-cql-s0" / "resume.pt")]


def test_the_command_prints_the_report_and_json(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["progress", str(run_dir)]) == 0
    text = capsys.readouterr().out
    assert "finished (2, 1.0 h)" in text and "train-splc-iql-s0" in text and "step 25,000 of 100,000 (25%)" in text
    assert "unreadable resume point" in text
    assert main(["progress", str(run_dir), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert {u["step"]: u["remaining_s"] for u in report["under_way"]}["reward-splc"] == pytest.approx(4000.0)


def test_a_step_logged_without_its_time_leaves_the_total_and_the_json_well_formed(
        run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (run_dir / "steps.json").write_text(json.dumps({"collect": {"wall_s": 3600.0}, "label-splc": {}}))
    assert main(["progress", str(run_dir)]) == 0
    assert "finished (2, 1.0 h)" in capsys.readouterr().out
    assert main(["progress", str(run_dir), "--json"]) == 0
    text = capsys.readouterr().out
    assert "NaN" not in text and json.loads(text)["finished"][1] == {"step": "label-splc", "wall_s": None, "trained_s": None,
                                                            "result": None}


def test_a_directory_that_is_no_run_is_refused_with_exit_code_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(RunDirectoryError):
        run_progress(tmp_path)
    (tmp_path / "steps.json").write_text("{not json")
    assert main(["progress", str(tmp_path)]) == 2
    assert "steps.json" in capsys.readouterr().err


def test_a_training_before_its_first_resume_point_is_started(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The first 5,000 steps of a policy leave no resume point: the cell is listed from its folder, with the age of
    its last written file, so a run that has just started a cell does not look idle."""
    log = run_dir / "policy" / "hr-td3bc-s1" / "run" / "logs" / "trainer.log"
    log.parent.mkdir(parents=True)
    log.write_text("step 100\n")
    os.utime(log, (1_000_000.0, 1_000_000.0))
    progress = run_progress(run_dir, now=1_000_120.0)
    (started,) = progress["started"]  # the finished hr-iql-s0 and the cells with points are not
    assert started.step == "train-hr-td3bc-s1" and started.age_s >= 120.0
    assert main(["progress", str(run_dir)]) == 0
    text = capsys.readouterr().out
    assert "under way (3):" in text and "train-hr-td3bc-s1" in text and "started, no resume point yet" in text
    assert main(["progress", str(run_dir), "--json"]) == 0
    assert [t["step"] for t in json.loads(capsys.readouterr().out)["started"]] == ["train-hr-td3bc-s1"]


def test_a_resumed_training_counts_its_time_over_every_run(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """steps.json's wall_s is the last run's: a reward trained over three sessions showed 28 min of its 2.5 h."""
    (run_dir / "steps.json").write_text(json.dumps({
        "collect": {"wall_s": 1800.0},
        "reward-splc": {"wall_s": 1800.0, "metrics": {"train_seconds": 9000.0}},  # resumed: 2.5 h in all
        "train-hr-iql-s0": {"wall_s": 3600.0, "metrics": {"time_s": 3500.0}}}))  # one run: its wall time stands
    progress = run_progress(run_dir)
    assert [f["trained_s"] for f in progress["finished"]][1:] == [9000.0, 3500.0]
    assert main(["progress", str(run_dir)]) == 0
    text = capsys.readouterr().out
    assert "finished (3, 4.0 h)" in text and "(trained 150.0 min over its runs)" in text
    assert text.count("over its runs") == 1
    assert main(["progress", str(run_dir), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["finished"][0]["trained_s"] is None  # no training: null


def test_finished_cells_show_what_they_gave(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A run of days is read as its cells come in: the test success of an evaluation, the kept step of a policy and
    the held-out accuracy of a reward model, from steps.json alone."""
    (run_dir / "steps.json").write_text(json.dumps({
        "collect": {"wall_s": 40.0},
        "reward-splc": {"wall_s": 1800.0, "metrics": {"train_seconds": 1800.0, "heldout_accuracy": 0.82}},
        "train-splc-iql-s0": {"wall_s": 2400.0, "metrics": {"selected_step": 85000.0, "selected_success": 0.965}},
        "evaluate-splc-iql-s0": {"wall_s": 6.0, "success": 0.96, "collision": 0.04, "episodes": 500.0}}))
    results = {f["step"]: f["result"] for f in run_progress(run_dir)["finished"]}
    assert results == {"collect": None, "reward-splc": "held-out accuracy 0.820",
                       "train-splc-iql-s0": "kept step 85,000 (validation success 96.5%)",
                       "evaluate-splc-iql-s0": "test success 96.0%, collision 4.0%"}
    assert main(["progress", str(run_dir)]) == 0
    text = capsys.readouterr().out
    assert "; test success 96.0%, collision 4.0%" in text and "collect     " in text and "collect; " not in text
