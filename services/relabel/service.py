"""Gives every transition a reward from a learned model, or the HR handcrafted reward.

Windowing (``window``): ``sliding`` (default) scores transition t with the L-step
window ending at t inside its episode (left-padded at the episode start) and takes
the model's per-step reward at the last position, as Preference Transformer's
relabelling does; ``episode`` feeds whole episodes as the reference code does
(its per-step outputs then scale roughly as 1/T, a mismatch with training that
the reference keeps). ``normalise``: none (reference), minmax, zscore, traj_range.

The output is a dataset directory sharing the input's arrays (hard links) with one
``reward_<column>.npy`` per relabelled column; the trainer reads it by column name.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from adapters.dataset_store import is_dataset
from services.runtime.job_service import JobConfig, JobService
from services.runtime import ConfigError, opt


@dataclasses.dataclass(frozen=True)
class RelabelConfig(JobConfig):
    dataset: str = ""
    """Input dataset directory."""
    column: str = "splc"
    """Name of the reward column to write (splc, hpr, rpr, ...); hr writes the handcrafted reward, without a model."""
    reward_model: str = ""
    """Reward model file (reward_model.pt); none with column hr."""
    window: str = opt("sliding", choices=("sliding", "episode"))
    """sliding: L-step window ending at t (Preference Transformer); episode: whole episodes (reference code)."""
    length: int = opt(15, ge=1, le=100)
    """Sliding window length (the query length)."""
    normalise: str = opt("none", choices=("none", "minmax", "zscore", "traj_range"))
    """Optional normalisation of the learned reward."""
    device: str = "cpu"
    """Torch device."""

    def validate(self) -> None:
        if not self.dataset or not is_dataset(self.dataset):
            raise ConfigError(f"dataset: {self.dataset!r} is not a dataset directory")
        if self.column != "hr" and not self.reward_model:
            raise ConfigError("reward_model: needed unless column = hr")
        if self.reward_model and not Path(self.reward_model).exists():
            raise ConfigError(f"reward_model: {self.reward_model!r} does not exist")


class RelabelService(JobService):
    """Relabels a dataset with a learned or handcrafted reward."""

    kind = "relabel"
    Config = RelabelConfig
    artifact_kind = "reward_column"

    def work(self) -> tuple[dict[str, str], dict[str, float]]:
        from adapters import dataset_store

        cfg: RelabelConfig = self.config  # type: ignore[assignment]
        out = dataset_store.linked_copy(cfg.dataset, cfg.out_dir)
        data = dataset_store.load(out)
        arrays = data.arrays
        t0 = time.perf_counter()
        if cfg.column == "hr":
            from splc_domain.preferences.labelling import hr_rewards

            rewards = hr_rewards(arrays, data.dt)
            info = {"source": "handcrafted (Mun et al.)"}
        else:
            from adapters.learning.relabel import relabel
            from adapters.learning.reward_training import load_reward_model

            from splc_domain.control.action_frame import actions_in_frame

            model, tcfg, report = load_reward_model(cfg.reward_model, cfg.device)
            actions = actions_in_frame(arrays, tcfg.action_frame)  # the frame the model was trained to read
            rewards = relabel(model, arrays["observations"], actions, arrays["episode"], arrays["step"],
                              window=cfg.window, length=cfg.length, device=cfg.device, normalise=cfg.normalise)
            info = {"source": str(cfg.reward_model), "window": cfg.window, "length": cfg.length, "normalise": cfg.normalise,
                    "action_frame": tcfg.action_frame,
                    "labels": str(report.get("labels", ""))}
        wall = time.perf_counter() - t0
        dataset_store.add_reward_column(out, cfg.column, rewards, info)
        n = len(rewards)
        from splc_domain.learning.metrics import collision_vs_goal_report, episode_return_report

        sense = collision_vs_goal_report(rewards, arrays, data.dt)  # the reward learner's check, for every column (HR too)
        if not sense:
            self.log.warning("no collision-vs-goal AUC: the dataset lacks goal or collision ends")
        return {"dataset": str(out), "column": str(dataset_store.reward_column_file(out, cfg.column))}, {
            "transitions": float(n), "relabel_s": wall, "relabel_transitions_per_s": n / max(wall, 1e-9),
            "reward_mean": float(rewards.mean()), "reward_std": float(rewards.std()), **sense,
            **episode_return_report(rewards, arrays)}
