"""Delivery guarantees over a real Zenoh session on loopback."""
from __future__ import annotations

import threading
import time
from typing import Annotated, Callable

import numpy as np
import pytest

from adapters.bus import Bus, Received
from contracts import Arr, Blob, Contract, F, Qos, contract
from tests.conftest import wait_for

pytestmark = pytest.mark.integration


@contract("splc.test.Reading", version=1, stream="reading", qos=Qos.LATEST)
class Reading(Contract):
    """A latest-only sensor reading for these tests."""

    index: Annotated[int, F(ge=0)]
    values: Annotated[np.ndarray, Arr("float32", (8,))]


@pytest.mark.parametrize("count, size", [(10_000, 1024), (1_000, 128 * 1024)])
def test_lossless_stream_delivers_everything_in_order(open_bus: Callable[[], Bus], count: int, size: int) -> None:
    tx, rx = open_bus(), open_bus()
    got: list[int] = []
    sub = rx.subscribe(Blob, "splc/test/lossless", lambda r: got.append(r.msg.index))
    pub = tx.publisher(Blob, "splc/test/lossless")
    assert pub.wait_for_subscribers(10)
    body = b"z" * (size - 32)
    for i in range(count):
        pub.publish(Blob(index=i, stamp_ns=0, data=body))
    wait_for(lambda: len(got) >= count, 120, f"{count} messages")
    time.sleep(0.1)
    assert got == list(range(count))
    assert sub.lost == 0 and rx.counters.dropped == 0


def test_latest_only_stream_under_a_slow_subscriber_delivers_newest_and_counts_skips(open_bus: Callable[[], Bus]) -> None:
    tx, rx = open_bus(), open_bus()
    seen: list[int] = []
    release = threading.Event()

    def slow(r: Received[Reading]) -> None:
        seen.append(r.msg.index)
        release.wait(0.05)  # 50 ms per sample: far slower than the publisher

    sub = rx.subscribe(Reading, "splc/test/latest", slow)
    pub = tx.publisher(Reading, "splc/test/latest")
    assert pub.qos is Qos.LATEST and pub.wait_for_subscribers(10)
    n = 400
    for i in range(n):
        pub.publish(Reading(index=i, values=np.full(8, i, dtype=np.float32)))
        time.sleep(0.001)
    wait_for(lambda: bool(seen) and seen[-1] == n - 1, 10, "the newest sample")
    assert seen == sorted(seen) and len(seen) < n / 4
    # every publisher sequence number is either handled or counted as skipped
    assert sub.skipped + len(seen) == n - seen[0]
    assert rx.counters.skipped == sub.skipped and sub.lost == 0


def test_loss_is_counted_from_sequence_gaps(open_bus: Callable[[], Bus]) -> None:
    tx, rx = open_bus(), open_bus()
    got: list[int] = []
    sub = rx.subscribe(Blob, "splc/test/gaps", lambda r: got.append(r.msg.index))
    pub = tx.publisher(Blob, "splc/test/gaps")
    assert pub.wait_for_subscribers(10)
    for i in range(10):
        if i in (3, 4, 7):
            pub.stamper.next()  # burn a sequence number: as if the sample was lost on the way
            continue
        pub.publish(Blob(index=i, stamp_ns=0, data=b""))
    wait_for(lambda: len(got) == 7, 10, "7 messages")
    assert sub.lost == 3 and rx.counters.lost == 3


def test_two_peers_find_each_other_through_the_hub_only(open_bus: Callable[[], Bus]) -> None:
    hub, a, b = open_bus(), open_bus(), open_bus()
    wait_for(lambda: len(a.peers()) >= 2 and len(b.peers()) >= 2, 10, "a full mesh")
    import json

    for claim in (True, False):
        settings = dict(hub.config.zenoh_settings(claim))
        assert settings["scouting/multicast/enabled"] == "false"
        endpoints = json.loads(settings["listen/endpoints"]) + json.loads(settings["connect/endpoints"])
        assert endpoints and all(ep.startswith("tcp/127.0.0.1:") for ep in endpoints)
