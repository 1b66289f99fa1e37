"""``splc up turtlebot-emulated``: the emulated TurtleBot 4 and the robot bridge as processes; the SPLC side as in simulation."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from adapters.bus import Bus, BusConfig
from contracts import LaserScan, NavGoal, Odometry, Pedestrians, ServiceStatus, VelocityCommand, keys
from tests.conftest import REPO, free_port, wait_for, wait_healthy

pytestmark = pytest.mark.e2e


@pytest.mark.parametrize("mapping, cmd_type", [("rmw_zenoh", "TwistStamped"), ("bridge", "Twist")])
def test_up_turtlebot_emulated_bridges_odom_scan_and_cmd_vel(tmp_path: Path, mapping: str, cmd_type: str) -> None:
    hub, ros = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    profile = tmp_path / "tb4.toml"  # the shipped profile, on ports of its own
    profile.write_text(f'extends = "turtlebot-emulated"\n[bus]\nhub = "{hub}"\n')
    sets = [f'emulator.ros_listen=["{ros}"]', f'robot.ros_connect=["{ros}"]',
            "actuation.start_stopped=true", "actuation.stop_pub_timeout_s=0"]  # the test commands the robot, not the robot path
    for svc in ("emulator", "robot"):
        sets += [f"{svc}.ros_mapping={mapping}", f"{svc}.cmd_vel_type={cmd_type}"]
    lines: list[str] = []
    up = subprocess.Popen([sys.executable, "-m", "services.cli.main", "up", str(profile), "--run-dir", str(tmp_path / "run"),
                           *[a for s in sets for a in ("--set", s)]],
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"},
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    threading.Thread(target=lambda: lines.extend(l.rstrip() for l in up.stdout), daemon=True).start()  # type: ignore[union-attr]
    bus = Bus.open(BusConfig(hub=hub))
    try:
        got: dict[str, list[object]] = {"odom": [], "scan": [], "peds": [], "goal": []}
        bus.subscribe(Odometry, keys.stream("tb4", "odom"), lambda r: got["odom"].append(r.msg))
        bus.subscribe(LaserScan, keys.stream("tb4", "scan"), lambda r: got["scan"].append(r.msg))
        bus.subscribe(Pedestrians, keys.stream("tb4", "peds/truth"), lambda r: got["peds"].append(r.msg))
        bus.subscribe(NavGoal, keys.stream("tb4", "goal"), lambda r: got["goal"].append(r.msg))
        wait_for(lambda: any("all 5 services healthy" in l for l in lines) or up.poll() is not None, 90, "splc up ready")
        assert up.poll() is None, "\n".join(lines)
        wait_healthy(bus, "robot", 10)
        wait_for(lambda: len(got["odom"]) > 5 and len(got["scan"]) > 1 and got["peds"] and got["goal"], 15, "SPLC streams")
        scan = got["scan"][-1]
        assert scan.ranges.shape == (360,) and np.isfinite(scan.ranges).sum() >= 4  # type: ignore[attr-defined]
        assert got["peds"][-1].position.shape == (6, 2)  # type: ignore[attr-defined]
        assert (got["goal"][-1].x, got["goal"][-1].y) == (8.0, 0.0)  # type: ignore[attr-defined]
        start = got["odom"][-1]
        assert (start.x, start.vx) == (0.0, 0.0)  # type: ignore[attr-defined]
        cmd = bus.publisher(VelocityCommand, keys.stream("tb4", "cmd_vel"))
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.5:
            cmd.publish(VelocityCommand(stamp_ns=time.time_ns(), linear_x=0.5, linear_y=0.0, angular_z=0.0, source="test"))
            time.sleep(0.05)
        moving = got["odom"][-1]
        assert 0.25 < moving.x < 0.306 * 1.5 and moving.vx == pytest.approx(0.306)  # type: ignore[attr-defined]
        # the robot bridge's command deadline (0.3 s) zeroes the base before the base's own timeout (0.5 s)
        wait_for(lambda: got["odom"][-1].vx == 0.0, 3, "the command deadline to stop the robot")  # type: ignore[attr-defined]
        emu, robot = (ServiceStatus.decode(bus.query(keys.service_query(name, "status"), timeout_s=2.0)[0][1]).detail
                      for name in ("emulator", "robot"))
        assert emu["cmd_received"] >= 20 and emu["cmd_rejected"] == 0
        assert robot["commands"] >= 20 and robot["decode_errors/scan"] == 0 and robot["received/odom"] > 20
        assert robot["cmd_timeouts"] == 1
    finally:
        bus.close()
        up.send_signal(signal.SIGINT)
        code = up.wait(timeout=60)
    assert code == 0, "\n".join(lines)
    wait_for(lambda: all(any(f"{n} stopped (exit 0)" in l for l in lines) for n in ("emulator", "robot", "actuation")), 5,
             "clean exits")
