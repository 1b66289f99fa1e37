"""The on-robot control path as processes: realtime sim + policy (goal heuristic) + actuation.

The test itself is the perception source (it publishes ``peds/tracked``), so
it can cut perception and put a pedestrian next to the robot; the policy and
the actuation service both use that stream. One set of processes serves the
whole module; a test that kills the policy restarts it. A few trials each
here; ``services.bench.watchdog_bench`` runs the 100-trial version.
"""
from __future__ import annotations

import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np
import pytest

from adapters.bus import Bus, BusConfig
from contracts import Odometry, Pedestrians, PolicyAction, ServiceStatus, StopCommand, keys
from services.bench.watchdog_bench import Limits, Monitor, audit_commands, reason_of
from tests.conftest import free_port, start_service, wait_for, wait_healthy

pytestmark = pytest.mark.e2e
ROBOT = "sim0"
LIMIT_S = 0.3


@dataclass
class Rig:
    bus: Bus
    cfg: BusConfig
    mon: Monitor
    procs: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    odom: list[Odometry] = field(default_factory=list)
    feeding: threading.Event = field(default_factory=threading.Event)
    peds_near: Callable[[Odometry], np.ndarray] | None = None
    last_peds_pub: float = 0.0
    done: threading.Event = field(default_factory=threading.Event)

    def start_policy(self) -> None:
        self.procs["policy"] = start_service("policy", self.cfg, "--perception", "tracker")

    def feed(self) -> None:
        """Publish pedestrians at 10 Hz while ``feeding`` is set: a far one, or ``peds_near(odom)``."""
        pub = self.bus.publisher(Pedestrians, keys.stream(ROBOT, "peds/tracked"))
        while not self.done.is_set():
            if self.feeding.is_set() and self.odom:
                pos = np.array([[20.0, 20.0]]) if self.peds_near is None else self.peds_near(self.odom[-1])
                n = len(pos)
                pub.publish(Pedestrians(stamp_ns=time.time_ns(), frame_id="odom", source="tracker",
                                        ids=np.arange(n, dtype=np.int32), position=pos, velocity=np.zeros((n, 2)),
                                        covariance=np.zeros((n, 4, 4), dtype=np.float32),
                                        radius=np.full(n, 0.3, dtype=np.float32)))
                self.last_peds_pub = time.monotonic()
            time.sleep(0.1)

    def wait_moving(self, timeout_s: float = 30.0) -> None:
        wait_for(self.mon.moving, timeout_s, "the robot to drive")

    def zero_after(self, t: float, timeout_s: float = 2.0) -> tuple[float, str]:
        wait_for(lambda: self.mon.first_zero_after(t) is not None, timeout_s, "a zero command")
        got = self.mon.first_zero_after(t)
        assert got is not None
        return got[0], reason_of(got[1])


@pytest.fixture(scope="module")
def rig() -> Iterator[Rig]:
    cfg = BusConfig(hub=f"tcp/127.0.0.1:{free_port()}")
    bus = Bus.open(cfg)
    r = Rig(bus, cfg, Monitor(bus, ROBOT, "peds/tracked"))
    bus.subscribe(Odometry, keys.stream(ROBOT, "odom"), lambda m: r.odom.append(m.msg))
    r.procs["sim"] = start_service("sim", cfg, "--stepping", "realtime", "--kinematics", "unicycle", "--seed-plan", "test")
    r.procs["actuation"] = start_service("actuation", cfg, "--perception", "tracker")
    r.start_policy()
    feeder = threading.Thread(target=r.feed, daemon=True)
    feeder.start()
    r.feeding.set()
    try:
        wait_healthy(bus, "sim", 120)
        wait_healthy(bus, "actuation", 30)
        wait_healthy(bus, "policy", 30)
        yield r
    finally:
        r.done.set()
        for p in r.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in r.procs.values():
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
        bus.close()


def test_robot_drives_toward_the_goal_within_the_limits(rig: Rig) -> None:
    rig.wait_moving()
    o0 = rig.odom[-1]
    time.sleep(2.0)
    o1 = rig.odom[-1]
    assert o1.y - o0.y > 0.4, f"moved {o1.y - o0.y:.2f} m toward the goal (0, 4) in 2 s"  # 0.306 m/s at most
    assert max(o.vx for o in rig.odom) <= 0.306 + 1e-9
    cmds = rig.mon.commands()
    assert any(reason_of(c) == "ok" and c.linear_x == 0.306 for c in cmds)  # policy 1 m/s -> the TurtleBot's top speed
    audit = audit_commands(cmds, Limits())
    assert audit["commands"] > 50 and audit["non_finite"] == audit["over_speed"] == audit["over_accel"] == 0


def test_killing_the_policy_commands_zero_within_300_ms(rig: Rig) -> None:
    for trial in range(3):
        rig.wait_moving()
        time.sleep(0.05 * trial)
        t_kill = time.monotonic()
        rig.procs["policy"].kill()
        rig.procs["policy"].wait(timeout=10)
        t_zero, reason = rig.zero_after(t_kill)
        last_output = rig.mon.last_before("actions", t_zero)
        assert last_output is not None and reason == "policy_timeout"
        assert t_zero - last_output < LIMIT_S, f"trial {trial}: {1e3 * (t_zero - last_output):.0f} ms after the last action"
        assert t_zero - t_kill < LIMIT_S
        rig.start_policy()


def test_cutting_perception_commands_zero_within_300_ms(rig: Rig) -> None:
    for trial in range(2):
        rig.wait_moving()
        rig.feeding.clear()
        time.sleep(0.15)  # the feeder has published its last message
        last = rig.last_peds_pub
        t_zero, reason = rig.zero_after(last)
        assert reason == "perception_timeout"
        assert t_zero - last < LIMIT_S, f"trial {trial}: {1e3 * (t_zero - last):.0f} ms after the last pedestrians"
        if trial == 1:  # zeros repeat for stop_pub_timeout_s (1 s), then the service goes quiet (Nav2 behaviour)
            time.sleep(1.4)
            zeros = [rx for rx, c in rig.mon.cmds if rx >= t_zero]
            # 50 Hz ticks, plus one action-triggered zero per policy action still arriving (the policy publishes
            # for max_input_age_s = 0.5 s after its last pedestrians)
            late_actions = sum(1 for rx in list(rig.mon.actions) if t_zero <= rx <= zeros[-1])
            assert 40 <= len(zeros) <= 55 + late_actions and zeros[-1] - t_zero < 1.1
        rig.feeding.set()


def test_a_stop_command_wins_until_released(rig: Rig) -> None:
    rig.wait_moving()
    stop = rig.bus.publisher(StopCommand, keys.stop(ROBOT))
    t = time.monotonic()
    stop.publish(StopCommand(stamp_ns=time.time_ns(), stop=True, reason="test"))
    t_zero, reason = rig.zero_after(t)
    assert reason == "stop_command" and t_zero - t < 0.1  # handled at once, not at the next timeout
    actions_before = len(rig.mon.actions)
    time.sleep(0.8)
    assert len(rig.mon.actions) - actions_before >= 5  # the policy keeps asking to drive ...
    after = [c for rx, c in rig.mon.cmds if rx > t_zero]
    assert after and all(c.linear_x == 0.0 and reason_of(c) == "stop_command" for c in after)  # ... and loses
    stop.publish(StopCommand(stamp_ns=time.time_ns(), stop=False, reason="test done"))
    rig.wait_moving(5.0)


def test_a_pedestrian_inside_the_stop_radius_stops_the_robot(rig: Rig) -> None:
    rig.wait_moving()
    rig.peds_near = lambda o: np.array([[o.x + 0.65, o.y]])  # centre 0.65 m away: clearance 0.05 m < 0.15 m
    t = time.monotonic()
    t_zero, reason = rig.zero_after(t)
    assert reason == "stop_radius" and t_zero - t < 0.25  # the next pedestrian message (10 Hz) plus a cycle
    time.sleep(0.3)
    assert all(c.linear_x == 0.0 for rx, c in rig.mon.cmds if rx > t_zero)
    rig.peds_near = lambda o: np.array([[o.x + 1.0, o.y]])  # 0.4 m clearance: clear again
    rig.wait_moving(5.0)
    rig.peds_near = None


def test_a_flood_of_actions_gets_the_base_a_bounded_command_rate(rig: Rig) -> None:
    rig.wait_moving()
    pub = rig.bus.publisher(PolicyAction, keys.stream(ROBOT, PolicyAction.STREAM))
    t0, n = time.monotonic(), 0
    while time.monotonic() - t0 < 1.0:  # a hostile publisher as fast as this thread goes (~1 kHz), sign flips
        n += 1
        pub.publish(PolicyAction(stamp_ns=time.time_ns(), kinematics="unicycle",
                                 action=np.array((1.0, 1.0) if n % 2 else (0.0, -1.0)), action_high=np.array([1.0, 1.0]),
                                 perception_stamp_ns=0,
                                 policy="flood"))
        time.sleep(0.001)
    t1 = time.monotonic()
    time.sleep(0.3)
    flood = [c for rx, c in list(rig.mon.cmds) if t0 <= rx <= t1]
    assert len(flood) > 10
    span_s = (flood[-1].stamp_ns - flood[0].stamp_ns) / 1e9
    assert len(flood) <= span_s * (50 + 100) + 2, (len(flood), span_s)  # control_hz + 1 / action_min_interval_s
    replies = rig.bus.query(keys.service_query("actuation", "status"), timeout_s=3.0)
    assert replies
    detail = ServiceStatus.decode(replies[0][1]).detail
    assert detail["actions_coalesced"] > 0 and detail["actions_rate_limited"] > 0 and detail["cycles/action"] > 0
    assert detail["max_command_rate_hz"] == 150.0
    audit = audit_commands(flood, Limits())
    assert audit["over_accel"] == audit["over_angular_accel"] == audit["over_speed"] == 0, audit
    rig.wait_moving(10.0)  # the policy drives again


def test_no_command_was_ever_non_finite_or_over_a_limit(rig: Rig) -> None:
    audit = audit_commands(rig.mon.commands(), Limits())
    bad = {k: v for k, v in audit.items()
           if k in ("non_finite", "over_speed", "over_angular", "lateral", "reverse", "over_accel", "over_angular_accel")
           and v}
    assert not bad, audit
    assert audit["safety_stop_steps"] >= 5  # the stops above were immediate steps to zero
