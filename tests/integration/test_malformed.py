"""Malformed payloads on a subscribed key: every one counted, none crashes anything."""
from __future__ import annotations

from typing import Callable

import pytest

from adapters.bus import Bus
from contracts import ServiceStatus
from tests.conftest import wait_for
from tests.malformed import malformed_variants
from tests.unit.contract_examples import EXAMPLES

pytestmark = pytest.mark.integration


def malformed_payloads() -> list[bytes]:
    return malformed_variants(EXAMPLES["splc.ServiceStatus"]())


def test_every_malformed_payload_is_counted_and_dropped(open_bus: Callable[[], Bus]) -> None:
    tx, rx = open_bus(), open_bus()
    good: list[ServiceStatus] = []
    sub = rx.subscribe(ServiceStatus, "splc/test/status", lambda r: good.append(r.msg))
    pub = tx.raw_publisher("splc/test/status", ServiceStatus.QOS)
    assert pub.wait_for_subscribers(10)
    bad = malformed_payloads()
    for _ in range(20):
        for payload in bad:
            pub.put_bytes(payload)
        pub.put_bytes(EXAMPLES["splc.ServiceStatus"]().encode())
    wait_for(lambda: len(good) == 20, 20, "the good messages between the bad ones")
    wait_for(lambda: sub.dropped == 20 * len(bad), 5, "every bad message counted")
    assert rx.counters.dropped == 20 * len(bad) and rx.counters.handler_errors == 0
