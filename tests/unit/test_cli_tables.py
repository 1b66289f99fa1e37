"""The CLI's plain-text output: `splc status`'s table and `splc bench`'s figures."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from services.cli.cmd_status import print_table

pytestmark = pytest.mark.unit


def test_columns_never_run_together(capsys: pytest.CaptureFixture[str]) -> None:
    rows = [{"service": "reward", "kind": "reward_learner", "state": "ready", "pid": 19782, "uptime_s": 324.5,
             "received": 0, "published": 0, "dropped": 0, "lost": 0, "message": "step 300/1000: loss 0.5776 acc 0.871 (1.1 steps/s)"},
            {"service": "sim", "state": "unresponsive"}]
    print_table(rows)
    header, first, second = capsys.readouterr().out.splitlines()
    assert header.split() == ["service", "kind", "state", "pid", "uptime_s", "recv", "pub", "drop", "lost", "message"]
    assert first.split()[:3] == ["reward", "reward_learner", "ready"]
    assert first.endswith("step 300/1000: loss 0.5776 acc 0.871 (1.1 steps/s)")
    assert header.index("state") == first.index("ready")  # state column starts after the widest kind
    assert second.split() == ["sim", "unresponsive"]


def test_bench_figures_print_text_and_nested_entries(capsys: pytest.CaptureFixture[str]) -> None:
    from services.cli.cmd_bench import print_figures

    print_figures({"iql_steps_per_s": 7.371, "encoder": "attention", "quick": False, "eval_episodes": 500.0,
                   "roofline": {"gflop_per_step": 7.495, "matmul_shape": [1536, 128, 512]}})
    lines = [line.split(maxsplit=1) for line in capsys.readouterr().out.splitlines()]
    assert lines == [["iql_steps_per_s", "7.37"], ["encoder", "attention"], ["quick", "False"], ["eval_episodes", "500.00"],
                     ["roofline.gflop_per_step", "7.50"], ["roofline.matmul_shape", "[1536, 128, 512]"]]


def test_results_gain_a_tracker_column_only_when_a_row_has_its_success() -> None:
    from services.report import results_markdown

    plain = results_markdown([{"method": "b", "success": 0.7}])
    assert "tracker" not in plain
    table = results_markdown([{"method": "a", "success": 0.9, "tracker_success": 0.876}, {"method": "b", "success": 0.7}])
    head, rule, a, b = table.strip().splitlines()
    assert head.endswith("| success on the tracker |") and rule.count("|") == head.count("|")
    assert a.endswith("| 87.6% |") and a.count("|") == b.count("|") == head.count("|")


def test_json_output_is_strict_json(capsys: pytest.CaptureFixture[str]) -> None:
    """A figure that is no number (a mean time of no success, one seed's interval) is null in every --json output
    and in the run directories' JSON: NaN is no JSON, and strict readers (jq, JavaScript) refuse it."""
    import math

    from services.cli.common import print_json
    from services.report import plain

    value = {"time": math.nan, "rows": [{"ci": math.inf}, 1.5], "path": Path("/x")}
    print_json(value)
    assert json.loads(capsys.readouterr().out) == {"time": None, "rows": [{"ci": None}, 1.5], "path": "/x"}
    assert plain(value) == {"time": None, "rows": [{"ci": None}, 1.5], "path": "/x"}
