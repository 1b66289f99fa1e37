"""Episode seed conventions of the reference code (CrowdNav case counters).

CrowdNav seeds ``np.random`` with ``offset[phase] + case_counter`` at every
reset: validation 0-99, test 1000-1499, training 2000 + k. IQL's periodic
evaluation uses a fresh training-phase env whose counter starts at 20000,
hence seeds 22000 + k.
"""

from __future__ import annotations

VAL_SEED_OFFSET = 0
VAL_SIZE = 100
TEST_SEED_OFFSET = 1000
TEST_SIZE = 500
TRAIN_SEED_OFFSET = 2000
TRAIN_EVAL_SEED_OFFSET = 22000

MAX_SEED = 2**32 - 1
"""Largest seed accepted (the legacy MT19937 seeding takes 32-bit seeds)."""


VAL_SEEDS = range(VAL_SEED_OFFSET, VAL_SEED_OFFSET + VAL_SIZE)
"""Validation episodes: seeds 0-99."""

TEST_SEEDS = range(TEST_SEED_OFFSET, TEST_SEED_OFFSET + TEST_SIZE)
"""Test episodes behind every reported number: seeds 1000-1499."""


def split_seeds(split: str) -> range:
    """Seeds of the fixed-size splits: "val" (0-99) or "test" (1000-1499)."""
    if split == "val":
        return VAL_SEEDS
    if split == "test":
        return TEST_SEEDS
    raise ValueError(f"split must be 'val' or 'test' (training uses train_seed(k)), got {split!r}")


def train_seed(k: int) -> int:
    """Seed of the k-th training (dataset) episode, k >= 0."""
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    return TRAIN_SEED_OFFSET + k


def train_eval_seed(k: int) -> int:
    """Seed of the k-th episode of IQL's periodic evaluation, k >= 0."""
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    return TRAIN_EVAL_SEED_OFFSET + k


def check_seed(seed: int) -> int:
    """Return ``seed`` as an int, or raise ValueError if it is not a valid seed."""
    if isinstance(seed, bool) or not hasattr(seed, "__index__"):
        raise ValueError(f"seed must be an int, got {seed!r}")
    s = int(seed)
    if not 0 <= s <= MAX_SEED:
        raise ValueError(f"seed must be in [0, {MAX_SEED}], got {s}")
    return s
