"""Normalisations of a learned reward column (numpy only).

    "none"        the raw predictions (the reference)
    "minmax"      (r - min) / (max - min) over the dataset, to [0, 1]
    "zscore"      (r - mean) / std over the dataset
    "traj_range"  r * scale / (R_max - R_min), R = per-episode sums of r (Preference
                  Transformer / CORL, which use scale 1000; their env-specific shifts, +0.5
                  or -1, are not applied)
"""
from __future__ import annotations

from typing import Literal

import numpy as np

Normalise = Literal["none", "minmax", "zscore", "traj_range"]
NORMALISATIONS = ("none", "minmax", "zscore", "traj_range")


def normalise_rewards(rewards: np.ndarray, run_start: np.ndarray, mode: Normalise = "none",
                      scale: float = 1.0) -> np.ndarray:
    """Apply one of NORMALISATIONS (see the module docstring); degenerate spreads leave the scale alone."""
    r = np.asarray(rewards, dtype=np.float64)
    if mode == "none" or len(r) == 0:
        return r.astype(np.float32)
    if mode == "minmax":
        lo, hi = r.min(), r.max()
        return ((r - lo) / (hi - lo) if hi > lo else np.zeros_like(r)).astype(np.float32)
    if mode == "zscore":
        sd = r.std()
        return ((r - r.mean()) / (sd if sd > 0 else 1.0)).astype(np.float32)
    if mode == "traj_range":
        _, run_id = np.unique(run_start, return_inverse=True)
        returns = np.bincount(run_id, weights=r)
        spread = returns.max() - returns.min()
        return (r * scale / (spread if spread > 0 else 1.0)).astype(np.float32)
    raise ValueError(f"normalise must be one of {NORMALISATIONS}, got {mode!r}")
