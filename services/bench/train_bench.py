"""``splc bench train``: gradient steps/s of each algorithm (attention encoder, batch 256) and
evaluation throughput: an untrained IQL actor on the 500 test cases through simulator and bus."""
from __future__ import annotations

import tempfile
from pathlib import Path

from adapters.bus import BusConfig


def run(bus_config: BusConfig, quick: bool = False) -> dict[str, float]:
    """``bus_config``: the bus of the evaluation job (the CLI's)."""
    from services.bench.offline_rl_bench import run as rl_bench
    from adapters.learning.offline_rl.checkpoint import save_checkpoint
    from adapters.learning.offline_rl.registry import make_agent, make_config
    from services.jobs.evaluate import evaluate

    out = dict(rl_bench(quick=quick))
    episodes = 100 if quick else 500
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = save_checkpoint(Path(tmp) / "untrained.pt", make_agent("iql", make_config("iql")))
        r = evaluate(str(ckpt), Path(tmp) / "eval", episodes, "reference", worlds=episodes, label="untrained-iql",
                     bus_config=bus_config)
    out["eval_episodes"] = float(episodes)
    out["eval_wall_s"] = float(r["eval_wall_s"])
    out["eval_episodes_per_s"] = float(r["eval_episodes_per_s"])
    return out
