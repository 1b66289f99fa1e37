"""``splc bench latency --json``: scan-to-command figures through the emulated TurtleBot 4, both mappings.

Short, and no timing pass mark: it checks that every figure is there, finite, and counted.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.e2e


def test_bench_latency_reports_finite_figures_for_both_mappings(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "services.cli.main", "bench", "latency", "--json", "--duration", "4"],
                         cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"},
                         capture_output=True, text=True, timeout=170)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    figures = json.loads(out.stdout.strip().splitlines()[-1])
    for m in ("rmw_zenoh", "bridge"):
        assert figures[f"{m}_scan_to_cmd_count"] > 5, figures  # 5.5 Hz scans for 4 s
        assert figures[f"{m}_untraced"] <= 2
        for stage in ("scan_to_cmd", "processing", "scan_to_action", "actuation_hold", "tracker", "policy", "cmd_out"):
            for k in ("p50", "p99", "max"):
                v = figures[f"{m}_{stage}_ms_{k}"]
                assert math.isfinite(v) and v >= 0.0, (stage, k, v)
        assert figures[f"{m}_scan_to_cmd_ms_p50"] <= figures[f"{m}_scan_to_cmd_ms_p99"] <= figures[f"{m}_scan_to_cmd_ms_max"]
        assert figures[f"{m}_processing_ms_p50"] <= figures[f"{m}_scan_to_cmd_ms_p50"]
        assert figures[f"{m}_emulator/cmd_rejected"] == 0.0
