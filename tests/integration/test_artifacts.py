"""Artifacts announced with a hash and fetched over the bus by another session."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import pytest

from adapters.artifacts import ArtifactCache, ArtifactError, ArtifactServer, fetch
from adapters.bus import Bus
from contracts import ArtifactAnnounced, keys
from tests.conftest import wait_for

pytestmark = pytest.mark.integration


def test_fetch_by_hash_from_another_session(open_bus: Callable[[], Bus], tmp_path: Path) -> None:
    producer, consumer = open_bus(), open_bus()
    seen: list[ArtifactAnnounced] = []
    consumer.subscribe(ArtifactAnnounced, keys.ARTIFACT_ANNOUNCE_ALL, lambda r: seen.append(r.msg))
    src = tmp_path / "model.bin"
    src.write_bytes(os.urandom(2_500_000))  # three chunks
    server = ArtifactServer(producer, "trainer", ArtifactCache(tmp_path / "producer-cache"))
    wait_for(lambda: bool(producer.peers()), 10, "peers")
    import time
    time.sleep(0.3)
    ann = server.offer(src, "policy", {"steps": "100"})
    wait_for(lambda: bool(seen), 10, "the announcement")
    assert seen[0] == ann and ann.size_bytes == 2_500_000
    got = fetch(consumer, ann.sha256, ArtifactCache(tmp_path / "consumer-cache"))
    assert got.read_bytes() == src.read_bytes()
    with pytest.raises(ArtifactError, match="no server"):
        fetch(consumer, "0" * 64, ArtifactCache(tmp_path / "consumer-cache"), timeout_s=0.5)
