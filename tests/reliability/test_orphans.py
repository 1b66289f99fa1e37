"""A launcher killed outright takes its services with it (issue 15, point 9: ``launcher_kill_orphans`` 0).

Its services run in sessions of their own (so a Ctrl-C meant for ``splc up`` reaches only the launcher, which
stops them in order); the kernel's parent-death signal (``PR_SET_PDEATHSIG``, set before each service runs)
asks them to stop when the launcher is gone, ``kill -9`` included, and a service whose clean stop hangs (the
simulator waiting for a subscriber that will never come, as this test first found) is ended by the kernel's
alarm ``STOP_GRACE_S`` later. The same holds for a Ray worker lost with its node.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.bench.faults_bench import alive
from services.runtime.service import STOP_GRACE_S
from tests.conftest import REPO

pytestmark = pytest.mark.reliability


def test_a_sigkilled_splc_up_leaves_no_service_running(tmp_path: Path) -> None:
    profile = tmp_path / "two.toml"
    profile.write_text('[[service]]\nmodule = "recorder"\n[service.config]\nkeys = ["splc/**"]\n'
                       f'out_dir = "{tmp_path / "rec"}"\n'
                       '[[service]]\nmodule = "sim"\n')
    cmd = [sys.executable, "-m", "services.cli.main", "up", str(profile), "--run-dir", str(tmp_path / "run")]
    up = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"})
    pids: dict[str, int] = {}
    ready: set[int] = set()
    assert up.stdout is not None
    deadline = time.monotonic() + 120
    try:
        for line in up.stdout:
            m = re.search(r"started (\w+) \(python -m services\.\w+, pid (\d+)\)", line)
            if m:
                pids[m.group(1)] = int(m.group(2))
            r = re.search(r"ready \(pid (\d+)\)", line)
            if r:
                ready.add(int(r.group(1)))
            if len(pids) == 2 and ready >= set(pids.values()):
                break
            assert time.monotonic() < deadline, "splc up did not come up"
        assert set(pids) == {"recorder", "sim"} and all(alive(p) for p in pids.values())
        up.send_signal(signal.SIGKILL)
        up.wait(timeout=10)
        deadline = time.monotonic() + STOP_GRACE_S + 5
        while any(alive(p) for p in pids.values()) and time.monotonic() < deadline:
            time.sleep(0.1)
        orphans = {name: pid for name, pid in pids.items() if alive(pid)}
    finally:
        for pid in pids.values():
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
        if up.poll() is None:
            up.kill()
    assert not orphans, f"left running after kill -9 of splc up: {orphans}"
