"""What a speed target asks of the machine: FLOPs of one training step, counted by torch's
``FlopCounterMode`` (not estimated by hand), against this CPU's measured float32 matmul rate.

``gflops / gflop_per_step`` is the step rate the machine could reach if every FLOP ran at
matmul speed: an upper bound, since the small products, the element-wise work and Python
run slower.
"""
from __future__ import annotations

import time
from typing import Callable

import torch


def step_gflop(step: Callable[[], object]) -> float:
    """GFLOPs torch dispatches while ``step()`` runs (forward and backward alike)."""
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False)
    with counter:
        step()
    return counter.get_total_flops() / 1e9


def matmul_gflops(rows: int, inner: int, cols: int, repeats: int = 5) -> float:
    """Best float32 rate of a (rows x inner) @ (inner x cols) product over ``repeats`` tries."""
    x, w = torch.randn(rows, inner), torch.randn(inner, cols)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        x @ w
        best = min(best, time.perf_counter() - t0)
    return 2 * rows * inner * cols / best / 1e9
