"""Every service answers ``--help``; a bad value fails at start naming the field."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.e2e
SERVICES = sorted(p.parent.name for p in (REPO / "services").glob("*/__main__.py") if p.parent.name != "cli")


def test_services_are_found() -> None:
    assert {"recorder", "router"} <= set(SERVICES)


@pytest.mark.parametrize("service", SERVICES)
def test_help(service: str) -> None:
    out = subprocess.run([sys.executable, "-m", f"services.{service}", "--help"], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "--config" in out.stdout and "--connect" in out.stdout


@pytest.mark.parametrize("service", SERVICES)
def test_bad_value_fails_fast_naming_the_field(service: str) -> None:
    out = subprocess.run([sys.executable, "-m", f"services.{service}", "--log-level", "shouty"], capture_output=True, text=True,
                         cwd=REPO, timeout=120)
    assert out.returncode == 2 and "log_level:" in out.stderr


def test_splc_help_lists_the_commands() -> None:
    out = subprocess.run([sys.executable, "-m", "services.cli.main", "--help"], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert out.returncode == 0
    for cmd in ("up", "status", "recover", "replay", "bench"):
        assert cmd in out.stdout


@pytest.mark.parametrize("args, env, message", [
    (("dataset", "stats", "/no/such/dataset"), {}, "splc dataset: /no/such/dataset is not a dataset (no meta.json)"),
    (("up", "no-such-profile"), {}, "splc up: profile 'no-such-profile' not found (known: "),
    (("up", "{bad_bus}"), {}, "splc up: {bad_bus}: bus.bogus: unknown setting"),
    (("status",), {"SPLC_HUB": "not-an-endpoint"}, "splc status: SPLC_HUB: bus.hub: 'not-an-endpoint' is not a Zenoh endpoint"),
    (("collect", "--transitions", "0"), {}, "splc collect: --transitions must be >= 1"),
    (("label", "/no/such/dataset"), {}, "splc label: /no/such/dataset is not a dataset"),
    (("compare", "--algos", "ppo"), {}, "splc compare: algos (--algos): ['ppo'] not in"),
])
def test_an_error_of_ours_is_one_line_on_stderr_and_exit_code_2(args: tuple[str, ...], env: dict[str, str], message: str,
                                                                  tmp_path: Path) -> None:
    """Any SplcError escaping a command (a bad dataset path, profile, config field, environment): no traceback."""
    bad_bus = tmp_path / "bad.toml"
    bad_bus.write_text('[bus]\nbogus = 1\n[[service]]\nmodule = "recorder"\n')
    args = tuple(a.format(bad_bus=bad_bus) for a in args)
    out = subprocess.run([sys.executable, "-m", "services.cli.main", *args], capture_output=True, text=True, cwd=REPO,
                         timeout=120, env={**os.environ, **env})
    assert out.returncode == 2, out.stdout + out.stderr
    assert out.stderr.startswith(message.format(bad_bus=bad_bus)) and len(out.stderr.splitlines()) == 1, out.stderr


def test_bench_bus_quick_prints_the_figures(tmp_path: Path) -> None:
    import json

    out = subprocess.run([sys.executable, "-m", "services.cli.main", "bench", "bus", "--json", "--quick"],
                         capture_output=True, text=True, cwd=REPO, timeout=300)
    assert out.returncode == 0, out.stderr
    figures = json.loads(out.stdout.strip().splitlines()[-1])
    for key in ("rtt_p50_us", "rtt_p99_us", "small_msgs_per_s", "large_msgs_per_s", "recorder_msgs_per_s", "recorder_lost"):
        assert key in figures
    assert figures["recorder_lost"] == 0 and figures["small_received"] == 20_000


@pytest.mark.parametrize("target, keys", [
    ("reward", ("train_steps_per_s", "relabel_transitions_per_s")),
    ("train", ("iql_steps_per_s", "cql_steps_per_s", "td3bc_steps_per_s", "eval_episodes_per_s")),
])
def test_learning_benches_print_the_interface_keys(target: str, keys: tuple[str, ...]) -> None:
    """The keys outside checks read (issues #4 and #5), positive and finite."""
    import json
    import math

    out = subprocess.run([sys.executable, "-m", "services.cli.main", "bench", target, "--json", "--quick"],
                         capture_output=True, text=True, cwd=REPO, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    figures = json.loads(out.stdout.strip().splitlines()[-1])
    for key in keys:
        assert math.isfinite(figures[key]) and figures[key] > 0, key
    roof = figures["roofline"]  # what the speed target asks of this CPU (FLOPs per step, matmul rate)
    assert roof["gflop_per_step"] > 1.0 and roof["roofline_steps_per_s"] > 0
