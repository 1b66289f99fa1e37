"""``splc bench bus``: round-trip latency, lossless throughput and recorder rate.

Every figure is measured between separate processes on this machine's loopback.
"""
from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from adapters.bus import Bus, BusConfig, free_hub_port
from contracts import Blob, Qos, ServiceStatus, keys
from services.bench.keys import DONE, FLOOD, PING, PONG, RECORD



def _spawn(args: list[str], hub: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", *args, "--hub", hub], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def rtt(bus: Bus, count: int, size: int) -> dict[str, float]:
    replies: queue.SimpleQueue[int] = queue.SimpleQueue()
    bus.subscribe_raw(PONG, lambda raw: replies.put(time.perf_counter_ns()))
    ping = bus.raw_publisher(PING, Qos.LOSSLESS)
    ping.wait_for_subscribers(20)
    payload = Blob(index=0, stamp_ns=0, data=b"p" * max(0, size - 40)).encode()
    for _ in range(50):  # warm-up: routes, allocations
        ping.put_bytes(payload)
        replies.get(timeout=5)
    samples = []
    for _ in range(count):
        t0 = time.perf_counter_ns()
        ping.put_bytes(payload)
        t1 = replies.get(timeout=5)
        samples.append((t1 - t0) / 1000)
    a = np.asarray(samples)
    return {"rtt_p50_us": float(np.percentile(a, 50)), "rtt_p99_us": float(np.percentile(a, 99)), "rtt_samples": count}


def flood(bus: Bus, count: int, size: int) -> tuple[float, int]:
    """Send ``count`` lossless messages; returns (receiver msgs/s, received)."""
    done: queue.SimpleQueue[Blob] = queue.SimpleQueue()
    sub = bus.subscribe(Blob, DONE, lambda r: done.put(r.msg))
    pub = bus.publisher(Blob, FLOOD)
    pub.wait_for_subscribers(20)
    body = b"x" * max(8, size - 40)
    payloads = [Blob(index=i + 1, stamp_ns=0, data=body).encode() for i in range(min(count, 256))]
    for i in range(count - 1):
        pub.put_bytes(payloads[i % len(payloads)])
    pub.put_bytes(Blob(index=count, stamp_ns=0, data=b"LAST" + body[4:]).encode())
    result = done.get(timeout=300)
    sub.close()
    pub.close()
    return result.index / (result.stamp_ns / 1e9), result.index


def recorder_rate(bus: Bus, hub: str, count: int, out_dir: Path) -> dict[str, float]:
    proc = _spawn(["services.recorder", "--keys", RECORD, "--out-dir", str(out_dir), "--name", "bench-recorder"], hub)
    try:
        pub = bus.publisher(Blob, RECORD)
        if not pub.wait_for_subscribers(30):
            raise RuntimeError("recorder did not subscribe")
        payload = Blob(index=0, stamp_ns=0, data=b"r" * 150).encode()
        t0 = time.perf_counter()
        for _ in range(count):
            pub.put_bytes(payload)
        written = 0
        deadline = time.monotonic() + 300
        while written < count and time.monotonic() < deadline:
            for _k, data in bus.query(keys.service_query("bench-recorder", "status"), timeout_s=2):
                written = int(ServiceStatus.decode(data).detail.get("written", 0))
            time.sleep(0.02)
        elapsed = time.perf_counter() - t0
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    reports = list(out_dir.glob("*.report.json"))
    report = json.loads(reports[0].read_text()) if reports else {"messages": 0, "lost": -1}
    return {
        "recorder_msgs_per_s": count / elapsed,
        "recorder_messages": int(report["messages"]),
        "recorder_lost": int(report["lost"]) + (count - int(report["messages"])),
    }


def run(quick: bool = False) -> dict[str, float]:
    hub = f"tcp/127.0.0.1:{free_hub_port()}"
    scale = 0.2 if quick else 1.0
    bus = Bus.open(BusConfig(hub=hub))  # claims the hub: the children join it
    echo = _spawn(["services.bench.echo"], hub)
    try:
        out: dict[str, float] = {}
        out.update(rtt(bus, int(2000 * scale), 200))
        out["small_msgs_per_s"], out["small_received"] = flood(bus, int(100_000 * scale), 200)
        out["large_msgs_per_s"], out["large_received"] = flood(bus, int(5_000 * scale), 64 * 1024)
        out["large_mb_per_s"] = out["large_msgs_per_s"] * 64 * 1024 / 1e6
        with tempfile.TemporaryDirectory() as tmp:
            out.update(recorder_rate(bus, hub, int(200_000 * scale), Path(tmp)))
        out["cpu_count"] = os.cpu_count() or 0
        return out
    finally:
        stopper = bus.publisher(Blob, FLOOD)
        stopper.put_bytes(Blob(index=0, stamp_ns=0, data=b"STOP").encode())
        try:
            echo.wait(timeout=5)
        except subprocess.TimeoutExpired:
            echo.kill()
        bus.close()
