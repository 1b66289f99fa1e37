"""The simulator in real time: odometry, scans, ground truth and goal out, commands in."""
from __future__ import annotations

import signal
import time
from typing import Callable

import numpy as np
import pytest

from adapters.bus import Bus, BusConfig
from contracts import EpisodeEvent, LaserScan, NavGoal, Odometry, Pedestrians, VelocityCommand, keys
from tests.conftest import start_service, wait_for, wait_healthy

pytestmark = pytest.mark.e2e


def test_realtime_sim_publishes_the_robot_streams_and_obeys_commands(open_bus: Callable[[], Bus], bus_config: BusConfig) -> None:
    bus = open_bus()
    got: dict[str, list[object]] = {"odom": [], "scan": [], "peds": [], "goal": [], "events": []}
    bus.subscribe(Odometry, keys.stream("sim0", "odom"), lambda r: got["odom"].append(r.msg))
    bus.subscribe(LaserScan, keys.stream("sim0", "scan"), lambda r: got["scan"].append(r.msg))
    bus.subscribe(Pedestrians, keys.stream("sim0", "peds/truth"), lambda r: got["peds"].append(r.msg))
    bus.subscribe(NavGoal, keys.stream("sim0", "goal"), lambda r: got["goal"].append(r.msg))
    bus.subscribe(EpisodeEvent, keys.stream("sim0", "episodes"), lambda r: got["events"].append(r.msg))
    proc = start_service("sim", bus_config, "--stepping", "realtime", "--realtime-speed", "2", "--seed-plan", "test")
    try:
        wait_healthy(bus, "sim", 60)
        wait_for(lambda: len(got["odom"]) > 5 and got["scan"] and got["goal"], 20, "robot streams")
        cmd = bus.publisher(VelocityCommand, keys.stream("sim0", "cmd_vel"))
        start_y = got["odom"][-1].y  # type: ignore[attr-defined]
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:  # holonomic robot heading +y: base x = world +y
            cmd.publish(VelocityCommand(stamp_ns=time.time_ns(), linear_x=0.8, linear_y=0.0, angular_z=0.0))
            time.sleep(0.05)
        moved = got["odom"][-1].y - start_y  # type: ignore[attr-defined]
        assert moved > 1.5, f"robot moved {moved:.2f} m in 2 s at 2x speed and 0.8 m/s"
        scan = got["scan"][-1]
        assert scan.ranges.shape == (360,) and np.isfinite(scan.ranges).sum() >= 6  # type: ignore[attr-defined]
        peds = got["peds"][-1]
        assert peds.position.shape == (6, 2) and peds.source == "truth"  # type: ignore[attr-defined]
        goal = got["goal"][-1]
        assert (goal.x, goal.y) == (0.0, 4.0)  # type: ignore[attr-defined]
        assert got["events"] and got["events"][0].event == "start" and got["events"][0].seed == 1000  # type: ignore[attr-defined]
        hz = len(got["odom"]) / (time.monotonic() - t0 + 2)
        assert 5 < hz < 40
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
