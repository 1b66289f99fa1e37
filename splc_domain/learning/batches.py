"""Epoch-wise shuffled minibatches of training indices (numpy only)."""
from __future__ import annotations

import numpy as np


class MinibatchStream:
    """Epoch-wise shuffled minibatches of ``index``, drawn with ``rng``.

    Each epoch is a fresh permutation cut into floor(n / batch) batches (the remainder is
    dropped, so every step sees a full batch; it is drawn in a later epoch's permutation).
    ``pending`` and ``restore`` let a resume point continue the very same stream."""

    def __init__(self, index: np.ndarray, batch: int, rng: np.random.Generator) -> None:
        self.index, self.batch, self.rng = index, min(batch, len(index)), rng
        self._queue: list[np.ndarray] = []

    def next(self) -> np.ndarray:
        if not self._queue:
            perm = self.rng.permutation(self.index)
            n = len(perm) // self.batch
            self._queue = [perm[i * self.batch:(i + 1) * self.batch] for i in range(n)][::-1]
        return self._queue.pop()

    def pending(self) -> list[np.ndarray]:
        """The batches left in this epoch, the next one last (as ``restore`` takes them)."""
        return list(self._queue)

    def restore(self, rng: np.random.Generator, pending: list[np.ndarray]) -> None:
        """Continue from a saved ``rng`` state and ``pending`` batches."""
        self.rng, self._queue = rng, list(pending)
