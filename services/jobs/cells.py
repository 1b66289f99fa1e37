"""The steps of a run directory as cells: what each runs, what it reads and what it writes.

``splc pipeline`` and ``splc compare`` build these and hand them to an executor (local: here, on this
machine's bus; ray: on a cluster's nodes), so that the same steps make the same directory wherever
they run. Each ``run_*`` is the step itself, a module-level function taking the bus it runs on; each
``*_cell`` names its inputs and outputs for the executor.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from adapters.bus import BusConfig
from adapters.cluster import Cell
from contracts import JobFinished
from services.perceive.service import PerceiveConfig
from services.relabel.service import RelabelConfig
from services.report import plain
from services.reward_learner.service import RewardLearnerConfig
from services.trainer.service import TrainerConfig


def job_result(msg: JobFinished, out: str) -> dict[str, Any]:
    """A job step's record; ``out`` names the output the step stands for (said on --resume, read by the next steps)."""
    return {"outputs": dict(msg.outputs), "metrics": dict(msg.metrics), "out": msg.outputs[out]}


def _on_gpu(device: str) -> float:
    return 1.0 if device.startswith("cuda") else 0.0


# -- collect ---------------------------------------------------------------------------------
def run_collect(world: str, transitions: int, out: Path, *, bus_config: BusConfig) -> dict[str, Any]:
    from services.jobs.collect import collect

    return plain(collect(world, transitions, out, progress=False, bus_config=bus_config))


def collect_cell(root: Path, world: str, transitions: int) -> Cell:
    out = root / "collect"
    return Cell("collect", run_collect, {"world": world, "transitions": transitions, "out": out}, outputs=(out,))


# -- label sets -------------------------------------------------------------------------------
def run_label(dataset: Path, label_set: str, queries: int, out: Path, seed: int, *, bus_config: BusConfig,
              **options: Any) -> dict[str, Any]:
    from services.jobs.label import label

    return plain(label(dataset, label_set, queries, out, seed=seed, bus_config=bus_config, **options))


def label_cell(root: Path, dataset: Path, label_set: str, queries: int, seed: int, human_labels: str = "") -> Cell:
    """Method ``human`` reads people's labels (``human_labels``, a file or a label-ui session) besides the dataset."""
    out = root / "labels" / label_set
    people = {"human_labels": human_labels} if human_labels else {}
    inputs = (dataset, *((Path(human_labels),) if human_labels else ()))
    return Cell(f"label-{label_set}", run_label, {"dataset": dataset, "label_set": label_set, "queries": queries,
                                                  "out": out, "seed": seed, **people}, inputs=inputs, outputs=(out,))


# -- reward models and relabelling ------------------------------------------------------------
def run_reward(config: RewardLearnerConfig, out: Path, *, bus_config: BusConfig) -> dict[str, Any]:
    from services.jobs.learning import train_reward

    return job_result(train_reward(config, out, bus_config), "model")


REWARD_DIR, POLICY_DIR = "reward", "policy"
RESUMABLE = {REWARD_DIR: "reward-", POLICY_DIR: "train-"}
"""The folders of a run directory whose trainings write resume points, and the prefix of their steps' names: the
reward model of method M is step ``reward-M`` in ``reward/M``, the policy of TAG step ``train-TAG`` in ``policy/TAG``."""


def reward_step(method: str) -> str:
    return RESUMABLE[REWARD_DIR] + method


def train_step(tag: str) -> str:
    return RESUMABLE[POLICY_DIR] + tag


def reward_cell(root: Path, method: str, config: RewardLearnerConfig) -> Cell:
    out = root / REWARD_DIR / method
    return Cell(reward_step(method), run_reward, {"config": config, "out": out},
                inputs=(Path(config.labels).resolve(), Path(config.dataset).resolve()), outputs=(out,),
                gpus=_on_gpu(config.device))


def run_relabel(config: RelabelConfig, out: Path, *, bus_config: BusConfig) -> dict[str, Any]:
    from services.jobs.learning import relabel

    return job_result(relabel(config, out, bus_config), "dataset")


def relabel_cell(root: Path, method: str, config: RelabelConfig) -> Cell:
    """Every relabelling adds its column to the one directory ``root/data`` (what it holds travels with the cell)."""
    out = root / "data"
    inputs = (Path(config.dataset).resolve(), *((Path(config.reward_model).resolve(),) if config.reward_model else ()))
    return Cell(f"relabel-{method}", run_relabel, {"config": config, "out": out}, inputs=inputs, outputs=(out,))


def run_perceive(config: PerceiveConfig, out: Path, *, bus_config: BusConfig) -> dict[str, Any]:
    from services.jobs.learning import perceive

    return job_result(perceive(config, out, bus_config), "dataset")


def perceive_cell(root: Path, config: PerceiveConfig) -> Cell:
    """The tracker's view joins the relabelled columns in ``root/data``."""
    out = root / "data"
    return Cell("perceive", run_perceive, {"config": config, "out": out}, inputs=(Path(config.dataset).resolve(),),
                outputs=(out,))


# -- policies and their evaluations -----------------------------------------------------------
def run_train(config: TrainerConfig, out: Path, instance: str, *, bus_config: BusConfig) -> dict[str, Any]:
    from services.jobs.learning import train_policy

    return job_result(train_policy(config, out, bus_config, instance=instance), "policy")


def train_cell(root: Path, tag: str, config: TrainerConfig, instance: str = "") -> Cell:
    out = root / POLICY_DIR / tag
    return Cell(train_step(tag), run_train, {"config": config, "out": out, "instance": instance},
                inputs=(Path(config.dataset).resolve(),), outputs=(out,), gpus=_on_gpu(config.device))


def run_evaluate(policy: str, out: Path, episodes: int, world: str, label: str, instance: str = "",
                 perception: str = "truth", *, bus_config: BusConfig) -> dict[str, Any]:
    from services.jobs.evaluate import evaluate

    return plain(evaluate(policy, out, episodes, world, label=label, instance=instance, perception=perception,
                          bus_config=bus_config))


def evaluate_cell(root: Path, name: str, policy: str, episodes: int, world: str, label: str, instance: str = "",
                  perception: str = "truth") -> Cell:
    """Evaluation ``name`` (``evaluate-<name>``, results in ``eval/<name>``) of a policy file, or of ``behaviour``."""
    out = root / "eval" / name
    inputs = () if policy == "behaviour" else (Path(policy).resolve(),)
    return Cell(f"evaluate-{name}", run_evaluate, {"policy": policy, "out": out, "episodes": episodes, "world": world,
                                                    "label": label, "instance": instance, "perception": perception},
                inputs=inputs, outputs=(out,))
