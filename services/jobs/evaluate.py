"""``splc evaluate``: the evaluate profile as a job; returns the evaluation metrics."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from adapters.bus import Bus, BusConfig
from contracts import EvaluationFinished, keys
from services.jobs.runner import run_job
from splc_domain.crowd.seeds import TEST_SIZE
from splc_domain.crowd.config import DEFAULT_PROFILE


def evaluate(policy: str, out: Path, episodes: int = TEST_SIZE, world_profile: str = DEFAULT_PROFILE, worlds: int = TEST_SIZE,
             label: str = "", robot: str = "eval0", seed_plan: str = "test", seed_start: int = 0, device: str = "cpu", instance: str = "",
             perception: str = "truth", lidar: dict[str, float] | None = None, *, bus_config: BusConfig) -> dict[str, Any]:
    """The evaluation's results, with ``out`` the directory holding them. ``instance`` runs it under its own
    service names and robot namespace (concurrent evaluations).

    ``perception="tracker"``: the policy sees leg-tracker tracks from the simulator's LiDAR scans instead of the
    true pedestrians (the evaluator asks the simulator for scans in its RunRequest). ``lidar``: the simulator's
    sensor settings for it (``lidar_noise_m``, ``lidar_dropout``; a harsher sensor), its defaults where not given."""
    robot = f"eval{instance}" if instance else robot
    overrides = {
        "sim": {"robot": robot, "profile": world_profile, "worlds": worlds, "serve_requests": True, **(lidar or {})},
        "evaluator": {"robot": robot, "profile": world_profile, "policy": policy, "episodes": episodes, "worlds": worlds,
                      "out_dir": str(out), "label": label, "seed_plan": seed_plan, "seed_start": seed_start, "device": device,
                      "perception": perception},
    }

    def expected(_m: EvaluationFinished, _b: Bus) -> dict[str, int]:
        return {}

    run_job("evaluate", overrides, out, EvaluationFinished, keys.stream(robot, EvaluationFinished.STREAM), expected, instance=instance,
            bus_config=bus_config)
    return {**json.loads((out / "results.json").read_text()), "out": str(out)}
