"""The launcher's readiness wait: a job that ends cleanly before its health token is seen has not failed."""
from __future__ import annotations

import io
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.launcher.launcher import Child, Launcher
from services.launcher.profile import load_profile

pytestmark = pytest.mark.unit


def _launcher_with_a_child_exiting(code: int, tmp_path: Path) -> Launcher:
    p = tmp_path / "job.toml"
    p.write_text('[launcher]\nready_timeout_s = 10\n[[service]]\nmodule = "relabel"\n')
    launcher = Launcher(load_profile(str(p)), tmp_path / "run", out=io.StringIO())
    spec = launcher.profile.services[0]
    proc = subprocess.Popen([sys.executable, "-c", f"raise SystemExit({code})"])
    proc.wait(timeout=30)  # it is over before the launcher looks: its health token never reached anyone
    launcher.children[spec.name] = Child(spec, proc, time.monotonic())
    return launcher


def test_a_job_done_before_its_health_was_seen_counts_as_ready(tmp_path: Path) -> None:
    # On a fast host the HR relabelling (0.0 s of work) published its result and exited before the launcher
    # saw it healthy, and the whole compare failed with "relabel exited with 0 before it was ready".
    launcher = _launcher_with_a_child_exiting(0, tmp_path)
    assert launcher.wait_ready() and not launcher.failure


def test_a_service_that_fails_before_it_is_ready_is_still_a_failure(tmp_path: Path) -> None:
    launcher = _launcher_with_a_child_exiting(3, tmp_path)
    assert not launcher.wait_ready()
    assert launcher.failure.startswith("relabel exited with 3 before it was ready (could not join the bus")
