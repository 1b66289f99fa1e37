"""``splc bench train``'s offline-RL part reports every algorithm (a few real steps of each)."""
from __future__ import annotations

import pytest

from adapters.learning.offline_rl.synthetic import TINY
from services.bench import offline_rl_bench as bench
from services.jobs.sizes import SIZES

pytestmark = pytest.mark.training


def test_bench_quick_reports_each_algorithm(monkeypatch) -> None:
    # The real widths take minutes on 2 cores; the structure of the report is what is tested here.
    small = {k: v for k, v in TINY.items() if k != "batch_size"}
    real = bench.cell_config
    monkeypatch.setattr(bench, "cell_config", lambda algo, encoder=None, device="cpu", **kw:
                        real(algo, encoder, device, **{**small, **kw}))
    res = bench.run(quick=True)
    for algo in ("iql", "cql", "td3bc", "iql_baseline"):
        assert res[f"{algo}_steps_per_s"] > 0 and res[f"{algo}_best_steps_per_s"] >= res[f"{algo}_steps_per_s"]
    for algo in ("iql", "cql", "td3bc"):
        roof = res["rooflines"][algo]
        assert roof["gflop_per_step"] > 0 and roof["share_of_roofline"] > 0
    # the paper cell's recipe, not a bench default of its own
    assert res["threads"] == 2 and res["batch_size"] == 256 and res["encoder"] == SIZES["paper"].encoder
    assert res["iql_speedup"] == res["iql_steps_per_s"] / res["iql_baseline_steps_per_s"]


def test_cell_config_is_the_paper_cell_of_the_pipeline() -> None:
    cfg = bench.cell_config("iql")
    assert cfg.max_steps == SIZES["paper"].rl_steps and cfg.encoder == SIZES["paper"].encoder
    assert cfg.one_backward and not bench.cell_config("iql", one_backward=False).one_backward
