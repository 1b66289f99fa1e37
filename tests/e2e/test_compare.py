"""``splc compare`` on a tiny dataset: shared data, two workers, Table III rows with intervals over seeds."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.e2e


SETTINGS = ["--algos", "iql", "--seeds", "0,1", "--transitions", "4000", "--queries", "16", "--reward-steps", "20",
            "--rl-steps", "100", "--encoder", "mlp", "--episodes", "6", "--eval-every", "0", "--workers", "2"]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}


@pytest.fixture(scope="module")
def matrix(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess[str]]:
    """One small comparison; the test of people's labels adds its row to the same run with --resume."""
    tmp = tmp_path_factory.mktemp("compare")
    out = tmp / "cmp"
    cmd = [sys.executable, "-m", "services.cli.main", "compare", "--methods", "hr,rpr,splc", "--method-seeds", "rpr=1",
           *SETTINGS, "--out", str(out), "--json"]
    return out, subprocess.run(cmd, capture_output=True, text=True, cwd=tmp, timeout=900, env=ENV)


def test_compare_runs_the_matrix_on_shared_data(matrix: tuple[Path, subprocess.CompletedProcess[str]]) -> None:
    out, p = matrix
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    res = json.loads(p.stdout.strip().splitlines()[-1])
    assert not res["failed"]
    rows = {r["method"]: r for r in res["table"]}
    assert set(rows) == {"HR-IQL", "RPR-IQL", "SPLC-IQL"}
    for label in ("HR-IQL", "SPLC-IQL"):
        r = rows[label]
        assert r["n"] == 2 and r["seeds"] == [0, 1] and 0.0 <= r["success"] <= 1.0 and "paper" in r
        assert math.isfinite(r["collision_ci95"])  # two seeds give an interval
    assert rows["RPR-IQL"]["seeds"] == [1] and rows["RPR-IQL"]["collision_ci95"] is None  # --method-seeds rpr=1: no interval (JSON null)
    assert len(res["cells"]) == 5 and all(c["eval"]["episodes"] == 6 for c in res["cells"])
    # one dataset and one relabelled copy for every cell, one label set per labelling method
    steps = json.loads((out / "steps.json").read_text())
    assert [k for k in steps if k.startswith("collect")] == ["collect"]
    assert {k for k in steps if k.startswith("label-")} == {"label-splc", "label-hpr"}
    assert {k for k in steps if k.startswith("reward-")} == {"reward-rpr", "reward-splc"}
    assert set(res["rewards"]) == {"hr", "rpr", "splc"} and "auc_collision_vs_goal" in res["rewards"]["hr"]
    assert "SPLC-IQL | 2 |" in (out / "compare.md").read_text()
    # the paper's claim, seed by seed: SPLC against HR over both seeds, against RPR over the one seed they share
    pairs = {p["baseline"]: p for p in res["paired"]}
    assert set(pairs) == {"hr", "rpr"} and pairs["hr"]["seeds"] == [0, 1] and pairs["rpr"]["seeds"] == [1]
    assert pairs["hr"]["mean"] == pytest.approx(rows["SPLC-IQL"]["success"] - rows["HR-IQL"]["success"])
    assert pairs["rpr"]["verdict"] == "undecided" and "| SPLC vs HR | IQL | 0, 1 |" in (out / "compare.md").read_text()
    # Fig. 4: every method and the behaviour policy on the same test cases
    assert res["figures"] == [f"figures/test_case_{i}.png" for i in range(3)]
    assert all((out / f).stat().st_size > 10_000 for f in res["figures"])


def test_compare_gives_peoples_labels_a_row(matrix: tuple[Path, subprocess.CompletedProcess[str]], tmp_path: Path) -> None:
    """``--methods human`` with a label-ui session of the run's own dataset, added to the run above with --resume
    (its dataset, HR column and HR cells are reused); a session of another dataset is refused."""
    from services.label_ui.session import LabelSession, SessionSettings

    out, first = matrix
    assert first.returncode == 0, first.stderr[-3000:]
    people = tmp_path / "people"
    session = LabelSession(out / "collect" / "dataset", people, SessionSettings(queries=16))
    try:
        for p in range(16):
            session.answer({"kind": "label", "annotator": "ann", "pair": p, "choice": ("left", "right", "equal")[p % 3]})
    finally:
        session.close()
    base = [sys.executable, "-m", "services.cli.main", "compare", *SETTINGS, "--json"]
    p = subprocess.run(base + ["--methods", "hr,human", "--human-labels", str(people), "--resume", "--out", str(out)],
                       capture_output=True, text=True, cwd=tmp_path, timeout=900, env=ENV)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    res = json.loads(p.stdout.strip().splitlines()[-1])
    assert {r["method"] for r in res["table"]} == {"HR-IQL", "HUMAN-IQL"} and not res["failed"]
    assert "collect: reusing" in p.stdout and "train-hr-iql-s0: reusing" in p.stdout  # only human's steps ran
    steps = json.loads((out / "steps.json").read_text())
    assert steps["label-human"]["queries_recorded"] == 16 and "reward-human" in steps
    assert 0.0 <= res["rewards"]["human"]["heldout_accuracy"] <= 1.0

    foreign = tmp_path / "foreign.jsonl"
    foreign.write_text(json.dumps({"pair": 0, "start0": 0, "start1": 30, "label": 0, "dataset": "ffffffffffffffff"}) + "\n")
    bad = subprocess.run(base + ["--methods", "hr,human", "--human-labels", str(foreign), "--resume", "--out", str(out)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=900, env=ENV)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stdout[-2000:] + bad.stderr
    assert "holds labels of dataset ffffffffffffffff" in bad.stderr
