"""The pipeline's sizes (``quick``, ``paper``) and the learning recipe every size shares."""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from services.jobs.learning import trainer_world
from services.relabel.service import RelabelConfig
from services.reward_learner.service import RewardLearnerConfig
from services.runtime import ConfigError, build_config
from services.runtime.config import check_settings
from services.trainer.service import ALGOS, TrainerConfig
from splc_domain.crowd.seeds import TEST_SIZE
from splc_domain.crowd.config import DEFAULT_PROFILE

if TYPE_CHECKING:
    from adapters.learning.offline_rl.config import OfflineRLConfig
    from adapters.learning.reward_training import RewardTrainConfig


REWARD_NORMALISATION = "zscore"
LEARNED_REWARD_SCALE = 0.1
"""The z-scored learned rewards enter the RL update at std 0.1: at std 1, IQL's advantage weights
exp(beta * A) concentrate on few transitions and the policy fell apart (quick data, 200 test episodes:
39.8% at scale 1 and 15k steps, 80% at scale 0.1 and 20k steps; docs/experiments.md, "What the policy needed")."""
ACTOR_LR = {"iql": 1e-3}
"""The policy's Adam learning rate per algorithm where the pipeline departs from CORL's (3e-4): at 3e-4 IQL's actor
learnt slowly and unevenly over seeds (quick data, trained for the tracker: 38.5% validation success after 12k steps,
85% at 1e-3; docs/experiments.md, "What the policy needed"). HR and the learned rewards get the same rate."""
CRITIC_LAYER_NORM = {"td3bc": True}
"""Algorithms whose Q networks get a LayerNorm after each hidden layer (ReBRAC's critics), where the pipeline departs
from CORL's plain MLPs: TD3+BC's DeepSets critics diverged without it (HR, seed 0, mean Q 45.6 at 20k steps and
39,424 at 100k, against returns of at most ~20) and settled at 12.3 with it (20k steps; 58% validation success against
0%); at 100k steps, 12.7 and 72.6% test success against 37.0% (docs/experiments.md, "TD3+BC's critic"). IQL's critic is never asked about actions outside the data and CQL's
penalty holds Q down at the policy's actions, so both keep CORL's."""


@dataclasses.dataclass(frozen=True)
class PipelineSizes:
    """The settings a size gives each job; a field that a size leaves out keeps the service's default."""

    transitions: int
    queries: int
    reward_steps: int
    rl_steps: int
    reward_ensemble: int = RewardLearnerConfig.ensemble
    reward_batch: int = RewardLearnerConfig.batch_size
    encoder: str = TrainerConfig.encoder
    eval_episodes: int = TEST_SIZE
    """Test episodes of the final evaluation (the paper's 500)."""
    eval_every: int = TrainerConfig.eval_every
    periodic_episodes: int = TrainerConfig.eval_episodes
    keep_best: bool = TrainerConfig.keep_best
    reward_validation: float = RewardLearnerConfig.validation_fraction
    """Share of the reward's training queries that picks its logged state (validation accuracy, then loss)."""
    reward_patience: int = RewardLearnerConfig.patience
    """Log steps (100 steps each) without a better validation score before the reward stops early (0: never)."""
    resume_every: int = TrainerConfig.resume_every
    """RL steps between the trainer's resume points (what a stopped run, or a cell whose node was lost, continues from)."""
    reward_window: str = "episode"
    """How a learned reward is written into the dataset (the relabel service's ``window``): "episode", each whole
    episode one window and each step its weighted contribution w_t r_t, the quantity the model was trained on (the
    reference's reward_from_preference); "sliding", r_t at the end of a 15-step window (the original Preference
    Transformer's, the service's default). On the paper's data the same reward model gave IQL (12k steps, 500 test
    episodes, 3 RL seeds) 91.5% with "episode" against 78.3% with "sliding" (docs/experiments.md, "What the reward
    writes")."""
    reward_action_frame: str = RewardLearnerConfig.action_frame
    """Frame of the actions the reward models read. Goal-frame actions rank the labels better but gave the quick
    size a worse policy (82.6% against 90.8%, one seed each; docs/experiments.md, "What limits the reward's held-out accuracy")."""

    algo_rl_steps: Mapping[str, int] = dataclasses.field(default_factory=dict)
    """RL steps of the algorithms that depart from ``rl_steps`` (``splc compare --algo-rl-steps cql=20000``, as
    deploy/table_iii.sh runs it). Table III lets CQL take fewer where the matrix cannot afford 100k: about 8 h per
    cell on 2 cores, at 72% of the CPU's matmul roofline (docs/experiments.md, "What the Table III matrix costs")."""

    def __post_init__(self) -> None:
        """A size that no run could finish is refused here, before any step runs (``splc compare --episodes 0``
        would otherwise collect and label for minutes, then fail in its evaluation), named by its own field."""
        bad = {a: n for a, n in self.algo_rl_steps.items() if a not in ALGOS or not isinstance(n, int) or n < 1}
        if bad:
            raise ValueError(f"algo_rl_steps: {bad} (each an algorithm of {', '.join(ALGOS)} and a positive step count)")
        for name in ("transitions", "queries", "eval_episodes"):  # counts the jobs take as they are (0 would mean none)
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: must be >= 1, got {getattr(self, name)}")
        # the rest are the reward learner's, the relabelling's and the trainer's settings: checked against their fields' bounds
        checks = [(RewardLearnerConfig, self._reward_values("", "", "", 0, "cpu"), _REWARD_SETTINGS),
                  (RelabelConfig, {setting: getattr(self, size) for setting, size in _RELABEL_SETTINGS.items()},
                   _RELABEL_SETTINGS)]
        checks += [(TrainerConfig, self._trainer_values("", "hr", algo, 0, DEFAULT_PROFILE, 0, "cpu"), _TRAINER_SETTINGS) for algo in ALGOS]
        for config, values, names in checks:
            try:
                check_settings(config, {setting: values[setting] for setting in names})
            except ConfigError as exc:
                field, sep, why = str(exc).partition(": ")
                raise ValueError(f"{names.get(field, field)}: {why}" if sep else str(exc)) from None

    def rl_steps_of(self, algo: str) -> int:
        """The RL steps a cell of ``algo`` trains for."""
        return int(self.algo_rl_steps.get(algo, self.rl_steps))

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def reward_config(self, labels: Path, method: str, dataset: Path, seed: int, device: str = "cpu") -> RewardLearnerConfig:
        """The reward learner's job on ``labels`` (indexing ``dataset``) at these sizes."""
        return build_config(RewardLearnerConfig, self._reward_values(str(labels), method, str(dataset), seed, device))

    def reward_train_config(self, method: str, seed: int = 0, device: str = "cpu") -> RewardTrainConfig:
        """The reward model's training config at these sizes (no labels needed: for the benches)."""
        return RewardLearnerConfig(**self._reward_values("", method, "", seed, device)).train_config()

    def _reward_values(self, labels: str, method: str, dataset: str, seed: int, device: str) -> dict[str, Any]:
        return {"labels": labels, "method": method, "dataset": dataset, "seed": seed, "device": device,
                **{setting: getattr(self, size) for setting, size in _REWARD_SETTINGS.items()}}

    def trainer_config(self, dataset: Path, reward: str, algo: str, seed: int, world: str, threads: int = 0,
                       device: str = "cpu", perception: str = TrainerConfig.perception) -> TrainerConfig:
        """The trainer's job on ``dataset``'s ``reward`` column at these sizes; the best periodic evaluation's
        policy is kept when there are periodic evaluations to choose from. A policy trained for the tracker is
        evaluated, and so chosen, on the tracker's tracks: what the robot will see."""
        values = self._trainer_values(str(dataset), reward, algo, seed, world, threads, device)
        return build_config(TrainerConfig, {**values, "perception": perception,
                                            "eval_perception": "truth" if perception == "truth" else "tracker"})

    def rl_config(self, reward: str, algo: str, seed: int = 0, world: str = DEFAULT_PROFILE, device: str = "cpu") -> OfflineRLConfig:
        """The algorithm's config of one Table III cell at these sizes (no dataset needed: for the benches)."""
        return TrainerConfig(**self._trainer_values("", reward, algo, seed, world, 0, device)).rl_config()

    def _trainer_values(self, dataset: str, reward: str, algo: str, seed: int, world: str, threads: int,
                        device: str) -> dict[str, Any]:
        return {"dataset": dataset, "reward": reward, "algo": algo, "seed": seed, **trainer_world(world),
                "steps": self.rl_steps_of(algo), "encoder": self.encoder, "eval_every": self.eval_every,
                "eval_episodes": self.periodic_episodes, "keep_best": self.keep_best and self.eval_every > 0,
                "reward_scale": 1.0 if reward in ("hr", "env") else LEARNED_REWARD_SCALE, "threads": threads,
                "actor_lr": ACTOR_LR.get(algo, TrainerConfig.actor_lr),
                "critic_layer_norm": CRITIC_LAYER_NORM.get(algo, TrainerConfig.critic_layer_norm),
                "device": device, "resume_every": self.resume_every}


_RELABEL_SETTINGS = {"window": "reward_window"}
_REWARD_SETTINGS = {"steps": "reward_steps", "ensemble": "reward_ensemble", "batch_size": "reward_batch",
                    "validation_fraction": "reward_validation", "patience": "reward_patience",
                    "action_frame": "reward_action_frame"}
"""The reward learner's settings a size gives: RewardLearnerConfig's field -> PipelineSizes' field."""
_TRAINER_SETTINGS = {"steps": "rl_steps", "encoder": "encoder", "eval_every": "eval_every",
                     "eval_episodes": "periodic_episodes", "resume_every": "resume_every"}
"""The trainer's settings a size gives as they are (TrainerConfig's field -> PipelineSizes' field), for naming a bad one."""


SIZES = {
    # Both sizes train one reward-model member, the reward learner's default (its ``ensemble`` says why).
    # Fits the 20-minute budget on a 2-core machine (see docs/experiments.md, "The quick pipeline", for the measured run).
    # The reward model follows the reference's recipe there (batch 64, a few hundred steps): the Table II
    # batch of 256 runs at about 1.05 steps/s on 2 cores.
    # The policy uses the DeepSets encoder there (IQL about 28 steps/s on 2 cores; the attention encoder
    # about 7), and learns its actions in the goal frame (the trainer's default; docs/experiments.md, "What the policy needed").
    # Its policy is the best of the periodic evaluations (every 4k steps, 200 episodes on the validation
    # seeds 22000-22199, never the test cases): closed-loop success swings between nearby checkpoints (why every
    # 4k and not 2k: docs/experiments.md, "What the policy needed").
    "quick": PipelineSizes(transitions=200_000, queries=800, reward_steps=300, rl_steps=24_000,
                           reward_batch=64, encoder="deepsets", eval_every=4000, periodic_episodes=200, keep_best=True),
    # The paper's sizes (Table II and Experiments): 500k transitions, 2,000 queries, 10,000 reward steps, 100,000 RL steps.
    # Same policy recipe as quick (DeepSets, best of the periodic evaluations): the attention encoder ran at
    # 7.4 IQL steps/s here (100k steps: ~3.8 h) and cloned the behaviour far worse (docs/experiments.md). About 2.6 h of
    # reward training (1.05 steps/s in the pipeline) plus ~60 min of IQL on 2 cores; --resume continues an
    # interrupted run, the reward from its last resume point (every 100 steps).
    # The reward model trains all 10k steps and keeps the last state, as Table II (no selection given). Keeping the
    # state that did best on a validation tenth of the training queries (the first paper runs: kept at step 300,
    # stopped by patience at 2,300) gave IQL a worse policy on the paper's labels: 86.4% against 96.0% for the last
    # state and 93.6% for the best label-free AUC (one seed each; docs/experiments.md, "Which reward state to keep").
    "paper": PipelineSizes(transitions=500_000, queries=2000, reward_steps=10_000, rl_steps=100_000,
                           encoder="deepsets", eval_every=5000, periodic_episodes=200, keep_best=True),
}

WORLD_TRANSITION_FACTOR = {"turtlebot4": 3}
"""How many times a size's transitions a world needs for the same number of episodes. The TurtleBot 4's
episodes are about three times longer in steps (the behaviour policy's, 512 episodes: 130 steps of 0.18 s against the
reference world's 40 of 0.25 s), and the labeller's reference scheme draws 5 episodes per query: at 200k
transitions the quick size's 800 queries found only 306 pairs."""


def sizes_for(size: str, world: str) -> PipelineSizes:
    """The sizes of ``size`` in ``world``: its transitions scaled by :data:`WORLD_TRANSITION_FACTOR`."""
    base = SIZES[size]
    return dataclasses.replace(base, transitions=base.transitions * WORLD_TRANSITION_FACTOR.get(world, 1))


PIPELINE_PERCEPTION = {"reference": "tracker-replay"}
"""What ``splc pipeline``'s policy learns on per world unless ``--perception`` says otherwise (else ``tracker``): the
leg tracker's view, so that the main job's policy is the one a robot can drive, tested on ground truth and on the
tracker (docs/robot.md). In the reference world the tracker's own tracks of the replayed episodes (a perceive step,
about 2 min on 2 cores) beat the augmentation on the tracker's validation episodes (docs/robot.md, "The tracker's own
view"); the TurtleBot 4 world keeps the augmentation (100% there), as its three times longer data would take the
replay about 7 min, over the quick pipeline's 20. ``truth`` trains on the recorded observations (90.8% on ground truth
but 75.8% on the tracker, quick size)."""


def pipeline_perception(world: str) -> str:
    """The perception ``splc pipeline`` trains for in ``world`` by default (:data:`PIPELINE_PERCEPTION`)."""
    return PIPELINE_PERCEPTION.get(world, "tracker")


METHOD_LABELS = {"splc": ("splc", "splc"), "hpr": ("hpr", "hpr"), "rpr": ("hpr", "rpr"),
                 "human": ("human", "hpr")}  # method -> (label set, reward method); human: people's labels, HPR's model


def relabel_config(dataset: Path, column: str, model: Path | None = None, window: str = RelabelConfig.window) -> RelabelConfig:
    """Relabelling of ``dataset`` with ``column``: a learned column is read out over ``window`` (a size's
    ``reward_window``) and z-scored (REWARD_NORMALISATION); hr is as it is."""
    learned = {"reward_model": str(model), "normalise": REWARD_NORMALISATION, "window": window} if model is not None else {}
    return build_config(RelabelConfig, {"dataset": str(dataset), "column": column, **learned})
