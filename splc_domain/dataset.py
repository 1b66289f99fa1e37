"""The offline dataset in memory: per-transition arrays, episode order, Table I statistics.

Field names follow the D4RL/reference layout (observations, next_observations,
actions, rewards, terminals, timeouts) plus what labelling and evaluation need.
``terminals`` is 1 for collision, success and timeout alike, as in the
reference dataset; ``timeouts`` marks the timeout step only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OUTCOME_RUNNING, OUTCOME_SUCCESS, OUTCOME_COLLISION, OUTCOME_TIMEOUT = 0, 1, 2, 3

# name -> (dtype, trailing shape: None for the observation width, unit)
FIELDS: dict[str, tuple[str, tuple[int | None, ...], str]] = {
    "observations": ("float32", (None,), "robot-centric joint state, 13 features per pedestrian"),
    "next_observations": ("float32", (None,), "observation after the step"),
    "actions": ("float32", (2,), "(vx, vy) m/s or (v m/s, omega rad/s)"),
    "rewards": ("float32", (), "environment reward"),
    "terminals": ("bool", (), "episode ended: success, collision or timeout"),
    "timeouts": ("bool", (), "episode ended by the time limit"),
    "outcome": ("int8", (), "0 running, 1 success, 2 collision, 3 timeout"),
    "episode": ("int64", (), "episode id"),
    "step": ("int32", (), "step index within the episode"),
    "danger": ("bool", (), "clearance below the discomfort distance during the step"),
    "dmin": ("float32", (), "m, smallest clearance along the step"),
    "goal_dist": ("float32", (), "m, robot to goal after the step"),
    "robot_pos": ("float32", (2,), "m, before the step"),
    "next_robot_pos": ("float32", (2,), "m, after the step"),
    "robot_goal": ("float32", (2,), "m"),
}


@dataclass(frozen=True)
class TableOne:
    transitions: int
    episodes: int
    finished: int
    success: float
    collision: float
    timeout: float
    nav_time_s: float

    def as_dict(self) -> dict[str, float | int]:
        return dict(self.__dict__)


def order_and_cut(arrays: dict[str, np.ndarray], capacity: int | None) -> dict[str, np.ndarray]:
    """Sort rows by (episode, step) and keep the first ``capacity`` (None: all).

    Episode order makes the dataset independent of how many worlds ran in
    parallel; cutting at capacity may end the last episode mid-way, as the
    reference dataset does.
    """
    order = np.lexsort((arrays["step"], arrays["episode"]))
    if capacity is not None:
        if capacity > order.size:
            raise ValueError(f"asked for {capacity} transitions, only {order.size} recorded")
        order = order[:capacity]
    out = {k: np.ascontiguousarray(v[order]) for k, v in arrays.items()}
    check_contiguous_episodes(out["episode"], out["step"])
    return out


def check_contiguous_episodes(episode: np.ndarray, step: np.ndarray) -> None:
    """Every episode's steps are 0, 1, 2, ... with no hole or duplicate."""
    if episode.size == 0:
        return
    starts = np.r_[True, episode[1:] != episode[:-1]]
    expected = np.arange(episode.size) - np.maximum.accumulate(np.where(starts, np.arange(episode.size), 0))
    if not np.array_equal(step, expected):
        bad = int(np.flatnonzero(step != expected)[0])
        raise ValueError(f"episode {int(episode[bad])} has a missing or repeated step near row {bad}")


def table_one(outcome: np.ndarray, episode: np.ndarray, step: np.ndarray, dt: float) -> TableOne:
    """The paper's Table I: rates over finished episodes, mean navigation time of successes."""
    ends = outcome != OUTCOME_RUNNING
    finished = int(ends.sum())
    kinds = outcome[ends]
    times = (step[ends][kinds == OUTCOME_SUCCESS].astype(np.float64) + 1) * dt
    rate = (lambda k: float((kinds == k).mean())) if finished else (lambda k: 0.0)
    return TableOne(
        transitions=int(outcome.size), episodes=int(np.unique(episode).size), finished=finished,
        success=rate(OUTCOME_SUCCESS), collision=rate(OUTCOME_COLLISION), timeout=rate(OUTCOME_TIMEOUT),
        nav_time_s=float(times.mean()) if times.size else 0.0)
