"""Reward-model speed on this machine: PT training steps/s and relabelling throughput.

    python -m services.bench.reward_bench [--quick]     (prints JSON)

Everything reported is measured, nothing is extrapolated: each figure comes with the step
count or transition count it was measured on. Training figures come from ``train_reward``
itself (Table II config: batch 256, L = 15, obs 78, d 256) on synthetic queries, so they
include its indexing and bookkeeping; they exclude model construction and the final
evaluation. A shared CPU skews the figures, so each entry records ``cpu_share``, the CPU seconds this
process got per wall second (2.0 = both cores of a 2-core box), and the load average is
kept; relabelling reports the best of ``repeats`` runs and lists all of them.

Targets (2-core CPU): 10,000 steps in 15 min = 11.1 steps/s for the configured ensemble;
500,000 transitions relabelled in 2 min = 4,167 transitions/s.

The ``roofline`` entry says what the training target asks of the machine: the FLOPs of one
training step of one member at batch 256 (forward and backward, counted by torch's
``FlopCounterMode``, not estimated by hand) and this CPU's measured float32 matmul rate on
the model's own largest product, so ``roofline_steps_per_s`` is the rate the machine could
reach if every FLOP ran at matmul speed (an upper bound).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from typing import Any

import numpy as np
import torch

from adapters.learning.relabel import relabel
from adapters.learning.reward_training import RewardTrainConfig, build_reward_model, train_reward
from adapters.learning.synthetic import ACT_DIM, LENGTH, OBS_DIM, synthetic_dataset, synthetic_queries
from services.bench.roofline import matmul_gflops, step_gflop
from splc_domain.learning.queries import PreferenceQueries
TARGET_STEPS_PER_S = 10_000 / (15 * 60)
TARGET_TRANSITIONS_PER_S = 500_000 / 120


def _train_rate(ensemble: int, steps: int, queries: PreferenceQueries, batch: int = 256) -> dict[str, Any]:
    cfg = RewardTrainConfig(ensemble=ensemble, steps=steps, batch_size=batch, log_every=steps, eval_batch=2048)
    return train_rate(cfg, queries)


def train_rate(cfg: RewardTrainConfig, queries: PreferenceQueries) -> dict[str, Any]:
    """Steps/s of ``train_reward(cfg, queries)`` over its ``cfg.steps`` steps (its own loop timing)."""
    cfg = dataclasses.replace(cfg, log_every=cfg.steps, patience=None, validation_fraction=0.0)
    t0, cpu0 = time.perf_counter(), time.process_time()
    _, report = train_reward(cfg, queries)
    rate = report["steps_per_s"]
    return {"model": cfg.model, "ensemble": cfg.ensemble, "batch": cfg.batch_size, "steps_measured": cfg.steps,
            "seconds": report["train_seconds"], "steps_per_s": rate, "minutes_for_10k_steps": 10_000 / rate / 60,
            "meets_target": rate >= TARGET_STEPS_PER_S,
            # over the whole call (build, loop, final evaluation)
            "cpu_share": (time.process_time() - cpu0) / (time.perf_counter() - t0)}


def _relabel_rate(ensemble: int, data: dict[str, np.ndarray], window: str, fast: bool,
                  repeats: int) -> dict[str, Any]:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        model = build_reward_model(RewardTrainConfig(ensemble=ensemble), OBS_DIM, ACT_DIM).eval()
    runs = []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        rewards = relabel(model, data["observations"], data["actions"], data["episode"], data["step"],
                          window=window, length=LENGTH, fast=fast)  # type: ignore[arg-type]
        runs.append((time.perf_counter() - t0, time.process_time() - c0))
    n = len(rewards)
    dt, cpu = min(runs)
    return {"ensemble": ensemble, "window": window, "fast_path": fast, "transitions": n,
            "seconds": dt, "seconds_all_runs": [r[0] for r in runs],
            "transitions_per_s": n / dt, "meets_target": n / dt >= TARGET_TRANSITIONS_PER_S,
            "cpu_share": cpu / dt}


def roofline(queries: PreferenceQueries, batch: int = 256, repeats: int = 5) -> dict[str, Any]:
    """FLOPs of one PT training step (one member) and the best matmul rate of this machine."""
    from adapters.learning.reward_training import preference_loss, query_tensors, segment_scores

    cfg = RewardTrainConfig(ensemble=1, batch_size=batch)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        member = build_reward_model(cfg, OBS_DIM, ACT_DIM).members[0].train()  # type: ignore[union-attr]
    b = {k: v[:batch] for k, v in query_tensors(queries, torch.device("cpu")).items()}
    gflop = step_gflop(lambda: preference_loss(*segment_scores(member, b), b["y"]).backward())
    tokens, dim, ffn = 2 * batch * 2 * LENGTH, cfg.embed_dim, 4 * cfg.embed_dim  # both segments, state + action tokens
    gflops = matmul_gflops(tokens, dim, ffn, repeats)
    return {"gflop_per_step": gflop, "matmul_gflops": gflops, "matmul_shape": [tokens, dim, ffn],
            "roofline_steps_per_s": gflops / gflop, "batch": batch}


def run(quick: bool = False) -> dict[str, Any]:
    """Measure and return the figures (quick: a few steps and 10k transitions, for smoke tests)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        load_before = os.getloadavg()
        queries = synthetic_queries(300 if quick else 2000)  # quick: the final evaluations dominate otherwise
        train = [_train_rate(1, 3 if quick else 20, queries), _train_rate(3, 2 if quick else 10, queries),
                 _train_rate(3, 2 if quick else 10, queries, batch=64)]   # the reference's batch
        n = 10_000 if quick else 100_000
        reps = 1 if quick else 2
        data = synthetic_dataset(n)
        small = {k: v[: n // 10] for k, v in data.items()}
        relab = [_relabel_rate(1, data, "sliding", True, reps), _relabel_rate(3, data, "sliding", True, reps),
                 _relabel_rate(1, small, "sliding", False, reps), _relabel_rate(3, data, "episode", True, reps)]
        roof = roofline(queries)
        return {"train_steps_per_s": train[0]["steps_per_s"], "train_steps_per_s_ensemble3": train[1]["steps_per_s"],
                "relabel_transitions_per_s": relab[0]["transitions_per_s"], "roofline": roof,
                "torch": torch.__version__, "threads": torch.get_num_threads(), "cpu_count": os.cpu_count(),
                "load_average_before": load_before, "load_average_after": os.getloadavg(),
                "targets": {"train_steps_per_s": TARGET_STEPS_PER_S, "relabel_transitions_per_s": TARGET_TRANSITIONS_PER_S},
                "train": train, "relabel": relab, "quick": quick}
    finally:
        torch.set_num_threads(threads)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few steps and 10k transitions")
    print(json.dumps(run(quick=ap.parse_args().quick), indent=2))


if __name__ == "__main__":
    main()


__all__ = ["run", "synthetic_queries", "synthetic_dataset"]
