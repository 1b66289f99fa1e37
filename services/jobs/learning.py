"""Reward training, relabelling and policy training as jobs: each its own process, run
through the launcher, finished when its JobFinished arrives."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from adapters.bus import Bus, BusConfig
from contracts import JobFinished, keys
from services.jobs.runner import JobError, run_job


def _job(profile: str, service: str, config: dict[str, Any], out: Path, extra: dict[str, dict[str, Any]] | None = None,
         robot: str = "sim0", instance: str = "", *, bus_config: BusConfig) -> JobFinished:
    overrides = {service: {"out_dir": str(out), "robot": robot, **config}, **(extra or {})}

    def expected(_m: JobFinished, _b: Bus) -> dict[str, int]:
        return {}

    name = f"{service}-{instance}" if instance else service
    msg = run_job(profile, overrides, out, JobFinished, keys.stream(robot, JobFinished.STREAM), expected, instance=instance,
                  accept=lambda m: m.job == name, bus_config=bus_config)
    if not msg.ok:
        raise JobError(f"{service}: {msg.message}")
    return msg


def train_reward(labels: Path, out: Path, method: str = "splc", dataset: Path | None = None, *, bus_config: BusConfig,
                 **options: Any) -> JobFinished:
    cfg = {"labels": str(labels.resolve()), "method": method, **options}
    if dataset is not None:
        cfg["dataset"] = str(dataset.resolve())
    return _job("reward", "reward", cfg, out, bus_config=bus_config)


def relabel(dataset: Path, out: Path, column: str, reward_model: Path | None = None, *, bus_config: BusConfig,
            **options: Any) -> JobFinished:
    cfg = {"dataset": str(dataset.resolve()), "column": column, **options}
    if reward_model is not None:
        cfg["reward_model"] = str(reward_model.resolve())
    return _job("relabel", "relabel", cfg, out, bus_config=bus_config)


def train_policy(dataset: Path, out: Path, algo: str = "iql", reward: str = "splc", steps: int = 100_000,
                 eval_every: int = 0, world_profile: str = "reference", instance: str = "", *, bus_config: BusConfig,
                 **options: Any) -> JobFinished:
    """``instance`` (e.g. ``c3``) gives the run its own service names and robot namespaces, so that
    several trainings share one machine's bus at once."""
    eval_robot = f"train{instance}" if instance else "train0"
    cfg = {"dataset": str(dataset.resolve()), "algo": algo, "reward": reward, "steps": steps, "eval_every": eval_every,
           "eval_profile": world_profile, "kinematics": "unicycle" if world_profile == "paper" else "holonomic",
           "eval_robot": eval_robot, **options}
    return _job("train", "trainer", cfg, out, {"train-sim": {"profile": world_profile, "robot": eval_robot}},
                robot=f"job{instance}" if instance else "sim0", instance=instance, bus_config=bus_config)
