"""Reward-quality metrics (numpy only)."""
from __future__ import annotations

import numpy as np

from splc_domain.dataset import OUTCOME_COLLISION, OUTCOME_RUNNING, OUTCOME_SUCCESS

APPROACH_S = 1.0
"""The window before an episode's end whose rewards the collision-vs-goal AUC compares, in seconds."""


def _average_ranks(x: np.ndarray) -> np.ndarray:
    """1-based ranks with ties given their mean rank."""
    order = np.argsort(x, kind="mergesort")
    xs = x[order]
    first = np.r_[True, xs[1:] != xs[:-1]]
    group = np.cumsum(first) - 1
    starts = np.flatnonzero(first)
    ends = np.r_[starts[1:], len(xs)]
    mean_rank = (starts + 1 + ends) / 2.0          # mean of ranks starts+1 .. ends
    ranks = np.empty(len(x), dtype=np.float64)
    ranks[order] = mean_rank[group]
    return ranks


def reward_auc(rewards: np.ndarray, positive_mask: np.ndarray, negative_mask: np.ndarray) -> float:
    """ROC AUC of ``rewards`` separating positives (should score higher) from negatives:
    P(r_pos > r_neg) + 0.5 P(r_pos = r_neg), by the Mann-Whitney rank formula.

    Typical use: positives = transitions of successful episodes, negatives = the steps
    before a collision; 1.0 means every positive out-scores every negative, 0.5 is chance."""
    r = np.asarray(rewards, dtype=np.float64).ravel()
    pos = np.asarray(positive_mask, dtype=bool).ravel()
    neg = np.asarray(negative_mask, dtype=bool).ravel()
    if not (len(r) == len(pos) == len(neg)):
        raise ValueError("rewards and both masks must have the same length")
    if np.any(pos & neg):
        raise ValueError("a sample is both positive and negative")
    n_pos, n_neg = int(pos.sum()), int(neg.sum())
    if n_pos == 0 or n_neg == 0:
        raise ValueError("need at least one positive and one negative")
    if not np.all(np.isfinite(r[pos | neg])):
        raise ValueError("rewards must be finite")
    sel = pos | neg
    ranks = _average_ranks(r[sel])
    rank_sum = ranks[pos[sel]].sum()
    return float((rank_sum - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def approach_rows(arrays: dict[str, np.ndarray], dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(goal, collision): masks of the rows in the last ``APPROACH_S`` before each kind of episode end."""
    window = max(1, round(APPROACH_S / dt))
    episode, outcome = np.asarray(arrays["episode"]), np.asarray(arrays["outcome"])
    ends = np.flatnonzero(outcome != OUTCOME_RUNNING)
    rows = np.arange(len(episode))
    nxt = np.searchsorted(ends, rows)  # the first episode end at or after each row (rows are in episode order)
    has_end = nxt < len(ends)
    end_row = ends[np.minimum(nxt, len(ends) - 1)] if len(ends) else rows
    near = has_end & (episode[end_row] == episode) & (end_row - rows < window)
    end_outcome = np.where(near, outcome[end_row], OUTCOME_RUNNING)
    return end_outcome == OUTCOME_SUCCESS, end_outcome == OUTCOME_COLLISION


def auc_collision_vs_goal(rewards: np.ndarray, arrays: dict[str, np.ndarray], dt: float) -> dict[str, float]:
    """AUC of the reward at ranking the last second before reaching the goal above the last second before a collision;
    ``dt``: the dataset's seconds per step (the window is ``APPROACH_S / dt`` steps, 4 at the reference's 0.25 s)."""
    return _report(rewards, *approach_rows(arrays, dt))


def _report(rewards: np.ndarray, goal: np.ndarray, collision: np.ndarray) -> dict[str, float]:
    return {"auc_collision_vs_goal": reward_auc(rewards, goal, collision),
            "mean_reward_goal_approach": float(rewards[goal].mean()) if goal.any() else float("nan"),
            "mean_reward_before_collision": float(rewards[collision].mean()) if collision.any() else float("nan")}


def collision_vs_goal_report(rewards: np.ndarray, arrays: dict[str, np.ndarray], dt: float) -> dict[str, float]:
    """:func:`auc_collision_vs_goal`, or ``{}`` for a dataset without both kinds of episode end (a tiny one, or a
    world where the behaviour policy never collides, as the TurtleBot 4 world with its pedestrians' berth)."""
    goal, collision = approach_rows(arrays, dt)
    return _report(rewards, goal, collision) if goal.any() and collision.any() else {}


def episode_return_report(rewards: np.ndarray, arrays: dict[str, np.ndarray]) -> dict[str, float]:
    """AUC of each episode's return (the sum of its rewards) at ranking the episodes that reach the goal above those
    that end in a collision, or ``{}`` without both kinds. What offline RL maximises is a return, so a reward whose
    collision episodes out-earn its goal episodes teaches risk; the step-level AUC above cannot see that (the Table III
    reward written with the sliding read-out: 0.476, with the episode read-out 0.773, HR 0.989;
    docs/experiments.md, "What the reward writes")."""
    episode, outcome = np.asarray(arrays["episode"]), np.asarray(arrays["outcome"])
    ids, run = np.unique(episode, return_inverse=True)
    returns = np.bincount(run, weights=np.asarray(rewards, dtype=np.float64), minlength=len(ids))
    end = np.full(len(ids), OUTCOME_RUNNING, dtype=np.int64)
    ended = outcome != OUTCOME_RUNNING
    end[run[ended]] = outcome[ended]  # an episode the dataset cuts before its end stays running: in neither group
    goal, collision = end == OUTCOME_SUCCESS, end == OUTCOME_COLLISION
    return {"auc_episode_return": reward_auc(returns, goal, collision)} if goal.any() and collision.any() else {}
