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


def _evaluate(ckpt: Path, perception: str, out: Path) -> dict:
    r = subprocess.run([sys.executable, "-m", "services.cli.main", "evaluate", str(ckpt), "--perception", perception,
                        "--episodes", "6", "--worlds", "6", "--out", str(out), "--json"], capture_output=True, text=True,
                       cwd=out.parent, timeout=300, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return json.loads((out / "results.json").read_text())


def test_the_tracker_paths_control_with_true_tracks_is_the_ground_truth(tmp_path: Path) -> None:
    """Every true pedestrian handed to the tracker path's observation builder: the observation is the simulator's,
    so the outcomes are those of --perception truth (issue 19's control)."""
    from adapters.learning.offline_rl.checkpoint import save_checkpoint
    from adapters.learning.offline_rl.config import IQLConfig
    from adapters.learning.offline_rl.registry import make_agent

    ckpt = save_checkpoint(tmp_path / "tiny.pt", make_agent("iql", IQLConfig(encoder="deepsets", hidden=32, set_width=32)))
    truth = _evaluate(ckpt, "truth", tmp_path / "truth")
    true_tracks = _evaluate(ckpt, "true-tracks", tmp_path / "true")
    visible = _evaluate(ckpt, "visible-tracks", tmp_path / "visible")
    assert true_tracks["tracking_obs_differs"] == 0.0 and true_tracks["tracking_padded_peds_per_step"] == 0.0
    for k in ("success", "collision", "timeout", "nav_time_s", "min_separation_m", "path_length_m"):
        assert true_tracks[k] == truth[k], k
    assert visible["perception"] == "visible-tracks" and visible["tracking_tracks_per_step"] <= 6.0
