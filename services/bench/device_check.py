"""Training speed on an accelerator: IQL and CQL steps/s of a paper-size cell and PT steps/s (``deploy/gpu_check.sh``).

    python -m services.bench.device_check [--device cuda] [--rl-steps 3000] [--pt-steps 200] [--json]

Synthetic data of the real shapes on ``device``; each rate is the timed steps after a warm-up,
synchronised with the device before the clock is read (``offline_rl_bench.steps_per_s``). The configs are those the pipeline trains
(``PipelineSizes.rl_config``, ``PipelineSizes.reward_train_config``), moved to ``device``.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from typing import Any

import torch

WARMUP_STEPS = 20


def rl_rate(algo: str, device: str, steps: int) -> dict[str, Any]:
    """Steps/s of ``algo`` in the paper cell's config on ``device`` over ``steps`` timed steps."""
    from adapters.learning.offline_rl.synthetic import random_dataset
    from services.bench.offline_rl_bench import cell_config, steps_per_s

    cfg = cell_config(algo, device=device)
    rate = steps_per_s({algo: cfg}, random_dataset(50_000), warmup=WARMUP_STEPS, windows=1, window_steps=steps)[algo]["median"]
    return {"steps": steps, "seconds": steps / rate, "steps_per_s": rate, "encoder": cfg.encoder, "batch": cfg.batch_size}


def pt_rate(device: str, steps: int) -> dict[str, Any]:
    """Steps/s of the paper-size Preference Transformer (batch 256) on ``device`` over ``steps`` steps."""
    from adapters.learning.synthetic import synthetic_queries
    from services.bench.reward_bench import train_rate
    from services.jobs.sizes import SIZES

    cfg = dataclasses.replace(SIZES["paper"].reward_train_config("splc", device=device), steps=steps)
    return train_rate(cfg, synthetic_queries(2000))


def run(device: str = "cuda", rl_steps: int = 3000, pt_steps: int = 200) -> dict[str, Any]:
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise RuntimeError(f"device {device}: torch {torch.__version__} sees no CUDA device")
    out: dict[str, Any] = {"device": device, "torch": torch.__version__,
                           "device_name": torch.cuda.get_device_name(0) if device.startswith("cuda") else "cpu"}
    for algo in ("iql", "cql"):
        r = rl_rate(algo, device, rl_steps)
        out[f"{algo}_steps_per_s"] = r["steps_per_s"]
        out[algo] = r
    pt = pt_rate(device, pt_steps)
    out["pt_steps_per_s"] = pt["steps_per_s"]
    out["pt"] = pt
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda", help="torch device (cuda, cuda:1, cpu)")
    p.add_argument("--rl-steps", type=int, default=3000, help="timed IQL and CQL steps")
    p.add_argument("--pt-steps", type=int, default=200, help="timed Preference Transformer steps")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    try:
        res = run(a.device, a.rl_steps, a.pt_steps)
    except RuntimeError as exc:
        print(f"device_check: {exc}", file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps(res))
    else:
        for k in ("device", "device_name", "iql_steps_per_s", "cql_steps_per_s", "pt_steps_per_s"):
            v = res[k]
            print(f"{k:<18} {v:,.1f}" if isinstance(v, float) else f"{k:<18} {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
