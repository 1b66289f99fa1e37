"""Republish recordings onto the bus at real or accelerated speed."""
from __future__ import annotations

import time
from collections.abc import Iterable
from pathlib import Path

from adapters.bus import Bus, Publisher
from adapters.recording import iter_records
from contracts import REGISTRY, Qos, peek_header


def _qos_of(payload: bytes) -> Qos:
    import msgpack

    try:
        header = peek_header(msgpack.unpackb(payload, raw=False))
    except Exception:
        return Qos.LOSSLESS
    cls = REGISTRY.get(header[0]) if header else None
    return cls.QOS if cls else Qos.LOSSLESS


def replay(bus: Bus, files: Iterable[str | Path], speed: float = 1.0, keys: Iterable[str] | None = None,
           wait_subscribers_s: float = 2.0) -> int:
    """Publish every record in log-time order; returns how many were sent."""
    pubs: dict[str, Publisher] = {}
    start_wall = first_log = None
    sent = 0
    for rec in iter_records(files, keys):
        pub = pubs.get(rec.key)
        if pub is None:
            pub = pubs[rec.key] = bus.raw_publisher(rec.key, _qos_of(rec.data))
            pub.wait_for_subscribers(wait_subscribers_s)
        if speed > 0:
            if start_wall is None:
                start_wall, first_log = time.monotonic(), rec.log_time_ns
            due = start_wall + (rec.log_time_ns - first_log) / 1e9 / speed  # type: ignore[operator]
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        pub.put_bytes(rec.data)
        sent += 1
    return sent
