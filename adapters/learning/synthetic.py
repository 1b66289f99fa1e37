"""Synthetic preference queries and datasets of the SPLC shapes, for benchmarks and tests."""
from __future__ import annotations

import numpy as np

from splc_domain.learning.queries import PreferenceQueries

OBS_DIM, ACT_DIM, LENGTH = 78, 2, 15


def synthetic_queries(m: int, length: int = LENGTH, seed: int = 0) -> PreferenceQueries:
    """Random segments; the label prefers the larger mean of feature 0 (learnable, not that it matters here)."""
    rng = np.random.default_rng(seed)
    obs0 = rng.standard_normal((m, length, OBS_DIM), dtype=np.float32)
    obs1 = rng.standard_normal((m, length, OBS_DIM), dtype=np.float32)
    act0 = rng.uniform(-1, 1, (m, length, ACT_DIM)).astype(np.float32)
    act1 = rng.uniform(-1, 1, (m, length, ACT_DIM)).astype(np.float32)
    p1 = (obs1[:, :, 0].mean(1) > obs0[:, :, 0].mean(1)).astype(np.float32) * 0.8 + 0.1
    return PreferenceQueries(obs0, obs1, act0, act1, np.broadcast_to(np.arange(length), (m, length)),
                             np.stack([1 - p1, p1], axis=1))


def synthetic_dataset(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """n transitions in episodes of 40..97 steps (the SPLC dataset's range), the last one cut."""
    rng = np.random.default_rng(seed)
    lengths = rng.integers(40, 98, size=n // 40 + 1)
    episode = np.repeat(np.arange(len(lengths)), lengths)[:n]
    starts = np.r_[0, np.cumsum(lengths)[:-1]]
    step = np.arange(n) - np.repeat(starts, lengths)[:n]
    return {"observations": rng.standard_normal((n, OBS_DIM), dtype=np.float32),
            "actions": rng.uniform(-1, 1, (n, ACT_DIM)).astype(np.float32), "episode": episode, "step": step}
