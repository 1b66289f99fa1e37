"""The reward study's table and plot (services/report/reward_study.py) from a study directory's JSON files."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from services.report import reward_study

pytestmark = pytest.mark.unit


def _variant(study: Path, name: str, held: float, auc: float, success: float | None) -> None:
    (study / f"reward-{name}").mkdir(parents=True)
    report = {"config": {"action_frame": "world", "batch_size": 64, "ensemble": 1}, "selection": "auc", "steps": 3000, "selected_step": 700,
              "heldout_accuracy": held, "validation_accuracy": 0.8, "selected_auc": auc - 0.01, "auc_collision_vs_goal": auc,
              "history": [[100, 0.6, 0.7, 0.75, 0.6, auc - 0.02], [200, 0.5, 0.8, 0.8, 0.55, auc - 0.01]]}
    (study / f"reward-{name}" / "report.json").write_text(json.dumps(report))
    if success is not None:
        (study / f"iql-{name}.json").write_text(json.dumps({"metrics": {"selected_step": 20000.0, "selected_success": 0.9}}))
        (study / f"eval-{name}.json").write_text(json.dumps({"success": success, "collision": 1 - success, "timeout": 0.0}))


def test_rows_table_and_plot_from_a_study_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _variant(tmp_path, "w-auc", 0.86, 0.95, 0.97)
    _variant(tmp_path, "g-val", 0.90, 0.91, None)  # its policy still training: listed without a success
    (tmp_path / "eval-s1-w-auc.json").write_text(json.dumps({"success": 0.91}))  # a second IQL seed on w-auc's reward
    (tmp_path / "eval-s2-w-auc.json").write_text("{not json")  # one still being written: left out
    assert reward_study.main([str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "study.json").read_text())
    assert [r["variant"] for r in rows] == ["g-val", "w-auc"]
    assert rows[1]["success"] == 0.97 and rows[1]["policy_kept_step"] == 20000 and rows[0]["success"] is None
    assert rows[1]["other_seeds"] == {"1": 0.91} and rows[1]["mean_success"] == pytest.approx(0.94)
    assert rows[0]["other_seeds"] == {} and rows[0]["mean_success"] is None
    table = (tmp_path / "study.md").read_text()
    assert ("| w-auc | world | 64 (1) | auc | 3000 (700) | 0.860 | 0.800 | 0.950 | 20000 | 97.0% | 3.0% | s1 91.0% | 94.0% |"
            in table)
    assert "| g-val |" in table and table in capsys.readouterr().out
    assert (tmp_path / "study.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_directory_without_variants_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert reward_study.main([str(tmp_path)]) == 2
    assert reward_study.main([str(tmp_path / "missing")]) == 2
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 2 and "no reward-* variant" in out[0] and not (tmp_path / "study.json").exists()
