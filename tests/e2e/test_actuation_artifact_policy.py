"""A trained checkpoint fetched over the bus as an artifact, driving the actuation service.

The test is the robot: it publishes odometry, goal and ground-truth
pedestrians for ``art0`` and serves a small (untrained) IQL checkpoint with
``ArtifactServer``; the policy process gets ``policy = artifact:<sha256>``.
"""
from __future__ import annotations

import math
import signal
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from adapters.artifacts import ArtifactCache, ArtifactServer
from adapters.bus import Bus, BusConfig
from contracts import NavGoal, Odometry, Pedestrians, PolicyAction, VelocityCommand, keys
from services.bench.watchdog_bench import Limits, audit_commands, reason_of
from tests.conftest import start_service, wait_for, wait_healthy

pytestmark = pytest.mark.e2e
ROBOT = "art0"


def test_policy_from_an_artifact_drives_through_the_actuation_service(open_bus: Callable[[], Bus], bus_config: BusConfig,
                                                                       tmp_path: Path) -> None:
    from adapters.learning.offline_rl.checkpoint import save_checkpoint
    from adapters.learning.offline_rl.config import IQLConfig
    from adapters.learning.offline_rl.registry import make_agent

    ckpt = save_checkpoint(tmp_path / "tiny.pt",
                           make_agent("iql", IQLConfig(kinematics="unicycle", hidden=32, enc_width=32, enc_ffn=64)))
    bus = open_bus()
    ann = ArtifactServer(bus, "test-trainer", ArtifactCache(tmp_path / "served")).offer(ckpt, "policy")
    actions: list[PolicyAction] = []
    cmds: list[VelocityCommand] = []
    bus.subscribe(PolicyAction, keys.stream(ROBOT, PolicyAction.STREAM), lambda r: actions.append(r.msg))
    bus.subscribe(VelocityCommand, keys.stream(ROBOT, VelocityCommand.STREAM), lambda r: cmds.append(r.msg))
    done = threading.Event()

    def robot() -> None:
        odom = bus.publisher(Odometry, keys.stream(ROBOT, "odom"))
        goal = bus.publisher(NavGoal, keys.stream(ROBOT, "goal"))
        peds = bus.publisher(Pedestrians, keys.stream(ROBOT, "peds/truth"))
        while not done.is_set():
            ns = time.time_ns()
            odom.publish(Odometry(stamp_ns=ns, frame_id="odom", x=0.0, y=-4.0, yaw=math.pi / 2, vx=0.0, vy=0.0, wz=0.0))
            goal.publish(NavGoal(stamp_ns=ns, frame_id="odom", x=0.0, y=4.0, tolerance=0.3, episode=0))
            peds.publish(Pedestrians(stamp_ns=ns, frame_id="odom", source="truth", ids=np.arange(2, dtype=np.int32),
                                     position=np.array([[2.0, 0.0], [-3.0, 1.0]]), velocity=np.zeros((2, 2)),
                                     covariance=np.zeros((2, 4, 4), dtype=np.float32),
                                     radius=np.full(2, 0.3, dtype=np.float32)))
            time.sleep(0.05)

    threading.Thread(target=robot, daemon=True).start()
    procs = [start_service("policy", bus_config, "--robot", ROBOT, "--policy", f"artifact:{ann.sha256}",
                           "--artifact-cache", str(tmp_path / "fetched")),
             start_service("actuation", bus_config, "--robot", ROBOT, "--always-publish", "true")]
    try:
        wait_healthy(bus, "policy", 60)
        wait_healthy(bus, "actuation", 30)
        wait_for(lambda: len(actions) >= 5 and len(cmds) >= 20, 20, "policy actions and commands")
        assert (tmp_path / "fetched").exists()
        a = actions[-1]
        assert a.policy == f"artifact:{ann.sha256[:12]}" and a.kinematics == "unicycle" and np.isfinite(a.action).all()
        assert {reason_of(c) for c in cmds[-5:]} == {"ok"}
        audit = audit_commands(cmds, Limits())
        assert audit["non_finite"] == audit["over_speed"] == audit["over_angular"] == audit["over_accel"] == 0
    finally:
        done.set()
        for p in procs:
            p.send_signal(signal.SIGTERM)
        codes = [p.wait(timeout=30) for p in procs]
    assert codes == [0, 0]
