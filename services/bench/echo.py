"""The far end of the bus benchmark: echoes pings and counts floods, in its own process."""
from __future__ import annotations

import sys
import threading
import time

from adapters.bus import Bus, BusConfig, bus_config_from_args
from adapters.bus.config import add_bus_arguments
from contracts import Blob, Qos
from services.bench.keys import DONE, FLOOD, PING, PONG


def main() -> int:
    import argparse

    p = argparse.ArgumentParser()
    add_bus_arguments(p)
    args = p.parse_args()
    bus = Bus.open(bus_config_from_args(args, BusConfig()))  # the bench hands the bus as flags (--hub)
    pong = bus.raw_publisher(PONG, Qos.LOSSLESS)
    done = bus.publisher(Blob, DONE)
    state = {"n": 0, "first": 0.0, "expect": -1}
    stop = threading.Event()

    def on_ping(raw: object) -> None:
        pong.put_bytes(raw.payload)  # type: ignore[attr-defined]

    def on_flood(r: object) -> None:
        msg = r.msg  # type: ignore[attr-defined]
        if state["n"] == 0:
            state["first"] = time.perf_counter()
        state["n"] += 1
        if msg.index == 0 and msg.data[:4] == b"STOP":
            stop.set()
            return
        if len(msg.data) >= 8 and msg.data[:4] == b"LAST":
            elapsed_ns = int((time.perf_counter() - state["first"]) * 1e9)
            done.publish(Blob(index=state["n"], stamp_ns=elapsed_ns, data=b""))
            state["n"] = 0

    bus.subscribe_raw(PING, on_ping)
    bus.subscribe(Blob, FLOOD, on_flood, capacity=8192)
    print("echo ready", flush=True)
    stop.wait(600)
    bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
