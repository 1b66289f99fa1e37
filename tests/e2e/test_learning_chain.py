"""The learning chain on a tiny dataset, every step its own processes over the bus:
label -> reward train -> relabel -> train (each algorithm, a few hundred steps) -> evaluate."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from adapters import dataset_store
from tests.conftest import REPO

pytestmark = pytest.mark.e2e


def _service_processes(run_dir: Path) -> list[str]:
    """Command lines of live processes started with a config under ``run_dir``."""
    out = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    return [line for line in out.splitlines() if str(run_dir) in line and "services." in line]


def splc(*args: str, cwd: Path) -> dict[str, object]:
    out = subprocess.run([sys.executable, "-m", "services.cli.main", *args, "--json"], capture_output=True, text=True, cwd=cwd,
                         timeout=900, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def chain(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("chain")
    splc("collect", "--transitions", "4000", "--worlds", "16", "--out", str(tmp / "c"), "--no-progress", cwd=tmp)
    splc("label", str(tmp / "c"), "--method", "splc", "--queries", "16", "--out", str(tmp / "l"), cwd=tmp)
    r = splc("reward", "train", "--labels", str(tmp / "l"), "--dataset", str(tmp / "c"), "--steps", "20", "--out", str(tmp / "r"), cwd=tmp)
    splc("reward", "relabel", "--dataset", str(tmp / "c" / "dataset"), "--model", str(r["outputs"]["model"]),  # type: ignore[index]
         "--column", "splc", "--out", str(tmp / "d"), cwd=tmp)
    splc("reward", "relabel", "--dataset", str(tmp / "d"), "--column", "hr", "--out", str(tmp / "d"), cwd=tmp)
    return {"tmp": tmp, "data": tmp / "d", "reward": tmp / "r"}


def test_reward_report_has_the_acceptance_figures(chain: dict[str, Path]) -> None:
    report = json.loads((chain["reward"] / "report.json").read_text())
    assert 0.0 <= report["heldout_accuracy"] <= 1.0 and 0.0 <= report["auc_collision_vs_goal"] <= 1.0


def test_relabelled_dataset_has_both_columns(chain: dict[str, Path]) -> None:
    data = dataset_store.load(chain["data"])
    for col in ("splc", "hr"):
        r = data.reward_column(col)
        assert r.shape == (4000,) and np.isfinite(r).all()
    assert set(data.meta["reward_columns"]) == {"splc", "hr"}


@pytest.mark.parametrize("algo, reward, steps", [("iql", "splc", 200), ("td3bc", "hr", 200), ("cql", "splc", 40)])
def test_train_each_algorithm_and_evaluate(chain: dict[str, Path], algo: str, reward: str, steps: int) -> None:
    tmp = chain["tmp"]
    t = splc("train", "--dataset", str(chain["data"]), "--algo", algo, "--reward", reward, "--steps", str(steps),
             "--encoder", "mlp", "--out", str(tmp / f"p-{algo}"), cwd=tmp)
    policy = str(t["outputs"]["policy"])  # type: ignore[index]
    e = splc("evaluate", policy, "--episodes", "6", "--worlds", "6", "--out", str(tmp / f"e-{algo}"), cwd=tmp)
    assert e["episodes"] == 6 and e["success"] + e["collision"] + e["timeout"] == pytest.approx(1.0)  # type: ignore[operator]


def test_a_critic_past_its_q_bound_is_reported(chain: dict[str, Path]) -> None:
    """Rewards scaled to 1e-9 allow |Q| of about 1e-6 at most; the critic says more from the start, so the trainer warns
    and names the first such step in its metrics and every such step in history.json."""
    tmp = chain["tmp"]
    t = splc("train", "--dataset", str(chain["data"]), "--algo", "td3bc", "--reward", "hr", "--steps", "200",
             "--reward-scale", "1e-9", "--encoder", "mlp", "--out", str(tmp / "p-bound"), cwd=tmp)
    assert t["metrics"]["q_over_bound_step"] == 100  # type: ignore[index]
    history = json.loads((tmp / "p-bound" / "history.json").read_text())
    assert [r["step"] for r in history["train"] if "q_over_bound" in r] == [100, 200]
    assert "the critic is diverging" in (tmp / "p-bound" / "run" / "logs" / "trainer.log").read_text()


def test_keep_best_chooses_among_periodic_evaluations(chain: dict[str, Path]) -> None:
    tmp = chain["tmp"]
    t = splc("train", "--dataset", str(chain["data"]), "--algo", "iql", "--reward", "splc", "--steps", "60",
             "--encoder", "mlp", "--eval-every", "30", "--eval-episodes", "4", "--keep-best", "--out", str(tmp / "p-best"), cwd=tmp)
    history = json.loads((tmp / "p-best" / "history.json").read_text())
    evals = [e for e in history["eval"] if "success" in e]
    assert [e["step"] for e in evals] == [30, 60]
    best = max(evals, key=lambda e: (e["success"], -e["collision"], e["step"]))
    assert t["metrics"]["selected_step"] == best["step"] and t["metrics"]["selected_success"] == best["success"]  # type: ignore[index]
    assert history["selected"][0]["step"] == best["step"]
    assert (tmp / "p-best" / "policy.pt").exists() and (tmp / "p-best" / "policy_last.pt").exists()


def test_reward_validation_split_and_row_permutation(chain: dict[str, Path]) -> None:
    tmp = chain["tmp"]
    r = splc("reward", "train", "--labels", str(tmp / "l"), "--steps", "10", "--validation-fraction", "0.25",
             "--permute-peds", "--out", str(tmp / "r-val"), cwd=tmp)
    report = json.loads((tmp / "r-val" / "report.json").read_text())
    assert report["counts"]["validation"] >= 1 and report["config"]["permute_peds"] is True
    assert report["selected_step"] == 10 and r["metrics"]["validation_accuracy"] == report["validation_accuracy"]  # type: ignore[index]
    assert report["resumed_from_step"] == 0 and (tmp / "r-val" / "resume.pt").exists()  # the last step's point stays


def test_reward_kept_by_its_label_free_auc(chain: dict[str, Path]) -> None:
    """``--selection auc`` keeps the logged state whose reward best ranks the dataset's last second before the goal
    above the last second before a collision; the report logs that score at every log step, next to validation."""
    tmp = chain["tmp"]
    r = splc("reward", "train", "--labels", str(tmp / "l"), "--dataset", str(tmp / "c"), "--steps", "300",
             "--selection", "auc", "--validation-fraction", "0.25", "--threads", "1", "--out", str(tmp / "r-auc"), cwd=tmp)
    report = json.loads((tmp / "r-auc" / "report.json").read_text())
    scores = {int(h[0]): h[5] for h in report["history"]}
    assert sorted(scores) == [100, 200, 300] and all(0.0 <= a <= 1.0 for a in scores.values())
    assert report["selection"] == "auc" and report["selected_auc"] == max(scores.values())
    assert scores[report["selected_step"]] == max(scores.values())
    assert r["metrics"]["selected_auc"] == report["selected_auc"]  # type: ignore[index]
    refused = subprocess.run([sys.executable, "-m", "services.cli.main", "reward", "train", "--labels", str(tmp / "l"),
                              "--selection", "auc", "--out", str(tmp / "r-auc-refused")], capture_output=True, text=True,
                             cwd=tmp, timeout=120, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert refused.returncode == 2 and "dataset" in refused.stdout and not (tmp / "r-auc-refused").exists()


@pytest.mark.parametrize("stop", ["SIGINT", "SIGTERM"])
def test_a_stopped_reward_training_resumes_where_it_stopped(chain: dict[str, Path], stop: str) -> None:
    """Ctrl-C (or a kill) of ``splc reward train`` stops the service before its next step; the same command
    again continues from the last resume point (every 100 steps) instead of starting over."""
    import signal
    import time

    tmp = chain["tmp"]
    out = tmp / f"r-stop-{stop}"
    args = ["reward", "train", "--labels", str(tmp / "l"), "--steps", "200", "--threads", "1", "--out", str(out)]
    # A shell starts background jobs with SIGINT ignored, and Python then keeps ignoring it: give the command
    # the default disposition, as in a terminal, whatever started pytest.
    proc = subprocess.Popen([sys.executable, "-m", "services.cli.main", *args, "--json"], cwd=tmp, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**os.environ, "PYTHONPATH": str(REPO)},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 300
        while not (out / "resume.pt").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (out / "resume.pt").exists(), "no resume point was written"
        proc.send_signal(getattr(signal, stop))
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130 and "interrupted" in err, err[-2000:]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (out / "reward_model.pt").exists(), "the training finished before it could be stopped"
    assert not _service_processes(out), "a service outlived the command that was stopped"
    splc(*args, cwd=tmp)
    report = json.loads((out / "report.json").read_text())
    assert report["resumed_from_step"] == 100 and report["steps"] == 200  # the one resume point before the stop
    assert (out / "resume.pt").exists()  # the last step's: started again, the job writes the same model untrained
    again = splc(*args, cwd=tmp)
    assert again["metrics"]["resumed_from_step"] == 200 and again["metrics"]["heldout_loss"] == report["heldout_loss"]  # type: ignore[index]


def test_a_stopped_policy_training_resumes_where_it_stopped(chain: dict[str, Path]) -> None:
    """A SIGTERM to ``splc train`` stops the trainer before its next step; the same command again continues
    from the last resume point and gives the same history as far as it goes."""
    import signal
    import time

    tmp = chain["tmp"]
    out = tmp / "p-stop"
    args = ["train", "--dataset", str(chain["data"]), "--algo", "td3bc", "--reward", "hr", "--steps", "1000",
            "--encoder", "mlp", "--threads", "1", "--resume-every", "200", "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-m", "services.cli.main", *args, "--json"], cwd=tmp, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        deadline = time.monotonic() + 300
        while not (out / "resume.pt").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (out / "resume.pt").exists(), "no resume point was written"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130 and "interrupted" in err, err[-2000:]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (out / "policy.pt").exists(), "the training finished before it could be stopped"
    assert not _service_processes(out), "a service outlived the command that was stopped"
    t = splc(*args, cwd=tmp)
    resumed = int(t["metrics"]["resumed_from_step"])  # type: ignore[index]
    # asked to stop, the trainer went on to its next log step (every 100) and kept a point there
    assert resumed >= 200 and resumed % 100 == 0 and resumed < 1000
    history = json.loads((out / "history.json").read_text())
    assert [r["step"] for r in history["train"]] == list(range(100, 1001, 100))  # the steps before the stop are kept
    assert (out / "policy.pt").exists() and (out / "resume.pt").exists()  # the last step's point stays
    assert "resumed at step" in (out / "run" / "logs" / "trainer.log").read_text()
    # started again after its end (a driver that died before it logged the step): the same policy, no training
    again = splc(*args, cwd=tmp)
    assert again["metrics"]["resumed_from_step"] == 1000  # type: ignore[index]
    assert json.loads((out / "history.json").read_text()) == history


def test_the_reward_model_is_relabelled_in_the_action_frame_it_was_trained_in(chain: dict[str, Path]) -> None:
    """The chain's model reads the stored (world-frame) actions; --action-frame goal rotated ones."""
    tmp = chain["tmp"]
    chain_report = json.loads((chain["reward"] / "report.json").read_text())
    assert chain_report["config"]["action_frame"] == "world"
    assert dataset_store.load(chain["data"]).meta["reward_columns"]["splc"]["action_frame"] == "world"
    r = splc("reward", "train", "--labels", str(tmp / "l"), "--dataset", str(tmp / "c"), "--steps", "20",
             "--action-frame", "goal", "--threads", "1", "--out", str(tmp / "r-goal"), cwd=tmp)
    assert json.loads((tmp / "r-goal" / "report.json").read_text())["config"]["action_frame"] == "goal"
    splc("reward", "relabel", "--dataset", str(tmp / "c" / "dataset"), "--model", str(r["outputs"]["model"]),  # type: ignore[index]
         "--column", "splc", "--out", str(tmp / "d-goal"), cwd=tmp)
    relabelled = dataset_store.load(tmp / "d-goal")
    assert relabelled.meta["reward_columns"]["splc"]["action_frame"] == "goal"
    world = dataset_store.load(chain["data"]).reward_column("splc")
    goal = relabelled.reward_column("splc")
    assert goal.shape == world.shape and not np.allclose(goal, world)  # same seed and steps, another input frame


def test_perceive_adds_the_trackers_view_and_the_trainer_learns_on_it(chain: dict[str, Path]) -> None:
    tmp = chain["tmp"]
    p = splc("perceive", "--dataset", str(chain["data"]), "--out", str(tmp / "v"), "--degraded-share", "0.5", cwd=tmp)
    m = p["metrics"]
    assert m["replay_rows"] == 4000 and m["replay_outcome_differs"] == 0  # type: ignore[index]
    assert m["replay_max_obs_error"] < 1e-3 and 0.8 < m["tracking_recall_3m"] <= 1.0  # type: ignore[index, operator]
    data = dataset_store.load(tmp / "v")
    view = data.observation_view("tracker")
    assert view["observations"].shape == view["next_observations"].shape == data.arrays["observations"].shape
    assert not np.array_equal(view["observations"], data.arrays["observations"])
    assert data.reward_column("splc").shape == (4000,)  # the relabelled columns come along
    assert "observation_views" not in dataset_store.load(chain["data"]).meta  # the input is left as it was
    info = data.meta["observation_views"]["tracker"]
    assert abs(info["degraded_episodes"] - m["replay_episodes"] / 2) <= 2  # type: ignore[index, operator]
    splc("train", "--dataset", str(tmp / "v"), "--algo", "iql", "--reward", "splc", "--steps", "50", "--encoder", "mlp",
         "--perception", "tracker-replay", "--out", str(tmp / "p-replay"), cwd=tmp)
    assert (tmp / "p-replay" / "policy.pt").exists()
    bare = subprocess.run([sys.executable, "-m", "services.cli.main", "train", "--dataset", str(chain["data"]), "--steps", "5",
                           "--perception", "tracker-replay", "--out", str(tmp / "p-bare")], capture_output=True, text=True,
                          cwd=tmp, timeout=300, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert bare.returncode == 2 and "perception" in bare.stderr and "splc perceive" in bare.stderr  # refused at start
