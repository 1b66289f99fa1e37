"""The preference data a reward model learns from (numpy only, no torch).

Query i compares two segments of the same length L:

    obs0, obs1   (M, L, obs_dim) float32     joint states of segment 0 / 1
    act0, act1   (M, L, act_dim) float32     actions
    timesteps    (M, L) int                  position inside the segment, 0..L-1 (relative)
    y            (M, 2) float                soft label, y0 + y1 = 1, y0 = P(segment 0 preferred)
    mask         (M, L) bool, optional       True at real steps (for variable windows)
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

FIELDS = ("obs0", "obs1", "act0", "act1", "timesteps", "y")
NEUTRAL_TOL = 1e-6  # labels are often stored as float32: 0.5 survives exactly, but be lenient


@dataclass(frozen=True)
class PreferenceQueries:
    obs0: np.ndarray
    obs1: np.ndarray
    act0: np.ndarray
    act1: np.ndarray
    timesteps: np.ndarray
    y: np.ndarray
    mask: np.ndarray | None = None

    def __post_init__(self) -> None:
        f32 = {k: np.ascontiguousarray(getattr(self, k), dtype=np.float32) for k in ("obs0", "obs1", "act0", "act1", "y")}
        for k, v in f32.items():
            object.__setattr__(self, k, v)
        object.__setattr__(self, "timesteps", np.ascontiguousarray(self.timesteps, dtype=np.int64))
        if self.mask is not None:
            object.__setattr__(self, "mask", np.ascontiguousarray(self.mask, dtype=bool))
        o0, a0 = self.obs0, self.act0
        if o0.ndim != 3 or a0.ndim != 3:
            raise ValueError(f"obs0/act0 must be (M, L, D), got {o0.shape} and {a0.shape}")
        m, length = o0.shape[:2]
        if self.obs1.shape != o0.shape:
            raise ValueError(f"obs1 {self.obs1.shape} differs from obs0 {o0.shape}")
        if a0.shape[:2] != (m, length) or self.act1.shape != a0.shape:
            raise ValueError(f"act0/act1 must be ({m}, {length}, act_dim), got {a0.shape} and {self.act1.shape}")
        if self.timesteps.shape != (m, length):
            raise ValueError(f"timesteps must be ({m}, {length}), got {self.timesteps.shape}")
        if self.y.shape != (m, 2):
            raise ValueError(f"y must be ({m}, 2), got {self.y.shape}")
        if m and (not np.all(np.isfinite(self.y)) or self.y.min() < 0 or self.y.max() > 1
                  or not np.allclose(self.y.sum(axis=1), 1.0, atol=1e-4)):
            raise ValueError("y must be probabilities in [0, 1] with y0 + y1 = 1")
        if m and self.timesteps.min() < 0:
            raise ValueError("timesteps must be >= 0")
        if self.mask is not None and self.mask.shape != (m, length):
            raise ValueError(f"mask must be ({m}, {length}), got {self.mask.shape}")

    @classmethod
    def from_mapping(cls, data: Mapping[str, np.ndarray]) -> "PreferenceQueries":
        missing = [k for k in FIELDS if k not in data]
        if missing:
            raise KeyError(f"preference queries lack {missing}")
        return cls(**{k: data[k] for k in FIELDS}, mask=data.get("mask"))

    def __len__(self) -> int:
        return int(self.obs0.shape[0])

    @property
    def length(self) -> int:
        return int(self.obs0.shape[1])

    @property
    def obs_dim(self) -> int:
        return int(self.obs0.shape[2])

    @property
    def act_dim(self) -> int:
        return int(self.act0.shape[2])

    def non_neutral(self) -> np.ndarray:
        """(M,) bool: pairs with y0 != y1, the ones accuracy is measured on."""
        return np.abs(self.y[:, 0] - self.y[:, 1]) > NEUTRAL_TOL

    def exactly_half(self) -> np.ndarray:
        """(M,) bool: y0 == 0.5 (the reference gives these weight 0)."""
        return np.abs(self.y[:, 0] - 0.5) <= NEUTRAL_TOL

    def take(self, index: np.ndarray) -> "PreferenceQueries":
        return PreferenceQueries(self.obs0[index], self.obs1[index], self.act0[index], self.act1[index],
                                 self.timesteps[index], self.y[index],
                                 None if self.mask is None else self.mask[index])


def as_queries(data: PreferenceQueries | Mapping[str, np.ndarray]) -> PreferenceQueries:
    return data if isinstance(data, PreferenceQueries) else PreferenceQueries.from_mapping(data)


def split_indices(m: int, heldout_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded (train, heldout) index split; held-out size round(fraction * m), at least 1
    when the fraction is positive and m >= 2, and never all of the queries."""
    if not 0.0 <= heldout_fraction < 1.0:
        raise ValueError(f"heldout_fraction must be in [0, 1), got {heldout_fraction}")
    n_held = int(round(heldout_fraction * m))
    if heldout_fraction > 0 and m >= 2:
        n_held = min(max(n_held, 1), m - 1)
    perm = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED])).permutation(m)
    return np.sort(perm[n_held:]), np.sort(perm[:n_held])
