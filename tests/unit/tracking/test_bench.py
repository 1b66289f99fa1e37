"""The tracker bench runs and reports every figure it promises (quick mode)."""
from __future__ import annotations

import math

import pytest

from services.bench.tracker_bench import run

pytestmark = pytest.mark.unit


def test_quick_bench_reports_all_figures() -> None:
    out = run(quick=True)
    for key in ("position_rmse_m", "velocity_rmse_mps", "mota", "id_switches_per_min", "scan_ms_p50",
                "scan_ms_p99", "frames", "gt_objects"):
        assert key in out and math.isfinite(out[key]), key
    assert out["frames"] > 100 and out["gt_objects"] > 100
    assert out["scan_ms_p50"] <= out["scan_ms_p99"]
    # Loose: the figures to report come from the full run, this only guards against collapse.
    assert out["position_rmse_m"] < 0.15 and out["mota"] > 0.7
