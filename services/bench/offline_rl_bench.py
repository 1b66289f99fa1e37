"""Gradient steps per second of IQL, CQL and TD3+BC (batch 256, attention encoder).

    python -m services.bench.offline_rl_bench [--quick] [--threads 2] [--device cpu] [--json]

Synthetic data of the real shapes (78-dim observations, 2-dim actions).
Each algorithm is warmed up, then timed over several windows; the reported
rate is the median window (robust to other processes sharing the CPU), the
best window is reported too. ``load_avg`` records how busy the machine was.

``roofline`` says what the IQL target asks of the machine (see ``services.bench.roofline``):
the FLOPs of one IQL update with this encoder at batch 256, this CPU's matmul rate on the
encoder's largest product (pedestrian rows x width x 4 width), and the step rate that rate
would allow if every FLOP ran at it.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import numpy as np
import torch

from adapters.learning.offline_rl.synthetic import random_dataset
from adapters.learning.offline_rl.registry import make_agent, make_buffer, make_config
from services.bench.roofline import matmul_gflops, step_gflop

TARGET_IQL_STEPS_PER_S = 100_000 / (30 * 60)  # 100k IQL steps in 30 minutes


def steps_per_s(algo: str, arrays: dict[str, np.ndarray], *, encoder: str = "attention", device: str = "cpu",
                warmup: int = 5, windows: int = 5, window_steps: int = 10) -> dict[str, float]:
    cfg = make_config(algo, encoder=encoder, device=device)
    agent = make_agent(algo, cfg)
    buffer = make_buffer(arrays, arrays["rewards"], cfg)
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    for _ in range(warmup):
        agent.update(buffer.sample(cfg.batch_size))
    sync()
    rates = []
    for _ in range(windows):
        t = time.perf_counter()
        for _ in range(window_steps):
            agent.update(buffer.sample(cfg.batch_size))
        sync()
        rates.append(window_steps / (time.perf_counter() - t))
    return {"median": float(np.median(rates)), "best": float(np.max(rates))}


def roofline(algo: str, arrays: dict[str, np.ndarray], encoder: str = "attention", num_peds: int = 6,
             width: int = 128) -> dict[str, Any]:
    """FLOPs of one update (CPU) and the step rate the measured matmul speed would allow."""
    cfg = make_config(algo, encoder=encoder, device="cpu")
    agent = make_agent(algo, cfg)
    buffer = make_buffer(arrays, arrays["rewards"], cfg)
    batch = buffer.sample(cfg.batch_size)
    agent.update(batch)  # lazily built state (optimiser moments) is not part of a step
    gflop = step_gflop(lambda: agent.update(batch))
    shape = [cfg.batch_size * num_peds, width, 4 * width]
    gflops = matmul_gflops(*shape)
    return {"algo": algo, "encoder": encoder, "gflop_per_step": gflop, "matmul_gflops": gflops, "matmul_shape": shape,
            "roofline_steps_per_s": gflops / gflop, "batch": cfg.batch_size}


def run(quick: bool = False, threads: int = 2, device: str = "cpu", encoder: str = "attention") -> dict[str, Any]:
    """{iql,cql,td3bc}_steps_per_s (median window) and _best, with the settings used."""
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        arrays = random_dataset(4_000 if quick else 20_000)
        kw = dict(warmup=2, windows=2, window_steps=4) if quick else dict(warmup=5, windows=5, window_steps=10)
        out: dict[str, Any] = {"batch_size": 256, "encoder": encoder, "threads": threads, "device": device,
                               "torch": torch.__version__, "quick": quick}
        for algo in ("iql", "cql", "td3bc"):
            r = steps_per_s(algo, arrays, encoder=encoder, device=device, **kw)
            out[f"{algo}_steps_per_s"] = r["median"]
            out[f"{algo}_best_steps_per_s"] = r["best"]
        out["iql_100k_minutes"] = 100_000 / out["iql_steps_per_s"] / 60
        out["iql_target_steps_per_s"] = TARGET_IQL_STEPS_PER_S
        out["iql_meets_target"] = out["iql_steps_per_s"] >= TARGET_IQL_STEPS_PER_S
        out["roofline"] = roofline("iql", arrays, encoder)
        out["load_avg"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        return out
    finally:
        torch.set_num_threads(previous)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="few steps: a smoke run, not a measurement")
    p.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    p.add_argument("--encoder", default="attention", choices=["attention", "deepsets", "mlp"])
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
