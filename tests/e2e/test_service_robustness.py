"""Malformed payloads on every key a running service subscribes to: 0 crashes, each counted."""
from __future__ import annotations

import signal
import time
from typing import Callable

import pytest

from adapters.bus import Bus, BusConfig
from contracts import ActionBatch, ServiceStatus, VelocityCommand, WorldsState, keys
from tests.conftest import start_service, wait_for, wait_healthy
from tests.malformed import malformed_variants
from tests.unit.contract_examples import EXAMPLES

pytestmark = pytest.mark.e2e


def status(bus: Bus, name: str) -> ServiceStatus:
    replies = bus.query(keys.service_query(name, "status"), timeout_s=2)
    assert replies, f"{name} does not answer"
    return ServiceStatus.decode(replies[0][1])


def flood(bus: Bus, key: str, payloads: list[bytes], rounds: int) -> int:
    pub = bus.raw_publisher(key, ActionBatch.QOS)
    assert pub.wait_for_subscribers(20)
    for _ in range(rounds):
        for p in payloads:
            pub.put_bytes(p)
    return rounds * len(payloads)


def test_lockstep_services_survive_and_count_malformed_input(open_bus: Callable[[], Bus], bus_config: BusConfig) -> None:
    bus = open_bus()
    behaviour = start_service("behaviour", bus_config)
    sim = start_service("sim", bus_config, "--worlds", "2", "--episodes", "4")
    try:
        wait_healthy(bus, "behaviour", 60)
        wait_healthy(bus, "sim", 60)
        wait_for(lambda: status(bus, "sim").detail.get("episodes", 0) >= 4, 60, "the 4 episodes")
        sent_state = flood(bus, keys.stream("sim0", WorldsState.STREAM), malformed_variants(EXAMPLES["splc.WorldsState"]()), 20)
        sent_action = flood(bus, keys.stream("sim0", ActionBatch.STREAM), malformed_variants(EXAMPLES["splc.ActionBatch"]()), 20)
        wait_for(lambda: status(bus, "behaviour").dropped == sent_state, 20, "behaviour to count every bad state")
        wait_for(lambda: status(bus, "sim").dropped == sent_action, 20, "sim to count every bad action batch")
        assert behaviour.poll() is None and sim.poll() is None
        assert status(bus, "behaviour").detail["handler_errors"] == 0
    finally:
        for p in (sim, behaviour):
            p.send_signal(signal.SIGTERM)
        assert sim.wait(timeout=30) == 0 and behaviour.wait(timeout=30) == 0


def test_realtime_sim_survives_malformed_commands(open_bus: Callable[[], Bus], bus_config: BusConfig) -> None:
    bus = open_bus()
    sim = start_service("sim", bus_config, "--stepping", "realtime")
    try:
        wait_healthy(bus, "sim", 60)
        payloads = malformed_variants(EXAMPLES["splc.VelocityCommand"]())
        pub = bus.raw_publisher(keys.stream("sim0", VelocityCommand.STREAM), VelocityCommand.QOS)
        assert pub.wait_for_subscribers(20)
        for p in payloads:  # latest-only stream: pace them so none is overwritten before it is counted
            pub.put_bytes(p)
            time.sleep(0.01)
        wait_for(lambda: status(bus, "sim").dropped == len(payloads), 20, "every bad command counted")
        assert sim.poll() is None and status(bus, "sim").state == "ready"
    finally:
        sim.send_signal(signal.SIGTERM)
        assert sim.wait(timeout=30) == 0
