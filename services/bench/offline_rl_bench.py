"""Gradient steps per second of IQL, CQL and TD3+BC, in the configuration of a paper-size Table III cell.

    python -m services.bench.offline_rl_bench [--quick] [--threads 2] [--device cpu] [--encoder deepsets] [--json]

Synthetic data of the real shapes (78-dim observations, 2-dim actions); each algorithm's config is
the one ``splc compare --size paper`` trains (``PipelineSizes.rl_config``: DeepSets, batch 256).
Every agent is warmed up, then the agents are timed in turns, one window each per round, so that a
neighbour's load falls on all of them alike; the reported rate is the median window, the best window
is reported too. ``load_avg`` records how busy the machine was.

``iql_baseline_steps_per_s`` is IQL with CORL's three backward passes (``IQLConfig.one_backward``
off), timed in the same rounds: ``iql_speedup`` is the ratio.

``roofline`` says what each algorithm asks of the machine (see ``services.bench.roofline``): the FLOPs
of one update at batch 256, this CPU's matmul rate on the encoder's largest product, the step rate
that rate would allow if every FLOP ran at it, and the measured rate's share of it.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from adapters.learning.offline_rl.config import CONFIGS, OfflineRLConfig
from adapters.learning.offline_rl.registry import make_agent, make_buffer
from adapters.learning.offline_rl.synthetic import random_dataset
from services.bench.roofline import matmul_gflops, step_gflop
from services.jobs.sizes import SIZES

ALGOS = ("iql", "td3bc", "cql")
TARGET_IQL_STEPS_PER_S = 100_000 / (30 * 60)  # 100k IQL steps in 30 minutes


def cell_config(algo: str, encoder: str | None = None, device: str = "cpu", **overrides: Any) -> OfflineRLConfig:
    """The config of a paper-size cell of ``algo`` (learned reward), with ``encoder`` and ``overrides`` replaced."""
    cfg = SIZES["paper"].rl_config("splc", algo, device=device)
    return dataclasses.replace(cfg, **({"encoder": encoder} if encoder else {}), **overrides)


def steps_per_s(configs: Mapping[str, OfflineRLConfig], arrays: dict[str, np.ndarray], *, warmup: int = 5,
                windows: int = 5, window_steps: int = 10) -> dict[str, dict[str, float]]:
    """{name: {median, best}} steps/s of each config's agent, timed in interleaved windows."""
    runs = {}
    for name, cfg in configs.items():
        algo = next(a for a, cls in CONFIGS.items() if type(cfg) is cls)
        agent = make_agent(algo, cfg)
        runs[name] = (agent, make_buffer(arrays, arrays["rewards"], cfg), cfg)
    sync = torch.cuda.synchronize if any(c.device.startswith("cuda") for c in configs.values()) else (lambda: None)
    for agent, buffer, cfg in runs.values():
        for _ in range(warmup):
            agent.update(buffer.sample(cfg.batch_size))
    sync()
    rates: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(windows):
        for name, (agent, buffer, cfg) in runs.items():
            t = time.perf_counter()
            for _ in range(window_steps):
                agent.update(buffer.sample(cfg.batch_size))
            sync()
            rates[name].append(window_steps / (time.perf_counter() - t))
    return {name: {"median": float(np.median(r)), "best": float(np.max(r))} for name, r in rates.items()}


def roofline(cfg: OfflineRLConfig, algo: str, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """FLOPs of one update (CPU) and the step rate the measured matmul speed would allow."""
    cfg = dataclasses.replace(cfg, device="cpu")
    agent = make_agent(algo, cfg)
    buffer = make_buffer(arrays, arrays["rewards"], cfg)
    batch = buffer.sample(cfg.batch_size)
    agent.update(batch)  # lazily built state (optimiser moments) is not part of a step
    gflop = step_gflop(lambda: agent.update(batch))
    width = cfg.set_width if cfg.encoder == "deepsets" else cfg.enc_width
    shape = [cfg.batch_size * cfg.num_peds, width, 4 * width]
    gflops = matmul_gflops(*shape)
    return {"algo": algo, "encoder": cfg.encoder, "gflop_per_step": gflop, "matmul_gflops": gflops,
            "matmul_shape": shape, "roofline_steps_per_s": gflops / gflop, "batch": cfg.batch_size}


def run(quick: bool = False, threads: int = 2, device: str = "cpu", encoder: str | None = None) -> dict[str, Any]:
    """{algo}_steps_per_s (median window) and _best for each algorithm, the IQL baseline, rooflines, settings."""
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        arrays = random_dataset(4_000 if quick else 20_000)
        kw = dict(warmup=2, windows=2, window_steps=4) if quick else dict(warmup=5, windows=5, window_steps=10)
        configs = {algo: cell_config(algo, encoder, device) for algo in ALGOS}
        configs["iql_baseline"] = cell_config("iql", encoder, device, one_backward=False)
        rates = steps_per_s(configs, arrays, **kw)
        cfg = configs["iql"]
        out: dict[str, Any] = {"batch_size": cfg.batch_size, "encoder": cfg.encoder, "threads": threads,
                               "device": device, "torch": torch.__version__, "quick": quick}
        for name, r in rates.items():
            out[f"{name}_steps_per_s"] = r["median"]
            out[f"{name}_best_steps_per_s"] = r["best"]
        out["iql_speedup"] = out["iql_steps_per_s"] / out["iql_baseline_steps_per_s"]
        out["iql_100k_minutes"] = 100_000 / out["iql_steps_per_s"] / 60
        out["iql_target_steps_per_s"] = TARGET_IQL_STEPS_PER_S
        out["iql_meets_target"] = out["iql_steps_per_s"] >= TARGET_IQL_STEPS_PER_S
        roofs = {}
        for algo in ALGOS:
            roof = roofline(configs[algo], algo, arrays)
            roof["share_of_roofline"] = out[f"{algo}_steps_per_s"] / roof["roofline_steps_per_s"]
            roofs[algo] = roof
        out["roofline"] = roofs["iql"]
        out["rooflines"] = roofs
        out["load_avg"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        return out
    finally:
        torch.set_num_threads(previous)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="few steps: a smoke run, not a measurement")
    p.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    p.add_argument("--encoder", default=None, choices=["attention", "deepsets", "mlp"],
                   help="replace the paper cell's encoder")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    res = run(quick=a.quick, threads=a.threads, device=a.device, encoder=a.encoder)
    if a.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:>24}: {v:.2f}" if isinstance(v, float) else f"{k:>24}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
