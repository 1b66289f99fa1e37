"""``splc bench train``: what training the Table III matrix costs on this machine.

* gradient steps/s of each algorithm in a paper-size cell's config (``services.bench.offline_rl_bench``),
  with IQL's baseline update timed in the same rounds;
* evaluation throughput: an untrained policy of that config on the 500 test cases, through simulator
  and bus;
* reward training steps/s of each learned method at the paper size (Table II: batch 256), a few steps
  each on synthetic queries;
* ``cells_per_hour`` per algorithm and ``matrix_hours`` for the whole matrix
  (``services.bench.matrix_cost``): estimates from the rates above, all measured in this run.
"""
from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from adapters.bus import BusConfig
from services.bench.matrix_cost import LEARNED_METHODS, matrix_estimate


def reward_rates(quick: bool) -> dict[str, dict[str, Any]]:
    """Each learned method's reward training at the paper size, over a few steps."""
    import dataclasses

    import torch

    from adapters.learning.synthetic import synthetic_queries
    from services.bench.reward_bench import train_rate
    from services.jobs.sizes import SIZES

    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        queries = synthetic_queries(300 if quick else 2000)
        out = {}
        for method in LEARNED_METHODS:
            cfg = SIZES["paper"].reward_train_config(method)
            steps = 2 if quick else (10 if cfg.model == "pt" else 100)
            out[method] = train_rate(dataclasses.replace(cfg, steps=steps), queries)
        return out
    finally:
        torch.set_num_threads(threads)


def run(bus_config: BusConfig, quick: bool = False) -> dict[str, Any]:
    """``bus_config``: the bus of the evaluation job (the CLI's)."""
    from adapters.learning.offline_rl.checkpoint import save_checkpoint
    from adapters.learning.offline_rl.registry import make_agent
    from services.bench.offline_rl_bench import ALGOS, cell_config
    from services.bench.offline_rl_bench import run as rl_bench
    from services.jobs.evaluate import evaluate
    from services.jobs.sizes import SIZES

    out = dict(rl_bench(quick=quick))
    episodes = 100 if quick else 500
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = save_checkpoint(Path(tmp) / "untrained.pt", make_agent("iql", cell_config("iql")))
        r = evaluate(str(ckpt), Path(tmp) / "eval", episodes, "reference", worlds=episodes, label="untrained-iql",
                     bus_config=bus_config)
    out["eval_episodes"] = float(episodes)
    out["eval_wall_s"] = float(r["eval_wall_s"])
    out["eval_episodes_per_s"] = float(r["eval_episodes_per_s"])
    rewards = reward_rates(quick)
    out["reward_train"] = rewards
    out.update(matrix_estimate({algo: out[f"{algo}_steps_per_s"] for algo in ALGOS}, out["eval_episodes_per_s"],
                               {m: rewards[m]["steps_per_s"] for m in LEARNED_METHODS}, SIZES["paper"]))
    return out
