"""Issue 15, point 6: a recorder stopped by SIGTERM while a publisher is sending keeps every message sent before
the signal, reports what it got after its file was complete, and its file is whole."""
from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path
from typing import Callable

import pytest

from adapters.bus import Bus, BusConfig
from adapters.recording import iter_contracts
from contracts import Blob
from tests.conftest import start_service, wait_healthy

pytestmark = pytest.mark.reliability


@pytest.mark.parametrize("trial", range(3))
def test_sigterm_mid_stream_keeps_every_message_sent_before_it(open_bus: Callable[[], Bus], bus_config: BusConfig,
                                                                tmp_path: Path, trial: int) -> None:
    bus = open_bus()
    proc = start_service("recorder", bus_config, "--keys", "splc/rec/**", "--out-dir", str(tmp_path))
    wait_healthy(bus, "recorder")
    pub = bus.publisher(Blob, "splc/rec/blob")
    assert pub.wait_for_subscribers(20)
    sent = 0
    stop = threading.Event()

    def send() -> None:
        nonlocal sent
        while not stop.is_set():
            pub.publish(Blob(index=sent, stamp_ns=time.time_ns(), data=b"m" * 200))
            sent += 1
            time.sleep(0.0005)

    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    time.sleep(0.3 + 0.2 * trial)
    before = sent  # every message with a smaller index was published before the signal
    proc.send_signal(signal.SIGTERM)
    time.sleep(0.2)  # the publisher goes on while the recorder stops
    stop.set()
    sender.join(timeout=10)
    assert proc.wait(timeout=30) == 0
    (path,) = sorted(tmp_path.glob("*.mcap"))
    indices = [m.index for _r, m in iter_contracts([path], Blob)]  # a whole file: the summary is there
    report = json.loads(path.with_suffix(".report.json").read_text())
    print(f"published before SIGTERM {before}, recorded {len(indices)}, after_stop {report['after_stop']}, sent {sent}")
    assert indices == list(range(len(indices)))  # a clean prefix of what was sent
    assert len(indices) >= before > 0
    assert report["messages"] == len(indices) and report["lost"] == 0
    assert len(indices) + report["after_stop"] <= sent
