"""Reward training, relabelling and policy training as jobs: each its own process, run
through the launcher, finished when its JobFinished arrives.

Each helper takes the service's config (built by a command's flags or by ``PipelineSizes``) and
sets only what the job owns: the output directory, the bus namespaces and absolute data paths.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from adapters.bus import Bus, BusConfig
from contracts import JobFinished, keys
from services.jobs.runner import JobError, run_job
from services.perceive.service import PerceiveConfig
from services.relabel.service import RelabelConfig
from services.reward_learner.service import RewardLearnerConfig
from services.runtime.config import config_to_dict
from services.runtime.job_service import JobConfig
from services.trainer.service import TrainerConfig
from splc_domain.crowd import get_profile


def trainer_world(world: str) -> dict[str, str]:
    """The trainer's settings that follow from the world profile: its evaluations' world and its robot's actions."""
    return {"eval_profile": world, "kinematics": get_profile(world).kinematics}


def _absolute(path: str) -> str:
    """A data path the service reads however it is started; empty stays empty (an unset optional path)."""
    return str(Path(path).resolve()) if path else path


def _job(profile: str, service: str, config: JobConfig, out: Path, extra: dict[str, dict[str, object]] | None = None,
         robot: str = "sim0", instance: str = "", *, bus_config: BusConfig) -> JobFinished:
    job = dataclasses.replace(config, out_dir=str(out), robot=robot)
    # Every setting goes to the service, so that it runs exactly this config, but for the two that are not
    # the job's: the launcher names each process, and the deploy profile keeps its log level.
    settings = {k: v for k, v in config_to_dict(job).items() if k not in ("name", "log_level")}
    overrides = {service: settings, **(extra or {})}

    def expected(_m: JobFinished, _b: Bus) -> dict[str, int]:
        return {}

    name = f"{service}-{instance}" if instance else service
    msg = run_job(profile, overrides, out, JobFinished, keys.stream(robot, JobFinished.STREAM), expected, instance=instance,
                  accept=lambda m: m.job == name, bus_config=bus_config)
    if not msg.ok:
        raise JobError(f"{service}: {msg.message}")
    return msg


def train_reward(config: RewardLearnerConfig, out: Path, bus_config: BusConfig) -> JobFinished:
    return _job("reward", "reward", dataclasses.replace(config, labels=_absolute(config.labels),
                                                         dataset=_absolute(config.dataset)), out, bus_config=bus_config)


def relabel(config: RelabelConfig, out: Path, bus_config: BusConfig) -> JobFinished:
    return _job("relabel", "relabel", dataclasses.replace(config, dataset=_absolute(config.dataset),
                                                           reward_model=_absolute(config.reward_model)), out,
                bus_config=bus_config)


def perceive(config: PerceiveConfig, out: Path, bus_config: BusConfig) -> JobFinished:
    return _job("perceive", "perceive", dataclasses.replace(config, dataset=_absolute(config.dataset)), out,
                bus_config=bus_config)


def train_policy(config: TrainerConfig, out: Path, bus_config: BusConfig, instance: str = "") -> JobFinished:
    """A simulator of the config's ``eval_profile`` world serves the periodic evaluations. ``instance``
    (e.g. ``c3``) gives the run its own service names and robot namespaces, so that several trainings
    share one machine's bus at once."""
    eval_robot = f"train{instance}" if instance else "train0"
    job = dataclasses.replace(config, dataset=_absolute(config.dataset), eval_robot=eval_robot)
    return _job("train", "trainer", job, out, {"train-sim": {"profile": config.eval_profile, "robot": eval_robot}},
                robot=f"job{instance}" if instance else "sim0", instance=instance, bus_config=bus_config)
