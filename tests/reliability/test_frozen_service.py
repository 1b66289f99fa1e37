"""Issue 15, point 9: a frozen service (SIGSTOP) loses its health token within the robot profiles' 1 s lease;
the launcher stops the robot first, kills the frozen process and restarts it."""
from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path
from typing import Callable

import pytest

from adapters.bus import Bus, BusConfig
from contracts import StopCommand, keys
from tests.conftest import free_port, wait_for
from tests.e2e.test_launcher import Up

pytestmark = pytest.mark.reliability

LEASE = 'overrides = ["transport/link/tx/lease:1000", "transport/link/tx/keep_alive:4"]'


def test_a_frozen_actuation_stops_the_robot_and_is_restarted(tmp_path: Path) -> None:
    hub = f"tcp/127.0.0.1:{free_port()}"
    profile = tmp_path / "frozen.toml"
    profile.write_text(f'description = "test"\n[bus]\nhub = "{hub}"\n{LEASE}\n[launcher]\nready_timeout_s = 60\n'
                       'max_restarts = 2\nrestart_backoff_s = 0.1\n'
                       '[[service]]\nmodule = "actuation"\nrestart = "on-failure"\n[service.config]\nrobot = "r9"\n')
    up = Up(profile, tmp_path)
    bus = Bus.open(BusConfig(hub=hub, overrides=(LEASE.split('"')[1], LEASE.split('"')[3])))
    stops: list[tuple[float, StopCommand]] = []
    try:
        bus.subscribe(StopCommand, keys.stop("r9"), lambda r: stops.append((time.monotonic(), r.msg)))
        up.wait_line("all 1 services healthy")
        (pid,) = [int(m.group(1)) for line in up.lines if (m := re.search(r"started actuation .*pid (\d+)", line))]
        frozen_at = time.monotonic()
        os.kill(pid, signal.SIGSTOP)
        wait_for(lambda: bool(stops), 10, "the launcher's stop command")
        stop_s = stops[0][0] - frozen_at
        print(f"robot stopped by the launcher {stop_s * 1000:.0f} ms after the freeze (lease 1 s, grace 0.5 s)")
        assert stops[0][1].stop and "actuation froze" in stops[0][1].reason
        assert stop_s < 3.0
        up.wait_line("actuation: killing it", 10)
        up.wait_line("actuation exited with -9; restart 1/2", 10)
        wait_for(lambda: keys.health("actuation") in bus.tokens(keys.HEALTH_ALL, 0.5), 30, "the restarted actuation's token")
        assert up.saw("the stop holds until released")
    finally:
        bus.close()
        up.proc.send_signal(signal.SIGINT)
        assert up.proc.wait(timeout=60) == 0
