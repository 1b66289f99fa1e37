"""``splc evaluate`` end to end: a simulator serving requests and the evaluator as processes."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.e2e


def test_evaluate_the_behaviour_policy_on_test_seeds(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "services.cli.main", "evaluate", "behaviour", "--episodes", "40", "--worlds", "20",
                          "--out", str(tmp_path / "ev"), "--json"], capture_output=True, text=True, cwd=tmp_path, timeout=300,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    assert out.returncode == 0, out.stdout + out.stderr
    r = json.loads(out.stdout.strip().splitlines()[-1])
    for key in ("episodes", "success", "collision", "timeout", "nav_time_s", "path_length_m", "discomfort", "min_separation_m", "jerk"):
        assert key in r
    assert r["episodes"] == 40 and r["success"] + r["collision"] + r["timeout"] == pytest.approx(1.0)
    assert 0.5 < r["success"] < 0.95
    assert (tmp_path / "ev" / "results.md").read_text().startswith("| method |")
    again = json.loads((tmp_path / "ev" / "results.json").read_text())
    assert again["success"] == r["success"]
