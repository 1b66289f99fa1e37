"""The actuation service's cycle without processes: conversion, governor wiring, publishing rules."""
from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
import pytest

from contracts import PolicyAction, StopCommand, VelocityCommand, keys
from services.actuation.service import ActuationConfig, ActuationService
from services.runtime import build_config
from splc_domain.control.twist import standard_action_high
from tests.unit.control.test_policy_service import FakeBus, odom, peds

pytestmark = pytest.mark.unit
CMD = keys.stream("sim0", "cmd_vel")


def service(**cfg: Any) -> tuple[ActuationService, FakeBus]:
    bus = FakeBus()
    svc = ActuationService(build_config(ActuationConfig, cfg), bus)  # type: ignore[arg-type]
    svc.setup()
    return svc, bus


def action(a: tuple[float, float], kinematics: str = "holonomic", high: tuple[float, float] | None = None) -> PolicyAction:
    return PolicyAction(stamp_ns=time.time_ns(), kinematics=kinematics, action=np.array(a),
                        action_high=np.array(high or standard_action_high(kinematics)), perception_stamp_ns=0, policy="test")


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


def test_the_policys_own_box_sets_the_scale() -> None:
    # A reference-world policy's 1 m/s and a TurtleBot 4 policy's 0.306 m/s both mean the base's top speed;
    # half of either is half of it. The TurtleBot 4 policy's 1.9 rad/s turn reaches the base unscaled.
    for high, v in (((1.0, 1.0), 0.5), ((0.306, 1.9), 0.153)):
        svc, bus = service()
        run_cycles(svc, bus, 120, action((v, 0.0), "unicycle", high))
        assert sent(bus)[-1].linear_x == pytest.approx(0.153, abs=1e-6)
    svc, _ = service()
    assert svc.proposal(action((0.306, 1.9), "unicycle", (0.306, 1.9)), None).angular_z == pytest.approx(1.9)
    assert svc.proposal(action((0.306, 1.9), "unicycle"), None).angular_z == pytest.approx(1.0)  # the paper's box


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


# -- the action-triggered cycle ----------------------------------------------------------
from services.actuation.service import ACTION, STOP, TICK, next_trigger  # noqa: E402
from services.bench.watchdog_bench import Limits, audit_commands  # noqa: E402


def test_the_loop_takes_a_due_tick_first_then_a_stop_then_an_action_the_rate_limit_allows() -> None:
    assert next_trigger(1.0, 1.0, True, True, 0.0) == (TICK, 1.0)  # the tick takes whatever is pending
    assert next_trigger(1.0, 1.02, True, True, 0.0) == (STOP, 1.0)
    assert next_trigger(1.0, 1.02, False, True, -math.inf) == (ACTION, 1.0)  # at once, not at 1.02
    assert next_trigger(1.0, 1.02, False, True, 1.005) == (None, 1.005)  # rate-limited: until the interval ends
    assert next_trigger(1.0, 1.02, False, True, 1.05) == (None, 1.02)  # ... or the tick, whichever comes first
    assert next_trigger(1.0, 1.02, False, False, -math.inf) == (None, 1.02)


def test_only_new_valid_actions_wake_the_loop_and_react_to_actions_false_keeps_the_fixed_loop() -> None:
    svc, bus = service()
    a = action((0.0, 1.0))
    bus.feed(keys.stream("sim0", "policy/action"), a)
    assert svc._wake.is_set() and svc._pending_actions == 1
    svc._wake.clear()
    bus.feed(keys.stream("sim0", "policy/action"), a)  # a duplicate delivery
    bad = action((0.0, 1.0))
    object.__setattr__(bad, "action", np.array([math.nan, 0.0]))
    bus.feed(keys.stream("sim0", "policy/action"), bad)  # the contract forbids it; if it got here, the tick rejects it
    assert not svc._wake.is_set() and svc._pending_actions == 1
    d = svc.detail()
    assert d["actions"] == 3 and d["actions_repeated"] == 1 and d["actions_invalid"] == 1
    bus.feed(keys.stream("sim0", "odom"), odom())
    bus.feed(keys.stream("sim0", "peds/truth"), peds(np.array([[5.0, 5.0]])))
    assert svc.cycle(TICK)[1] == "non_finite"  # the newest action is the invalid one: zero
    svc2, bus2 = service(react_to_actions=False)
    bus2.feed(keys.stream("sim0", "policy/action"), action((0.0, 1.0)))
    assert not svc2._wake.is_set() and svc2._pending_actions == 0
    assert svc2.detail()["max_command_rate_hz"] == 50.0 and svc.detail()["max_command_rate_hz"] == 150.0


def test_cycles_between_ticks_share_the_acceleration_bound_by_their_stamps() -> None:
    svc, bus = service()
    run_cycles(svc, bus, 40, action((0.0, 1.0)))  # driving: the ramp has reached 0.306 m/s
    svc.cycle(TICK)
    n0 = len(sent(bus))
    for k in range(6):  # flip between full speed left turn and a stop request, 2 ms apart, between two ticks
        fresh(bus, action((1.0, 1.0) if k % 2 else (0.0, -1.0), "unicycle"))
        svc.cycle(ACTION)
        time.sleep(0.002)
    time.sleep(0.01)
    svc.cycle(TICK)
    cmds = sent(bus)[n0 - 1:]
    assert len(cmds) == 8 and all(c.source == "actuation:ok" for c in cmds)
    audit = audit_commands(cmds, Limits(), tol=1e-9)
    assert audit["over_accel"] == audit["over_angular_accel"] == 0, audit
    span = (cmds[-1].stamp_ns - cmds[0].stamp_ns) / 1e9  # tick to tick: the extra commands earned no extra room
    assert abs(cmds[-1].linear_x - cmds[0].linear_x) <= 0.9 * span + 1e-9
    assert abs(cmds[-1].angular_z - cmds[0].angular_z) <= 3.2 * span + 1e-9


class _Worker:
    """The service's own loop in a thread; inputs kept fresh; every publish recorded with its trigger."""

    def __init__(self, svc: ActuationService, bus: FakeBus) -> None:
        self.svc, self.bus = svc, bus
        self.log: list[tuple[str | None, int, VelocityCommand]] = []  # (trigger, tick cycles so far, command)
        publish = svc._publish

        def recorded(twist: Any, reason: str, stamp_ns: int, trigger: str | None = None) -> None:
            publish(twist, reason, stamp_ns, trigger)
            self.log.append((trigger, svc.cycles[TICK], sent(bus)[-1]))

        svc._publish = recorded  # type: ignore[method-assign]
        self.done = threading.Event()
        self.threads = [threading.Thread(target=svc.run, daemon=True), threading.Thread(target=self._feed, daemon=True)]

    def _feed(self) -> None:
        while not self.done.is_set():
            self.bus.feed(keys.stream("sim0", "odom"), odom())
            self.bus.feed(keys.stream("sim0", "peds/truth"), peds(np.array([[5.0, 5.0]])))
            time.sleep(0.01)

    def __enter__(self) -> "_Worker":
        self.bus.feed(keys.stream("sim0", "odom"), odom())
        self.bus.feed(keys.stream("sim0", "peds/truth"), peds(np.array([[5.0, 5.0]])))
        for t in self.threads:
            t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.done.set()
        self.svc.stop()
        for t in self.threads:
            t.join(timeout=10)


def test_a_flood_of_actions_is_rate_limited_coalesced_and_held_to_every_limit() -> None:
    svc, bus = service(action_min_interval_s=0.01)
    hostile = [(1.0, 1.0), (0.0, -1.0), (50.0, -50.0), (1.0, -1.0), (0.0, 0.0)]
    with _Worker(svc, bus) as w:
        t_end, i = time.monotonic() + 1.0, 0
        while time.monotonic() < t_end:  # as fast as this thread can: ~1 kHz when the machine is idle
            i += 1
            bus.feed(keys.stream("sim0", "policy/action"), action(hostile[i % len(hostile)], "unicycle"))
            time.sleep(0.001)
    cmds = [c for _, _, c in w.log]
    audit = audit_commands(cmds, Limits(), tol=1e-9)
    bad = {k: v for k, v in audit.items() if k in ("non_finite", "over_speed", "over_angular", "lateral", "reverse",
                                                 "over_accel", "over_angular_accel") and v}
    assert not bad, audit
    on_action = [c.stamp_ns for trig, _, c in w.log if trig == ACTION]
    assert on_action and min(np.diff(on_action), default=10**9) >= 0.01e9 - 1e3  # one per 10 ms at most, by stamps
    span_s = (cmds[-1].stamp_ns - cmds[0].stamp_ns) / 1e9
    assert len(cmds) <= span_s * svc.config.max_command_rate_hz() + 2  # 50 Hz ticks + 100 Hz action cycles at most
    assert len(cmds) > sum(trig == TICK for trig, _, _ in w.log)  # commands between the ticks
    d = svc.detail()
    assert d["actions"] == i and d["actions_coalesced"] > 0 and d["actions_rate_limited"] > 0
    # every new action either had a cycle of its own or is counted as coalesced (or is still pending)
    taken = d["cycles/action"] + d["actions_coalesced"] + svc._pending_actions
    assert taken == d["actions"] - d["actions_repeated"] - d["actions_invalid"]
    assert d["published/action"] == len(on_action) and d["published"] == len(cmds)


def test_a_new_action_reaches_cmd_vel_before_the_next_tick() -> None:
    svc, bus = service(control_hz=5.0)  # a 200 ms period: the tick that would have carried it is far away
    with _Worker(svc, bus) as w:
        deadline = time.monotonic() + 10.0
        while not w.log and time.monotonic() < deadline:  # the first tick: zeros, no policy yet
            time.sleep(0.001)
        assert w.log and w.log[0][0] == TICK and w.log[0][2].source == "actuation:policy_timeout"
        ticks = svc.cycles[TICK]
        bus.feed(keys.stream("sim0", "policy/action"), action((1.0, 0.0), "unicycle"))
        while not any(c.linear_x > 0 for _, _, c in w.log) and time.monotonic() < deadline:
            time.sleep(0.001)
    first = next((entry for entry in w.log if entry[2].linear_x > 0), None)
    assert first is not None, w.log
    trigger, ticks_then, cmd = first
    # causality, not a stopwatch: the command that first carries the action came from the action's own cycle,
    # and no tick had run since the action arrived (the next was up to 200 ms away)
    assert trigger == ACTION and cmd.source == "actuation:ok" and ticks_then == ticks
    assert svc.detail()["cycles/action"] >= 1 and svc.detail()["action_wait_ms_p50"] >= 0.0


def test_a_stop_command_still_wins_over_action_cycles() -> None:
    svc, bus = service()
    run_cycles(svc, bus, 30, action((0.0, 1.0)))
    bus.feed(keys.stop("sim0"), StopCommand(stamp_ns=time.time_ns(), stop=True, reason="test"))
    svc.cycle(STOP)
    for _ in range(3):
        fresh(bus, action((0.0, 1.0)))
        svc.cycle(ACTION)
    assert all(c.linear_x == 0.0 and c.source == "actuation:stop_command" for c in sent(bus)[-4:])


def test_the_status_reply_encodes_before_the_first_action() -> None:
    """Found by the fault bench: with no action yet, a NaN percentile made the reply unencodable, so the service
    answered no status query at all (shown unresponsive)."""
    from contracts import ServiceStatus

    svc, bus = service()
    bus.published_keys, bus.subscribed_keys = set(), set()
    status = svc.status()
    assert ServiceStatus.decode(status.encode()).service == "actuation"
    assert all(math.isfinite(v) for v in status.detail.values())
