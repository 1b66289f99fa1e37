"""``deploy/table_iii.sh``: its stages in order, each a ``splc compare --resume`` into one directory, a finished stage
skipped, a failed one stopping the run. ``splc`` is a stand-in that records its arguments (the compare itself is tested
in tests/e2e/test_compare.py)."""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.unit
SCRIPT = REPO / "deploy" / "table_iii.sh"
STAND_IN = """#!/usr/bin/env bash
echo "$*" >> "$CALLS"
out=""; prev=""
for a in "$@"; do [ "$prev" = --out ] && out=$a; prev=$a; done
[ -n "${FAIL_ON:-}" ] && [[ "$*" == *"$FAIL_ON"* ]] && { echo "cell failed" >&2; exit 1; }
echo "{\\"args\\": \\"$*\\"}" > "$out/compare.json"; printf '# table\\n![case](figures/test_case_0.png)\\n' > "$out/compare.md"
mkdir -p "$out/figures"; echo "$*" > "$out/figures/test_case_0.png"
"""


def _run(tmp_path: Path, *args: str, **env: str) -> subprocess.CompletedProcess[str]:
    stand_in = tmp_path / "splc"
    stand_in.write_text(STAND_IN)
    stand_in.chmod(0o755)
    return subprocess.run(["bash", str(SCRIPT), *args], capture_output=True, text=True, timeout=60,
                          env={**os.environ, "SPLC": str(stand_in), "CALLS": str(tmp_path / "calls"), **env})


def _calls(tmp_path: Path) -> list[str]:
    return (tmp_path / "calls").read_text().splitlines()


def test_the_stages_fill_one_directory_cheapest_first(tmp_path: Path) -> None:
    out = tmp_path / "t3"
    assert _run(tmp_path, str(out)).returncode == 0
    calls = _calls(tmp_path)
    assert len(calls) == 5 and all(f"--size paper --world reference --algo-rl-steps cql=20000 --resume --out {out}" in c
                                   for c in calls)
    assert calls[0].endswith("--methods hr,splc --algos iql --seeds 0")
    assert calls[-1].endswith("--methods hr,hpr,rpr,splc --method-seeds hpr=0,rpr=0 --algos iql,td3bc,cql --seeds 0,1,2")
    assert sorted(p.name for p in (out / "stages").glob("*.json")) == [
        "1-iql-s0.json", "2-iql.json", "3-td3bc.json", "4-cql.json", "5-table.json"]
    # each stage keeps its own panels, and its table links to them
    assert "![case](1-iql-s0-figures/test_case_0.png)" in (out / "stages" / "1-iql-s0.md").read_text()
    assert (out / "stages" / "1-iql-s0-figures" / "test_case_0.png").read_text().strip() == calls[0]
    assert (out / "stages" / "5-table-figures" / "test_case_0.png").read_text().strip() == calls[-1]
    # run again: every stage is finished, nothing runs
    assert _run(tmp_path, str(out)).returncode == 0 and len(_calls(tmp_path)) == 5


def test_a_failed_stage_stops_the_run_and_runs_again_next_time(tmp_path: Path) -> None:
    out = tmp_path / "t3"
    p = _run(tmp_path, str(out), FAIL_ON="td3bc", CQL_STEPS="5000")
    assert p.returncode == 1 and "3-td3bc failed" in p.stderr
    assert len(_calls(tmp_path)) == 3 and "cql=5000" in _calls(tmp_path)[0]
    assert not (out / "stages" / "3-td3bc.json").exists() and "cell failed" in (out / "stages" / "3-td3bc.log").read_text()
    assert _run(tmp_path, str(out), CQL_STEPS="5000").returncode == 0
    assert [c.split("--methods")[1] for c in _calls(tmp_path)[3:]] == [
        " hr,splc --algos iql,td3bc --seeds 0,1,2", " hr,splc --algos iql,td3bc,cql --seeds 0,1,2",
        " hr,hpr,rpr,splc --method-seeds hpr=0,rpr=0 --algos iql,td3bc,cql --seeds 0,1,2"]


def test_the_paper_world_runs_hr_and_splc_with_iql_only(tmp_path: Path) -> None:
    assert _run(tmp_path, str(tmp_path / "pw"), "paper").returncode == 0
    calls = _calls(tmp_path)
    assert len(calls) == 2 and all("--world paper" in c and "--algos iql" in c for c in calls)


def test_usage(tmp_path: Path) -> None:
    p = _run(tmp_path)
    assert p.returncode == 2 and "usage: deploy/table_iii.sh OUT [WORLD]" in p.stderr
