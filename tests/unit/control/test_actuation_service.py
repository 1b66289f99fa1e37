"""The actuation service's cycle without processes: conversion, governor wiring, publishing rules."""
from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest

from contracts import PolicyAction, StopCommand, VelocityCommand, keys
from services.actuation.service import ActuationConfig, ActuationService
from services.runtime import build_config
from tests.unit.control.test_policy_service import FakeBus, odom, peds

pytestmark = pytest.mark.unit
CMD = keys.stream("sim0", "cmd_vel")


def service(**cfg: Any) -> tuple[ActuationService, FakeBus]:
    bus = FakeBus()
    svc = ActuationService(build_config(ActuationConfig, cfg), bus)  # type: ignore[arg-type]
    svc.setup()
    return svc, bus


def action(a: tuple[float, float], kinematics: str = "holonomic") -> PolicyAction:
    return PolicyAction(stamp_ns=time.time_ns(), kinematics=kinematics, action=np.array(a), perception_stamp_ns=0,
                        policy="test")


def fresh(bus: FakeBus, a: PolicyAction, far: bool = True, perception: str = "peds/truth") -> None:
    bus.feed(keys.stream("sim0", "policy/action"), a)
    bus.feed(keys.stream("sim0", "odom"), odom())
    bus.feed(keys.stream("sim0", perception), peds(np.array([[5.0, 5.0]]) if far else np.array([[0.0, -3.5]])))


def sent(bus: FakeBus) -> list[VelocityCommand]:
    return bus.pubs[CMD].sent


def run_cycles(svc: ActuationService, bus: FakeBus, n: int, a: PolicyAction | None = None, **kw: Any) -> None:
    for _ in range(n):
        if a is not None:
            fresh(bus, a, **kw)
        svc.cycle()
        time.sleep(0.005)


def test_moves_within_limits_and_names_the_reason() -> None:
    svc, bus = service()
    run_cycles(svc, bus, 120, action((0.0, 1.0)))  # straight ahead for the robot facing +y
    cmds = sent(bus)
    assert cmds[-1].linear_x == pytest.approx(0.306) and cmds[-1].source == "actuation:ok"
    assert all(c.linear_x <= 0.306 and abs(c.angular_z) <= 1.9 and c.linear_y == 0.0 for c in cmds)


def test_stale_policy_stops_and_the_zeros_go_quiet_after_the_stop_pub_timeout() -> None:
    svc, bus = service(stop_pub_timeout_s=0.05)
    run_cycles(svc, bus, 30, action((0.0, 1.0)))
    svc._action = (svc._action[0], time.monotonic() - 1.0)  # type: ignore[index]
    twist, reason = svc.cycle()
    assert reason == "policy_timeout" and sent(bus)[-1].linear_x == 0.0 and sent(bus)[-1].source == "actuation:policy_timeout"
    n = len(sent(bus))
    time.sleep(0.1)
    svc.cycle()
    svc.cycle()
    assert len(sent(bus)) == n  # quiet


def test_always_publish_keeps_the_zeros_coming() -> None:
    svc, bus = service(stop_pub_timeout_s=0.0, always_publish=True)
    for _ in range(3):
        svc.cycle()
    assert len(sent(bus)) == 3 and all(c.linear_x == 0.0 and c.source == "actuation:policy_timeout" for c in sent(bus))


def test_stop_command_latches_until_released() -> None:
    svc, bus = service()
    run_cycles(svc, bus, 30, action((0.0, 1.0)))
    bus.feed(keys.stop("sim0"), StopCommand(stamp_ns=time.time_ns(), stop=True, reason="test"))
    assert svc._wake.is_set()  # the loop runs at once
    run_cycles(svc, bus, 5, action((0.0, 1.0)))
    assert all(c.linear_x == 0.0 and c.source == "actuation:stop_command" for c in sent(bus)[-5:])
    bus.feed(keys.stop("sim0"), StopCommand(stamp_ns=time.time_ns(), stop=False))
    run_cycles(svc, bus, 3, action((0.0, 1.0)))
    assert sent(bus)[-1].linear_x > 0 and sent(bus)[-1].source == "actuation:ok"
    assert svc.detail()["stop_commands"] == 1 and svc.detail()["stop_releases"] == 1


def test_start_stopped() -> None:
    svc, bus = service(start_stopped=True)
    run_cycles(svc, bus, 3, action((0.0, 1.0)))
    assert all(c.source == "actuation:stop_command" for c in sent(bus))


def test_pedestrian_inside_the_stop_radius_stops() -> None:
    svc, bus = service()
    run_cycles(svc, bus, 20, action((0.0, 1.0)))
    run_cycles(svc, bus, 1, action((0.0, 1.0)), far=False)  # 0.5 m centre distance: clearance -0.1 m
    assert sent(bus)[-1].linear_x == 0.0 and sent(bus)[-1].source == "actuation:stop_radius"


def test_old_perception_stamps_count_as_stale() -> None:
    svc, bus = service()
    fresh(bus, action((0.0, 1.0)))
    old = peds(np.zeros((0, 2)))
    object.__setattr__(old, "stamp_ns", time.time_ns() - 1_000_000_000)  # arrives now, measured 1 s ago
    bus.feed(keys.stream("sim0", "peds/truth"), old)
    assert svc.cycle()[1] == "perception_timeout"
    svc2, bus2 = service(perception_clock="receipt")
    fresh(bus2, action((0.0, 1.0)))
    bus2.feed(keys.stream("sim0", "peds/truth"), old)
    assert svc2.cycle()[1] == "ok"


def test_tracker_perception_uses_the_tracked_stream() -> None:
    svc, bus = service(perception="tracker")
    assert keys.stream("sim0", "peds/tracked") in bus.subs and keys.stream("sim0", "peds/truth") not in bus.subs


def test_out_of_range_and_unicycle_actions() -> None:
    svc, bus = service()
    run_cycles(svc, bus, 120, action((7.0, -9.0), "unicycle"))
    c = sent(bus)[-1]
    assert c.linear_x == pytest.approx(0.306) and c.angular_z == pytest.approx(-1.0)  # clipped to the policy box first
    d = svc.detail()
    assert d["policy_out_of_range"] == 120 and d["commands"] == 120 and d["out/ok"] >= 119


def test_holonomic_base() -> None:
    svc, bus = service(base="holonomic")
    run_cycles(svc, bus, 120, action((1.0, 0.0)))  # world +x for a robot facing +y: base -y
    c = sent(bus)[-1]
    assert c.linear_y == pytest.approx(-0.306) and abs(c.linear_x) < 1e-9 and c.angular_z == 0.0


def test_shutdown_sends_one_zero() -> None:
    svc, bus = service()
    run_cycles(svc, bus, 10, action((0.0, 1.0)))
    svc.teardown()
    assert sent(bus)[-1].linear_x == 0.0 and sent(bus)[-1].source == "actuation:shutdown"
    assert math.isfinite(svc.detail()["cycle_ms_p99"])
