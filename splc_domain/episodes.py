"""Which episode runs next in which world slot, and the per-episode metrics.

Episodes are numbered 0, 1, 2, ... and episode k of a seed plan always gets the
same seed, so the set of episodes (and, cut in episode order, the dataset) does
not depend on how many worlds run in parallel.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from splc_domain.crowd.seeds import TEST_SEED_OFFSET, TEST_SIZE, TRAIN_SEED_OFFSET, VAL_SEED_OFFSET, VAL_SIZE

SEED_PLANS = {"train": (TRAIN_SEED_OFFSET, None), "test": (TEST_SEED_OFFSET, TEST_SIZE), "val": (VAL_SEED_OFFSET, VAL_SIZE)}


@dataclass
class EpisodeScheduler:
    """Hands out (episode id, seed) pairs until an episode or transition budget is met.

    With a transition budget it stops starting episodes once the steps already
    taken plus those of running episodes reach it; running episodes finish, so
    the first ``transitions`` steps in episode order are all present.
    """

    plan: str = "train"
    seed_start: int | None = None
    episodes: int = 0
    transitions: int = 0
    next_id: int = 0
    steps_taken: int = 0
    running: set[int] = field(default_factory=set)

    def __post_init__(self) -> None:
        if self.plan not in SEED_PLANS and self.plan != "custom":
            raise ValueError(f"seed plan {self.plan!r} is not one of {sorted(SEED_PLANS)} or custom")
        if self.plan == "custom" and self.seed_start is None:
            raise ValueError("a custom seed plan needs seed_start")
        size = SEED_PLANS.get(self.plan, (0, None))[1]
        if size is not None and (self.episodes == 0 or self.episodes > size):
            self.episodes = size  # the test and validation sets are finite

    def seed_of(self, episode: int) -> int:
        base = self.seed_start if self.seed_start is not None else SEED_PLANS[self.plan][0]
        return int(base) + episode

    def exhausted(self) -> bool:
        if self.episodes and self.next_id >= self.episodes:
            return True
        return bool(self.transitions) and self.steps_taken >= self.transitions

    def start(self) -> tuple[int, int] | None:
        if self.exhausted():
            return None
        ep = self.next_id
        self.next_id += 1
        self.running.add(ep)
        return ep, self.seed_of(ep)

    def count_step(self, n: int = 1) -> None:
        self.steps_taken += n

    def finish(self, episode: int) -> None:
        self.running.discard(episode)


@dataclass
class EpisodeMetrics:
    """Running sums per world slot for the end-of-episode event."""

    slots: int
    gamma: float = 0.99
    ret: np.ndarray = field(init=False)
    disc_ret: np.ndarray = field(init=False)
    path: np.ndarray = field(init=False)
    min_sep: np.ndarray = field(init=False)
    danger: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.ret = np.zeros(self.slots)
        self.disc_ret = np.zeros(self.slots)
        self.path = np.zeros(self.slots)
        self.min_sep = np.full(self.slots, np.inf)
        self.danger = np.zeros(self.slots, dtype=np.int64)

    def reset(self, slot: int) -> None:
        self.ret[slot] = self.disc_ret[slot] = self.path[slot] = 0.0
        self.min_sep[slot] = np.inf
        self.danger[slot] = 0

    def add(self, slots: np.ndarray, steps: np.ndarray, reward: np.ndarray, moved: np.ndarray,
            dmin: np.ndarray, danger: np.ndarray) -> None:
        self.ret[slots] += reward
        self.disc_ret[slots] += reward * self.gamma ** steps
        self.path[slots] += moved
        self.min_sep[slots] = np.minimum(self.min_sep[slots], dmin)
        self.danger[slots] += danger.astype(np.int64)

    def summary(self, slot: int) -> dict[str, float]:
        sep = float(self.min_sep[slot])
        return {"return": float(self.ret[slot]), "discounted_return": float(self.disc_ret[slot]),
                "path_length_m": float(self.path[slot]), "min_separation_m": sep if np.isfinite(sep) else 1e9,
                "danger_steps": float(self.danger[slot])}
