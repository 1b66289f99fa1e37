"""What the Table III matrix costs on this machine: an estimate from rates measured in the same run.

A *cell* is one policy of the matrix: ``rl_steps`` gradient steps, a periodic evaluation every
``eval_every`` steps (``periodic_episodes`` validation episodes, during which training waits) and the
final ``eval_episodes`` test episodes. The matrix is every method x algorithm x seed, plus the learned
reward models it needs (one per learned method; HR needs none). Relabelling and the shared data steps
take minutes and are left out; the estimate says so in ``left_out``.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from services.jobs.sizes import PipelineSizes

LEARNED_METHODS = ("splc", "hpr", "rpr")


def cell_hours(steps_per_s: float, eval_episodes_per_s: float, sizes: PipelineSizes, algo: str = "") -> float:
    """Wall hours of one cell of ``algo`` (its ``sizes.rl_steps_of``; none given: ``rl_steps``) trained and
    evaluated at ``sizes``."""
    if steps_per_s <= 0 or eval_episodes_per_s <= 0:
        raise ValueError(f"rates must be positive, got {steps_per_s} steps/s and {eval_episodes_per_s} episodes/s")
    steps = sizes.rl_steps_of(algo)
    periodic = steps // sizes.eval_every if sizes.eval_every else 0
    episodes = periodic * sizes.periodic_episodes + sizes.eval_episodes
    return (steps / steps_per_s + episodes / eval_episodes_per_s) / 3600.0


def matrix_estimate(steps_per_s: Mapping[str, float], eval_episodes_per_s: float,
                    reward_steps_per_s: Mapping[str, float], sizes: PipelineSizes,
                    methods: Sequence[str] = ("hr", "hpr", "rpr", "splc"), seeds: int = 3) -> dict[str, Any]:
    """``cells_per_hour`` per algorithm and ``matrix_hours`` for methods x algorithms (``steps_per_s``'s keys) x seeds.

    steps_per_s: gradient steps/s of one cell of each algorithm; reward_steps_per_s: steps/s of each learned
    method's reward training (its whole ensemble).
    """
    per_cell = {algo: cell_hours(rate, eval_episodes_per_s, sizes, algo) for algo, rate in steps_per_s.items()}
    cells = len(methods) * seeds
    train_hours = {algo: cells * h for algo, h in per_cell.items()}
    learned = [m for m in methods if m in LEARNED_METHODS]
    reward_hours = {m: sizes.reward_steps / reward_steps_per_s[m] / 3600.0 for m in learned}
    total = sum(train_hours.values()) + sum(reward_hours.values())
    return {"cells_per_hour": {algo: 1.0 / h for algo, h in per_cell.items()},
            "matrix_hours": total,
            "matrix": {"cells": cells * len(per_cell), "methods": list(methods), "algos": list(per_cell), "seeds": seeds,
                       "rl_steps": {algo: sizes.rl_steps_of(algo) for algo in per_cell}, "reward_steps": sizes.reward_steps,
                       "hours_per_algo": train_hours, "reward_hours": reward_hours,
                       "left_out": "the shared data steps (collect, label) and relabelling: minutes"}}
