"""A label-free score of a reward model during its training: the collision-vs-goal AUC on a fixed sample of the
dataset's episodes (``RewardTrainConfig.selection = "auc"``).

The validation split that picks the logged state otherwise is a tenth of the training queries (180 at the paper's
2,000), and its accuracy is noisy: the paper profile's first reward was kept at step 300 with validation 0.79 where
the held-out split scored 0.86, and gave a worse policy than a reward trained to the end (docs/experiments.md). The
AUC needs no label: it asks whether the reward ranks the last second before reaching the goal above the last second
before a collision, on thousands of transitions instead of 180 pairs.

Speed: the sample (``APPROACH_EPISODES`` of each ending, all their steps) is relabelled with the same sliding windows
as ``splc reward relabel``; about 24k transitions, about a second on 2 cores, every ``log_every`` steps.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from torch import nn

from adapters.learning.relabel import relabel
from splc_domain.control.action_frame import actions_in_frame
from splc_domain.learning.metrics import approach_rows, reward_auc

APPROACH_EPISODES = 300
"""Episodes of each ending (goal, collision) in the sample; all of them when a dataset has fewer."""

Scorer = Callable[[nn.Module], float]


def approach_auc_scorer(arrays: Mapping[str, np.ndarray], dt: float, action_frame: str, length: int,
                        device: str = "cpu", episodes: int = APPROACH_EPISODES, seed: int = 0) -> Scorer | None:
    """``score(model)``: the collision-vs-goal AUC of ``model``'s sliding-window rewards on a seeded sample of
    ``arrays``' episodes that end at the goal or in a collision (``episodes`` of each). None when the dataset lacks
    either ending (no AUC can be taken). The score draws nothing from torch's random streams, so training
    with it scores the same trajectory as training without."""
    episode, outcome = np.asarray(arrays["episode"]), np.asarray(arrays["outcome"])
    ends = np.flatnonzero(outcome != 0)
    rng = np.random.default_rng([seed, 0xA0C])
    chosen = []
    for kind in (1, 2):
        ids = np.unique(episode[ends[outcome[ends] == kind]])
        if len(ids) == 0:
            return None
        chosen.append(rng.choice(ids, size=min(episodes, len(ids)), replace=False))
    rows = np.flatnonzero(np.isin(episode, np.concatenate(chosen)))
    sample = {k: np.asarray(arrays[k])[rows] for k in ("episode", "outcome", "step")}
    goal, collision = approach_rows(sample, dt)
    if not (goal.any() and collision.any()):
        return None
    obs = np.asarray(arrays["observations"])[rows]
    act = actions_in_frame(arrays, action_frame, rows)

    def score(model: nn.Module) -> float:
        rewards = relabel(model, obs, act, sample["episode"], sample["step"], window="sliding", length=length,
                          device=device)
        return reward_auc(rewards, goal, collision)

    return score


__all__ = ["APPROACH_EPISODES", "Scorer", "approach_auc_scorer"]
