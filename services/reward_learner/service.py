"""Trains a reward model on a preference dataset, reports held-out accuracy and the collision-vs-goal AUC.

Methods: ``splc`` (Preference Transformer on SPLC labels), ``hpr`` (MLP ensemble on
the simulated annotator's labels, as NaviSTAR), ``rpr`` (MLP with mixup of
corrupted preferences, MCP, on the same HPR labels). The model is written to
``out_dir/reward_model.pt`` with ``report.json`` and announced as an artifact.
"""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from splc_domain.learning.metrics import collision_vs_goal_report
from adapters import preference_store
from adapters.learning.resume_file import RESUME_FILE
from services.runtime.job_service import JobConfig, JobService
from services.runtime import ConfigError, opt

if TYPE_CHECKING:  # the library imports torch: only the job loads it
    from adapters.learning.reward_training import RewardTrainConfig


REPORT_FILE = "report.json"
"""The reward job's report beside its model: the config, the training history, held-out accuracy, the label-free score."""


@dataclasses.dataclass(frozen=True)
class RewardLearnerConfig(JobConfig):
    labels: str = ""
    """Preference dataset directory (splc label --out)."""
    dataset: str = ""
    """The offline dataset the labels index into: used for the collision-vs-goal AUC (optional)."""
    method: str = opt("splc", choices=("splc", "hpr", "rpr"))
    """splc: Preference Transformer; hpr: MLP ensemble; rpr: MLP with mixup of corrupted preferences (MCP)."""
    model: str = opt("", choices=("", "pt", "mlp"))
    """Override the model family of the method (pt or mlp)."""
    steps: int = opt(10_000, ge=1)
    """Gradient steps (Table II: 10,000)."""
    batch_size: int = opt(256, ge=1)
    """Queries per minibatch (Table II: 256)."""
    lr: float | None = None
    """Learning rate (default per method: splc AdamW 1e-4 as Table II; hpr/rpr Adam 3e-4 as their papers)."""
    weight_decay: float | None = None
    """Weight decay (default per method: splc 1e-4; hpr/rpr 0)."""
    ensemble: int = opt(1, ge=1, le=10)
    """Ensemble members (the reference: 3; 1 keeps 10,000 steps within budget on 2 cores)."""
    mixup_alpha: float = opt(8.0, gt=0)
    """rpr: lambda ~ Beta(alpha, alpha) (MCP's default 8; its MetaWorld scripts use 0.5)."""
    heldout_fraction: float = opt(0.1, ge=0, lt=1)
    """Share of queries held out for accuracy and loss."""
    validation_fraction: float = opt(0.0, ge=0, lt=1)
    """Share of the training queries set aside to score each logged state (what selection "validation" keeps by);
    never the held-out ones."""
    selection: str = opt("last", choices=("last", "validation", "auc"))
    """Which logged state (every 100 steps) is kept: "last", the last state; "validation", the best accuracy on the
    validation split (the last state without one); "auc", the best collision-vs-goal AUC on a sample of ``dataset``'s
    episodes (label-free, needs ``dataset``). On the paper's labels the last state gave IQL 96.0% where the validation
    rule's gave 86.4% and the AUC's 93.6% (one seed each; docs/experiments.md, "Which reward state to keep")."""
    patience: int = opt(0, ge=0)
    """With a selection score (a validation split, or selection "auc"): stop after this many log steps (100 steps
    each) without a better score; ``steps`` stays the cap. 0: train all steps."""
    early_stop_accuracy: float = opt(0.0, ge=0, le=1)
    """Stop at the first log step (every 100 steps) whose mean training accuracy over those steps exceeds this
    (the reference code's rule, at 0.968); ``steps`` stays the cap. 0: never."""
    permute_peds: bool = False
    """Augment minibatches by shuffling each segment's pedestrian rows (the joint state is a set)."""
    action_frame: str = opt("world", choices=("world", "goal"))
    """Frame of the actions the model reads: "world" (as stored) or "goal" (the observation's frame; needs
    ``dataset``, whose robot and goal positions give each step's bearing). Goal-frame actions ranked the
    500k labels better (held-out 0.89 against 0.815) but gave the quick pipeline a worse policy (82.6%
    against 90.8%, one seed each; docs/experiments.md), so world stays the default."""
    seed: int = opt(0, ge=0)
    """Seed of the split, the initialisation and the minibatches."""
    device: str = "cpu"
    """Torch device (cpu, cuda)."""
    threads: int = opt(0, ge=0)
    """CPU threads for torch (0: torch's default). Two 2-thread trainings on 2 cores slow each other far more than 2x."""
    resume_every: int = opt(100, ge=0)
    """Steps between resume points in ``out_dir/resume.pt`` (0: none; written at log steps, every 100). A job
    started again with the same config, labels and out_dir continues from the last one, so a stop (SIGTERM
    ends the training before its next step) loses at most this many steps. The last step's point stays once the
    model is written: a job started again after its end (a driver that died before it logged the step) writes
    the same model without training."""

    def validate(self) -> None:
        if not self.labels:
            raise ConfigError("labels: give the preference dataset directory")
        if not preference_store.is_preferences(self.labels):
            raise ConfigError(f"labels: {self.labels!r} holds no {preference_store.ARRAYS_FILE}")
        if self.selection == "auc" and not self.dataset:
            raise ConfigError("dataset: selection 'auc' scores the reward on the dataset the labels index")
        if self.patience and not (self.selection == "auc" or (self.selection == "validation" and self.validation_fraction)):
            raise ConfigError("patience: needs a selection score (validation_fraction > 0, or selection 'auc')")
        if self.action_frame == "goal" and not self.dataset:
            raise ConfigError("dataset: action_frame 'goal' needs the dataset the labels index (its robot and goal positions)")

    def train_config(self) -> RewardTrainConfig:
        """The library's training config of this job: the method's recipe (``RewardTrainConfig.paper``,
        ``hpr``, ``rpr``) with every setting declared above taken from here, so that a job never runs a
        library default that differs from this config's (the recipes' ensemble is 3; a job's is
        ``ensemble``). The library says "none" with None where this config says 0 (patience, early_stop_accuracy, threads):
        this is the one place that converts."""
        from adapters.learning.reward_training import RewardTrainConfig

        recipe = {"splc": RewardTrainConfig.paper, "hpr": RewardTrainConfig.hpr, "rpr": RewardTrainConfig.rpr}[self.method]
        per_method = {"model": self.model or None, "lr": self.lr, "weight_decay": self.weight_decay}  # None: the recipe's
        return recipe(ensemble=self.ensemble, steps=self.steps, batch_size=self.batch_size, mixup_alpha=self.mixup_alpha,
                      heldout_fraction=self.heldout_fraction, validation_fraction=self.validation_fraction,
                      selection=self.selection, patience=self.patience or None,
                      early_stop_accuracy=self.early_stop_accuracy or None, permute_peds=self.permute_peds, action_frame=self.action_frame,
                      seed=self.seed, device=self.device, num_threads=self.threads or None,
                      **{k: v for k, v in per_method.items() if v is not None})


class RewardLearnerService(JobService):
    """Learns a reward from preferences (Preference Transformer or MLP ensemble)."""

    kind = "reward_learner"
    Config = RewardLearnerConfig
    artifact_kind = "reward_model"

    def work(self) -> tuple[dict[str, str], dict[str, float]]:
        from adapters import dataset_store, preference_store
        from splc_domain.control.action_frame import actions_in_frame
        from adapters.learning.relabel import relabel
        from adapters.learning.reward_selection import approach_auc_scorer
        from adapters.learning.reward_training import save_reward_model, train_reward

        cfg: RewardLearnerConfig = self.config  # type: ignore[assignment]
        arrays, meta = preference_store.load(cfg.labels)
        tcfg = cfg.train_config()
        family = tcfg.model
        length = arrays["obs0"].shape[1]
        queries = {k: arrays[k] for k in ("obs0", "obs1", "act0", "act1", "y")}
        queries["timesteps"] = np.tile(np.arange(length), (len(arrays["y"]), 1))
        data = dataset_store.load(cfg.dataset) if cfg.dataset else None
        if tcfg.action_frame != "world":
            assert data is not None  # validate() asks for the dataset
            for i in (0, 1):
                queries[f"act{i}"] = segment_actions(data.arrays, arrays[f"start{i}"], arrays[f"act{i}"], tcfg.action_frame)
        bar = _bar(cfg.steps, f"reward {cfg.method}")

        clock = {"t": time.perf_counter(), "step": 0}

        def progress(step: int, loss: float, acc: float) -> None:
            now = time.perf_counter()
            rate = (step - clock["step"]) / max(now - clock["t"], 1e-9)
            clock.update(t=now, step=step)
            if bar is not None:
                bar.n = step
                bar.set_postfix(loss=f"{loss:.3f}", acc=f"{acc:.3f}", refresh=False)
                bar.refresh()
            # the trainer's shape (step n/N, rate): splc status and a cluster's progress lines read both alike
            self.message = f"step {step}/{cfg.steps}: loss {loss:.4f} acc {acc:.3f} ({rate:.1f} steps/s)"

        def on_resume(step: int, note: str) -> None:  # said when training starts, not when it ends
            if note:
                self.log.warning("starting afresh: %s", note)
            elif step:
                self.log.info("resumed at step %d of %d", step, tcfg.steps)
                clock.update(t=time.perf_counter(), step=step)  # the rate counts this run's steps only
                if bar is not None:
                    bar.reset()  # restart the clock; from ``initial`` the rate counts this run's steps only
                    bar.initial = bar.n = bar.last_print_n = step

        resume = Path(cfg.out_dir) / RESUME_FILE if cfg.resume_every else None
        # the label-free score is logged whenever the dataset is given: any run's report shows both curves
        scorer = approach_auc_scorer(data.arrays, data.dt, tcfg.action_frame, length, cfg.device) if data is not None else None
        if scorer is None and cfg.selection == "auc":
            raise ConfigError("selection: 'auc' needs a dataset with both goal and collision episode ends")
        model, report = train_reward(tcfg, queries, progress, resume=resume, resume_every=max(1, cfg.resume_every),
                                     should_stop=self.stopping.is_set, on_resume=on_resume, label_free=scorer)
        if bar is not None:
            bar.close()
        report = {**report, "method": cfg.method, "labels": meta.get("label_set", ""), "dataset_id": meta.get("dataset", "")}
        if data is not None:
            rewards = relabel(model, data.arrays["observations"], actions_in_frame(data.arrays, tcfg.action_frame),
                              data.arrays["episode"], data.arrays["step"], window="sliding", length=length, device=cfg.device)
            sense = collision_vs_goal_report(rewards, data.arrays, data.dt)
            if not sense:
                self.log.warning("no collision-vs-goal AUC: the dataset lacks goal or collision ends")
            report.update(sense)
        out = Path(cfg.out_dir)
        model_path = save_reward_model(out / "reward_model.pt", model, tcfg, report)
        (out / REPORT_FILE).write_text(json.dumps(_plain(report), indent=2, sort_keys=True))
        metrics = {k: float(v) for k, v in report.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
        return {"model": str(model_path), "report": str(out / REPORT_FILE)}, metrics


def segment_actions(data: dict[str, np.ndarray], starts: np.ndarray, stored: np.ndarray, frame: str) -> np.ndarray:
    """(M, L, 2) actions of the segments starting at dataset rows ``starts``, in ``frame``. The labels'
    own copy ``stored`` must be those rows' actions: labels of another dataset fail here, not silently."""
    from splc_domain.control.action_frame import actions_in_frame

    index = np.asarray(starts, dtype=np.int64)[:, None] + np.arange(stored.shape[1])
    if index.max(initial=-1) >= len(data["actions"]) or not np.allclose(np.asarray(data["actions"])[index], stored, atol=1e-6):
        raise ConfigError("dataset: the labels' segments are not this dataset's transitions (give the dataset they were labelled on)")
    return actions_in_frame(data, frame, index)


def _plain(obj: object) -> object:
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj


def _bar(total: int, desc: str) -> object | None:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", mininterval=2.0)
