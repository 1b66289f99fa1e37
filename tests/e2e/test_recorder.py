"""The recorder as a real process: clean stop, kill -9 plus recover, rotation, replay."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import pytest
from mcap.reader import make_reader

from adapters.bus import Bus, BusConfig
from adapters.recording import iter_contracts, iter_records
from contracts import Blob, ServiceStatus, keys
from tests.conftest import REPO, service_env, start_service, wait_for, wait_healthy

pytestmark = pytest.mark.e2e


def recorder(cfg: BusConfig, out: Path, *extra: str) -> subprocess.Popen[bytes]:
    return start_service("recorder", cfg, "--keys", "splc/rec/**", "--out-dir", str(out), *extra)


def status(bus: Bus, name: str = "recorder") -> ServiceStatus:
    replies = bus.query(keys.service_query(name, "status"), timeout_s=2)
    assert replies, "no status reply"
    return ServiceStatus.decode(replies[0][1])


def send(bus: Bus, count: int, key: str = "splc/rec/blob", size: int = 100) -> None:
    pub = bus.publisher(Blob, key)
    assert pub.wait_for_subscribers(20)
    body = b"m" * size
    for i in range(count):
        pub.publish(Blob(index=i, stamp_ns=time.time_ns(), data=body))


def test_sigterm_leaves_a_complete_indexed_file(open_bus: Callable[[], Bus], bus_config: BusConfig, tmp_path: Path) -> None:
    bus = open_bus()
    proc = recorder(bus_config, tmp_path)
    wait_healthy(bus, "recorder")
    send(bus, 20_000)
    wait_for(lambda: status(bus).detail["written"] >= 20_000, 60, "20k written")
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 0
    files = sorted(tmp_path.glob("*.mcap"))
    assert len(files) == 1
    with open(files[0], "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 20_000 and summary.chunk_indexes
    (schema,) = summary.schemas.values()
    assert schema.name == "splc.Blob" and schema.encoding == "jsonschema"
    (channel,) = summary.channels.values()
    assert channel.message_encoding == "msgpack" and channel.topic == "splc/rec/blob"
    indices = [m.index for _r, m in iter_contracts(files, Blob)]
    assert indices == list(range(20_000))
    report = (tmp_path / files[0].name.replace(".mcap", ".report.json")).read_text()
    assert '"lost": 0' in report


def test_kill_9_then_recover_returns_every_flushed_message(open_bus: Callable[[], Bus], bus_config: BusConfig, tmp_path: Path) -> None:
    bus = open_bus()
    proc = recorder(bus_config, tmp_path, "--flush-s", "0.2")
    wait_healthy(bus, "recorder")
    sent = 100_000
    import threading

    sender = threading.Thread(target=send, args=(bus, sent), daemon=True)
    sender.start()
    wait_for(lambda: status(bus).detail["flushed"] >= 30_000, 60, "30k flushed")
    flushed = int(status(bus).detail["flushed"])
    proc.kill()  # mid-run: the sender is still publishing
    proc.wait(timeout=10)
    sender.join(timeout=60)
    (damaged,) = sorted(tmp_path.glob("*.mcap"))
    out = subprocess.run([sys.executable, "-m", "services.cli.main", "recover", str(damaged), "--json"],
                         capture_output=True, text=True, cwd=REPO, env=service_env(bus_config), check=True)
    import json

    report = json.loads(out.stdout)
    recovered = [m.index for _r, m in iter_contracts([report["output"]], Blob)]
    print(f"recovered/sent = {len(recovered)}/{sent}, flushed before the kill = {flushed}")
    assert len(recovered) >= flushed > 0
    assert recovered == list(range(len(recovered)))  # a clean prefix: no holes, no duplicates
    unfinished: list = []  # every reader scans the killed file's complete chunks itself, as recover does
    assert [m.index for _r, m in iter_contracts([damaged], Blob, unfinished=unfinished)] == recovered
    assert [u.path for u in unfinished] == [damaged]
    with open(report["output"], "rb") as f:
        assert make_reader(f).get_summary() is not None  # the salvaged file is complete


def test_rotation_by_duration_splits_files_without_loss(open_bus: Callable[[], Bus], bus_config: BusConfig, tmp_path: Path) -> None:
    bus = open_bus()
    proc = recorder(bus_config, tmp_path, "--rotate-s", "0.5", "--flush-s", "0.1")
    wait_healthy(bus, "recorder")
    pub = bus.publisher(Blob, "splc/rec/slow")
    assert pub.wait_for_subscribers(20)
    for i in range(300):
        pub.publish(Blob(index=i, stamp_ns=0, data=b""))
        time.sleep(0.005)
    wait_for(lambda: status(bus).detail["written"] >= 300, 30, "300 written")
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 0
    files = sorted(tmp_path.glob("*.mcap"))
    assert len(files) >= 2
    assert [m.index for _r, m in iter_contracts(files, Blob)] == list(range(300))  # merged in time order


def test_replay_republishes_a_recording(open_bus: Callable[[], Bus], bus_config: BusConfig, tmp_path: Path) -> None:
    bus = open_bus()
    proc = recorder(bus_config, tmp_path)
    wait_healthy(bus, "recorder")
    send(bus, 500)
    wait_for(lambda: status(bus).detail["written"] >= 500, 30, "500 written")
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 0
    got: list[int] = []
    bus.subscribe(Blob, "splc/rec/blob", lambda r: got.append(r.msg.index))
    out = subprocess.run([sys.executable, "-m", "services.cli.main", "replay", str(tmp_path), "--speed", "0"],
                         capture_output=True, text=True, cwd=REPO, env=service_env(bus_config), timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    wait_for(lambda: len(got) == 500, 20, "replayed messages")
    assert got == list(range(500)) and sum(1 for _ in iter_records([tmp_path])) == 500
