"""``splc up``: start, health, status, restart policy, failure reports, clean Ctrl-C."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.conftest import REPO, free_port, wait_for

pytestmark = pytest.mark.e2e


class Up:
    """``splc up`` in a subprocess, with its output collected line by line."""

    def __init__(self, profile: Path, tmp: Path) -> None:
        self.lines: list[str] = []
        self.proc = subprocess.Popen([sys.executable, "-m", "services.cli.main", "up", str(profile), "--run-dir", str(tmp / "run")],
                                     cwd=tmp, env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"},
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def saw(self, text: str) -> bool:
        return any(text in line for line in self.lines)

    def wait_line(self, text: str, timeout_s: float = 60) -> None:
        wait_for(lambda: self.saw(text) or self.proc.poll() is not None and self.saw(text), timeout_s, repr(text))


def write_profile(tmp: Path, hub: str, body: str) -> Path:
    p = tmp / "test.toml"
    p.write_text(f'description = "test"\n[bus]\nhub = "{hub}"\n[launcher]\nready_timeout_s = 60\nmax_restarts = 2\n'
                 f"restart_backoff_s = 0.1\n{body}")
    return p


RECORDER = '[[service]]\nmodule = "recorder"\nrestart = "on-failure"\n[service.config]\nkeys = ["splc/x/**"]\nout_dir = "rec"\n'


def status_json(hub: str) -> dict[str, object]:
    out = subprocess.run([sys.executable, "-m", "services.cli.main", "status", "--json", "--hub", hub],
                         capture_output=True, text=True, cwd=REPO, timeout=60, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_up_status_restart_and_clean_stop(tmp_path: Path) -> None:
    hub = f"tcp/127.0.0.1:{free_port()}"
    up = Up(write_profile(tmp_path, hub, RECORDER + RECORDER.replace('module = "recorder"', 'module = "recorder"\nname = "rec2"')), tmp_path)
    up.wait_line("all 2 services healthy")
    rows = {r["service"]: r for r in status_json(hub)["services"]}  # type: ignore[index]
    assert set(rows) == {"recorder", "rec2"} and rows["recorder"]["state"] == "ready"
    assert up.saw("recorder | ") and up.saw("rec2 | ")  # logs streamed with a prefix
    pid = int(rows["rec2"]["pid"])  # type: ignore[arg-type]
    os.kill(pid, signal.SIGKILL)
    up.wait_line("rec2 exited with -9; restart 1/2")
    wait_for(lambda: any(r["service"] == "rec2" and r.get("pid") != pid for r in status_json(hub)["services"]), 60, "rec2 back")  # type: ignore[index, union-attr]
    up.proc.send_signal(signal.SIGINT)
    assert up.proc.wait(timeout=60) == 0
    assert up.saw("received SIGINT") and up.saw("recorder stopped (exit 0)") and up.saw("rec2 stopped (exit 0)")
    assert (tmp_path / "run" / "config" / "recorder.json").exists() and (tmp_path / "run" / "logs" / "rec2.log").exists()


def test_a_second_run_of_the_same_services_on_one_bus_is_refused(tmp_path: Path) -> None:
    """Its services' health tokens would pass for the first run's (and a job would take the other's result)."""
    hub = f"tcp/127.0.0.1:{free_port()}"
    profile = write_profile(tmp_path, hub, RECORDER)
    first = Up(profile, tmp_path)
    first.wait_line("all 1 services healthy")
    (tmp_path / "second").mkdir()
    second = subprocess.run([sys.executable, "-m", "services.cli.main", "up", str(profile), "--run-dir", str(tmp_path / "second" / "run")],
                            cwd=tmp_path / "second", env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True, text=True,
                            timeout=120)
    assert second.returncode == 1, second.stdout[-2000:] + second.stderr[-2000:]
    said = [line for line in second.stdout.splitlines() if "already running" in line]
    assert len(said) == 1 and "recorder already running on this bus" in said[0] and "SPLC_HUB" in said[0]
    assert "started recorder" not in second.stdout  # nothing was started
    first.proc.send_signal(signal.SIGINT)
    assert first.proc.wait(timeout=60) == 0


def test_a_service_with_a_bad_config_is_reported(tmp_path: Path) -> None:
    hub = f"tcp/127.0.0.1:{free_port()}"
    up = Up(write_profile(tmp_path, hub, RECORDER + "flush_s = 5\n"), tmp_path)
    assert up.proc.wait(timeout=90) == 1
    assert up.saw("flush_s: must be <= 1.0")
    assert up.saw("(invalid configuration)")


def test_a_job_that_exits_stops_the_profile(tmp_path: Path) -> None:
    hub = f"tcp/127.0.0.1:{free_port()}"
    job = ('[[service]]\nmodule = "recorder"\nname = "job"\nexit = "stop-all"\nargs = ["--rotate-s", "0"]\n'
           '[service.config]\nkeys = ["splc/y/**"]\nout_dir = "rec"\n')
    up = Up(write_profile(tmp_path, hub, RECORDER + job), tmp_path)
    up.wait_line("all 2 services healthy")
    rows = {r["service"]: r for r in status_json(hub)["services"]}  # type: ignore[index]
    os.kill(int(rows["job"]["pid"]), signal.SIGTERM)  # type: ignore[arg-type]
    assert up.proc.wait(timeout=60) == 0
    assert up.saw("job is the profile's job: stopping the others") and up.saw("recorder stopped (exit 0)")
