"""``splc bench faults --quick`` runs end to end and keeps the promises that do not depend on the host's speed
(the timed figures are measured at full size, in docs/reliability.md)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.reliability

ACCEPTANCE_KEYS = ("fuzz_crashes", "fuzz_uncounted", "fuzz_rss_growth_mb", "oversize_stall_ms", "recorder_kill_loss_max",
                   "recorder_term_loss", "frozen_service_stop_ms", "launcher_kill_orphans")


@pytest.mark.timeout(600)
def test_bench_faults_quick_reports_every_figure_and_keeps_the_counts() -> None:
    res = subprocess.run([sys.executable, "-m", "services.cli.main", "bench", "faults", "--quick", "--json"],
                         capture_output=True, text=True, cwd=REPO, timeout=590, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert res.returncode == 0, res.stderr[-3000:]
    figures = json.loads(res.stdout.strip().splitlines()[-1])
    print({k: round(figures[k], 1) for k in ACCEPTANCE_KEYS})
    assert all(k in figures for k in ACCEPTANCE_KEYS)
    assert figures["fuzz_crashes"] == 0 and figures["fuzz_uncounted"] == 0 and figures["fuzz_sent"] > 0
    assert figures["recorder_term_loss"] == 0 and figures["recorder_term_holes"] == figures["recorder_kill_holes"] == 0
    assert figures["recorder_kill_loss_max"] <= figures["recorder_kill_bound"]
    assert figures["launcher_kill_orphans"] == 0
    assert 0 < figures["frozen_service_stop_ms"] < 2000  # promise: 1,000 (a loaded test machine gets slack)
