"""One canonical example per contract: the source of the golden wire fixtures."""
from __future__ import annotations

from typing import Callable

import contracts as c
from contracts import Contract

EXAMPLES: dict[str, Callable[[], Contract]] = {
    "splc.ServiceStatus": lambda: c.ServiceStatus(
        service="recorder", kind="recorder", state="ready", pid=42, uptime_s=1.5, received=10, published=3,
        dropped=1, lost=0, detail={"written": 10.0}, message="ok"),
    "splc.ArtifactAnnounced": lambda: c.ArtifactAnnounced(
        kind="dataset", name="d.npz", sha256="ab" * 32, size_bytes=123, producer="builder", meta={"a": "b"}),
    "splc.ArtifactChunk": lambda: c.ArtifactChunk(sha256="ab" * 32, index=0, count=1, size_bytes=3, data=b"xyz"),
    "splc.Blob": lambda: c.Blob(index=7, stamp_ns=1_700_000_000_000_000_000, data=b"\x00\x01"),
}
