"""Oversize payloads (issue 15, point 1): every key has a size limit, checked before a payload is copied or decoded.

The adversarial test stalled the actuation loop 0.32-0.97 s with ten 50 MB payloads on the stop key: each was
copied out of Zenoh's buffer and unpacked, holding the interpreter while the loop waited. Now a subscriber
drops a payload over its contract's ``MAX_BYTES`` at once (counted as ``oversize`` and as dropped), so the
message behind it is handled as if the flood never came; the limits leave room for the largest real messages.
"""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from adapters.bus import Bus, BusConfig
from contracts import MAX_BYTES, REGISTRY, LaserScan, Pedestrians, ServiceStatus, StopCommand, keys
from tests.unit.contract_examples import EXAMPLES

pytestmark = pytest.mark.reliability


def test_every_contract_has_a_limit_its_examples_and_the_largest_real_messages_fit() -> None:
    assert all(0 < cls.MAX_BYTES <= MAX_BYTES for cls in REGISTRY.values())
    for name, make in EXAMPLES.items():
        assert len(make().encode()) < REGISTRY[name].MAX_BYTES, name
    n = 2000  # an RPLIDAR A3's densest mode has under 2,000 beams; 500 tracked people
    scan = LaserScan(stamp_ns=1, frame_id="laser", angle_min=-np.pi, angle_increment=2 * np.pi / n, range_min=0.15,
                     range_max=25.0, scan_time=0.1, ranges=np.full(n, 3.0, dtype=np.float32))
    people = Pedestrians(stamp_ns=1, frame_id="odom", source="tracker", ids=np.arange(500, dtype=np.int32),
                         position=np.zeros((500, 2)), velocity=np.zeros((500, 2)),
                         covariance=np.zeros((500, 4, 4), dtype=np.float32), radius=np.full(500, 0.3, dtype=np.float32))
    status = ServiceStatus(service="recorder", kind="recorder", state="ready", pid=1, uptime_s=1.0, received=0,
                           published=0, dropped=0, lost=0,
                           detail={f"count/splc/robot{i}/worlds/transitions": 1.0 for i in range(2000)})
    for msg in (scan, people, status):
        assert len(msg.encode()) < type(msg).MAX_BYTES, type(msg).NAME


def test_a_flood_of_oversize_stops_is_dropped_uncopied_and_the_next_stop_arrives(bus_config: BusConfig) -> None:
    key = keys.stop("r0")
    handled: list[StopCommand] = []
    arrived = threading.Event()

    def on_stop(r: object) -> None:
        handled.append(r.msg)  # type: ignore[attr-defined]
        arrived.set()

    with Bus.open(bus_config) as sub_bus, Bus.open(bus_config) as pub_bus:
        sub_bus.subscribe(StopCommand, key, on_stop)
        raw = pub_bus.raw_publisher(key, StopCommand.QOS)
        assert raw.wait_for_subscribers(5.0)
        # over the stop key's 4 KiB by 2,500 times (a bigger one than the largest contract, Zenoh itself drops:
        # test_zenoh_drops_a_message_beyond_the_largest_contract_while_reassembling)
        flood = b"\x00" * (10 * 1024 * 1024)
        t0 = time.perf_counter()
        for _ in range(5):
            raw.put_bytes(flood)
        pub_bus.publisher(StopCommand, key).publish(StopCommand(stamp_ns=1, stop=True, reason="after the flood"))
        assert arrived.wait(30.0), sub_bus.counters.as_dict()
        took = time.perf_counter() - t0
        c = sub_bus.counters
        assert [m.reason for m in handled] == ["after the flood"]
        assert (c.oversize, c.dropped, c.handler_errors, c.received) == (5, 5, 0, 1), c.as_dict()
    print(f"5 x 10 MB on the stop key, then a stop: handled after {took * 1e3:.0f} ms (loopback transfer included)")


def test_an_oversize_status_reply_is_skipped_not_decoded(bus_config: BusConfig) -> None:
    """A peer answering ``splc status`` with a huge reply is left out of the table (shown unresponsive)."""
    from services.cli.cmd_status import collect_status

    with Bus.open(bus_config) as liar, Bus.open(bus_config) as asker:
        liar.serve(keys.service_query("liar", "status"), lambda q: q.reply(q.key_expr, b"\x00" * (ServiceStatus.MAX_BYTES + 1)))
        liar.declare_token(keys.health("liar"))
        time.sleep(0.3)
        rows = collect_status(asker, 1.0)
        assert [(r["service"], r["state"]) for r in rows] == [("liar", "unresponsive")]
        assert asker.counters.oversize == 1


def test_zenoh_drops_a_message_beyond_the_largest_contract_while_reassembling(bus_config: BusConfig) -> None:
    """Past the contracts' limit Zenoh itself drops a message (``transport/link/rx/max_message_size`` in every
    session the project opens), so a flood is not reassembled in the subscriber's memory first."""
    from adapters.bus.config import RX_MAX_MESSAGE_BYTES

    pub_bus, sub_bus = Bus.open(bus_config), Bus.open(bus_config)
    try:
        got: list[int] = []
        sub_bus.subscribe_raw("splc/big/x", lambda raw: got.append(len(raw.payload)), max_bytes=1 << 31)
        pub = pub_bus.raw_publisher("splc/big/x", StopCommand.QOS)
        assert pub.wait_for_subscribers(10)
        pub.put_bytes(b"a" * (RX_MAX_MESSAGE_BYTES + 1024 * 1024))
        pub.put_bytes(b"b" * (2 * 1024 * 1024))
        deadline = time.monotonic() + 10
        while not got and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.5)
        assert got == [2 * 1024 * 1024]
    finally:
        pub_bus.close()
        sub_bus.close()
