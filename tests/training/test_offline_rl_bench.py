"""``splc bench train``'s offline-RL part reports every algorithm (a few real steps of each)."""
from __future__ import annotations

import pytest

from adapters.learning.offline_rl.synthetic import TINY
from services.bench import offline_rl_bench as bench

pytestmark = pytest.mark.training


def test_bench_quick_reports_each_algorithm(monkeypatch) -> None:
    # The real widths take minutes on 2 cores; the structure of the report is what is tested here.
    small = {k: v for k, v in TINY.items() if k != "batch_size"}
    real = bench.make_config
    monkeypatch.setattr(bench, "make_config", lambda algo, **kw: real(algo, **{**small, **kw}))
    res = bench.run(quick=True)
    for algo in ("iql", "cql", "td3bc"):
        assert res[f"{algo}_steps_per_s"] > 0 and res[f"{algo}_best_steps_per_s"] >= res[f"{algo}_steps_per_s"]
    assert res["threads"] == 2 and res["batch_size"] == 256 and res["encoder"] == "attention"
