"""``splc up turtlebot-emulated``: the whole robot path against the emulated TurtleBot 4.

emulator (ROS 2 over Zenoh) -> robot bridge -> leg tracker -> policy (goal
heuristic on tracked pedestrians) -> actuation -> splc/tb4/cmd_vel -> robot
bridge -> /cmd_vel (CDR over Zenoh) -> emulator. The test only watches: it
publishes nothing, so every command the emulated base executes came through
the actuation service. Loopback only (the profile's embedded mesh on a hub
port of its own, the emulator's router on another; multicast scouting off).
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from adapters.bus import Bus, BusConfig
from contracts import NavGoal, Odometry, Pedestrians, PolicyAction, Qos, ServiceStatus, VelocityCommand, keys
from services.bench.watchdog_bench import Limits, audit_commands, reason_of
from tests.conftest import REPO, free_port, wait_for

pytestmark = pytest.mark.e2e
SERVICES = ("emulator", "robot", "leg_tracker", "policy", "actuation")


def _status(bus: Bus, name: str) -> dict[str, float]:
    replies = bus.query(keys.service_query(name, "status"), timeout_s=3.0)
    assert replies, f"no status from {name}"
    return ServiceStatus.decode(replies[0][1]).detail


@pytest.mark.parametrize("mapping, cmd_type", [("rmw_zenoh", "TwistStamped"), ("bridge", "Twist")])
def test_up_turtlebot_emulated_drives_the_robot_toward_its_goal_on_tracked_pedestrians(tmp_path: Path, mapping: str,
                                                                                       cmd_type: str) -> None:
    hub, ros = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    profile = tmp_path / "tb4.toml"  # the shipped profile, on ports of its own
    profile.write_text(f'extends = "turtlebot-emulated"\n[bus]\nhub = "{hub}"\n')
    sets = [f'emulator.ros_listen=["{ros}"]', f'robot.ros_connect=["{ros}"]']
    for svc in ("emulator", "robot"):
        sets += [f"{svc}.ros_mapping={mapping}", f"{svc}.cmd_vel_type={cmd_type}"]
    lines: list[str] = []
    up = subprocess.Popen([sys.executable, "-m", "services.cli.main", "up", str(profile), "--run-dir", str(tmp_path / "run"),
                           *[a for s in sets for a in ("--set", s)]],
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"},
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    threading.Thread(target=lambda: lines.extend(l.rstrip() for l in up.stdout), daemon=True).start()  # type: ignore[union-attr]
    bus = Bus.open(BusConfig(hub=hub))
    odom: list[Odometry] = []
    goals: list[NavGoal] = []
    tracked: list[Pedestrians] = []
    actions: list[PolicyAction] = []
    cmds: list[VelocityCommand] = []
    try:
        bus.subscribe(Odometry, keys.stream("tb4", "odom"), lambda r: odom.append(r.msg))
        bus.subscribe(NavGoal, keys.stream("tb4", "goal"), lambda r: goals.append(r.msg))
        bus.subscribe(Pedestrians, keys.stream("tb4", "peds/tracked"), lambda r: tracked.append(r.msg), qos=Qos.LOSSLESS)
        bus.subscribe(PolicyAction, keys.stream("tb4", "policy/action"), lambda r: actions.append(r.msg), qos=Qos.LOSSLESS)
        bus.subscribe(VelocityCommand, keys.stream("tb4", "cmd_vel"), lambda r: cmds.append(r.msg), qos=Qos.LOSSLESS)
        wait_for(lambda: any(f"all {len(SERVICES)} services healthy" in l for l in lines) or up.poll() is not None, 120,
                 "splc up ready")
        assert up.poll() is None, "\n".join(lines)
        wait_for(lambda: bool(odom and goals), 15, "odometry and the goal")
        goal = goals[-1]
        assert (goal.x, goal.y) == (8.0, 0.0)

        def to_goal() -> float:
            return math.hypot(goal.x - odom[-1].x, goal.y - odom[-1].y)

        d0 = to_goal()
        assert d0 > 7.0, f"the robot was {d0:.2f} m from its goal at the start"
        # 0.306 m/s at most: 1.5 m takes >= 5 s, the rest is slack for pedestrians inside the stop radius
        wait_for(lambda: to_goal() < d0 - 1.5, 35, f"the robot to close 1.5 m of the {d0:.1f} m to its goal")
        d1 = to_goal()

        assert tracked and all(m.source == "tracker" and m.frame_id == "odom" for m in tracked)
        assert len(tracked) >= 10  # one per 5.5 Hz scan
        assert all(a.kinematics == "unicycle" and a.policy == "goal" for a in actions)
        assert {a.perception_stamp_ns for a in actions} <= {m.stamp_ns for m in tracked} | {0}
        driving = [c for c in cmds if reason_of(c) == "ok" and c.linear_x > 0.2]
        assert driving and all(c.source.startswith("actuation:") for c in cmds)
        audit = audit_commands(cmds, Limits())
        assert audit["commands"] > 100
        assert audit["non_finite"] == audit["over_speed"] == audit["over_accel"] == audit["lateral"] == audit["reverse"] == 0
        assert max(o.vx for o in odom) <= 0.306 + 1e-9

        emu, robot, tracker, policy, act = (_status(bus, n) for n in SERVICES)
        assert emu["cmd_received"] > 100 and emu["cmd_rejected"] == 0 and emu["cmd_decode_errors"] == 0
        assert robot["bridge_commands"] > 100 and robot["decode_errors/scan"] == 0
        assert tracker["scans"] >= 10
        assert policy["published"] > 20 and policy["perception_ticks"] > 5 and policy["checkpoint"] == 0.0
        assert act["published"] > 100
        print(f"closed {d0 - d1:.2f} m of {d0:.2f} m; {len(tracked)} tracked messages "
              f"({sum(len(m.ids) > 0 for m in tracked)} with tracks), {len(cmds)} commands")
    finally:
        bus.close()
        up.send_signal(signal.SIGINT)
        code = up.wait(timeout=60)
    assert code == 0, "\n".join(lines)
    wait_for(lambda: all(any(f"{n} stopped (exit 0)" in l for l in lines) for n in SERVICES), 5, "clean exits")
