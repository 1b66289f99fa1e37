"""``splc evaluate --perception tracker`` end to end: the simulator renders LiDAR scans, the
evaluator tracks legs and feeds a checkpoint policy the tracked pedestrians."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.e2e


def test_evaluate_a_checkpoint_on_tracked_pedestrians(tmp_path: Path) -> None:
    from adapters.learning.offline_rl.checkpoint import save_checkpoint
    from adapters.learning.offline_rl.config import IQLConfig
    from adapters.learning.offline_rl.registry import make_agent

    ckpt = save_checkpoint(tmp_path / "tiny.pt", make_agent("iql", IQLConfig(kinematics="holonomic", hidden=32, enc_width=32, enc_ffn=64)))
    out = subprocess.run([sys.executable, "-m", "services.cli.main", "evaluate", str(ckpt), "--perception", "tracker", "--episodes", "6",
                          "--worlds", "6", "--out", str(tmp_path / "ev"), "--json"], capture_output=True, text=True, cwd=tmp_path,
                         timeout=300, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    r = json.loads((tmp_path / "ev" / "results.json").read_text())
    assert r == json.loads(out.stdout.strip().splitlines()[-1])
    assert r["perception"] == "tracker" and r["method"].endswith("[tracker]")
    assert r["episodes"] == 6 and r["success"] + r["collision"] + r["timeout"] == pytest.approx(1.0)
    assert r["tracking_scans"] >= 6 and r["tracking_tracks_per_step"] > 0.5
    assert 0.0 < r["tracking_obs_differs"] <= 1.0  # the policy saw tracks, not the ground truth
    assert r["tracking_position_rmse_m"] < 0.5 and 0.0 < r["tracking_recall_3m"] <= 1.0
