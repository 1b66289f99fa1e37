"""``splc trial turtlebot-emulated --policy goal --episodes 2 --json``: closed-loop episodes through the real robot path.

Five real processes through the launcher (emulator in episode mode, robot bridge, leg tracker, policy, actuation),
in real time, on loopback only: the SPLC mesh on a private hub, the emulator's router on a port of its own,
multicast scouting off. A shortened world (a 1.5 m crossing circle: the goal 3 m ahead) keeps it under a minute.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO, free_port

pytestmark = pytest.mark.e2e
KEYS = {"profile", "policy", "ros_mapping", "episodes", "seed_start", "success_rate", "collision_rate", "timeout_rate",
        "mean_time_to_goal_s", "min_separation_m", "path_length_m", "scan_to_cmd_ms_p50", "scan_to_cmd_ms_p99", "scans",
        "scans_traced", "commands", "commands_over_limits", "commands_stepped_to_zero", "episode_results", "wall_s"}


def test_trial_runs_two_episodes_judged_by_the_emulator(tmp_path: Path) -> None:
    ros = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "trial"
    args = ["trial", "turtlebot-emulated", "--policy", "goal", "--episodes", "2", "--json", "--out", str(out),
            "--set", f'emulator.ros_listen=["{ros}"]', "--set", f'robot.ros_connect=["{ros}"]',
            "--set", "emulator.circle_radius=1.5"]
    env = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1", "SPLC_HUB": f"tcp/127.0.0.1:{free_port()}"}
    res = subprocess.run([sys.executable, "-m", "services.cli.main", *args], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=150)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    r = json.loads(res.stdout.strip().splitlines()[-1])
    assert set(r) == KEYS and r == json.loads((out / "trial.json").read_text())
    assert r["episodes"] == 2 and r["ros_mapping"] == "rmw_zenoh" and r["policy"] == "goal"
    assert [e["seed"] for e in r["episode_results"]] == [1000, 1001]
    assert all(e["outcome"] in ("success", "collision", "timeout") for e in r["episode_results"])
    assert r["success_rate"] + r["collision_rate"] + r["timeout_rate"] == pytest.approx(1.0)
    for e in r["episode_results"]:
        assert 0 < e["time_s"] <= 24.0 and math.isfinite(e["min_separation_m"]) and e["path_length_m"] >= 0.0
        if e["outcome"] == "success":
            assert e["goal_distance_m"] < 0.3 + 0.306 * 0.25  # the world's goal test, one step of the base ahead
        if e["outcome"] == "collision":
            assert e["min_separation_m"] < 0.0
    assert r["scans_traced"] > 5 and r["scan_to_cmd_ms_p50"] <= r["scan_to_cmd_ms_p99"]
    # the governor's immediate safety stops step to zero by design and are counted apart; over the limits, at most
    # a transport stall's burst
    assert r["commands"] > 50 and 0 <= r["commands_over_limits"] <= 2 and r["commands_stepped_to_zero"] >= 0

    again = subprocess.run([sys.executable, "-m", "services.cli.main", *args], cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=60)
    assert again.returncode == 2 and "trial.json" in again.stderr and len(again.stderr.strip().splitlines()) == 1
