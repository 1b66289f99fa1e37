"""Artifacts over the bus: files announced with a content hash and served by a queryable.

A producer calls :meth:`ArtifactServer.offer` for a file: its bytes are hashed,
copied into the local cache, served in chunks on ``splc/artifacts/data/<sha256>``
and announced on ``splc/artifacts/announce/<kind>``. A consumer on any machine
calls :func:`fetch` with the hash; the local directory is only a cache.
"""
from __future__ import annotations

import hashlib
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import zenoh

from adapters.bus import Bus
from contracts import ArtifactAnnounced, ArtifactChunk, ContractError, keys
from contracts.errors import SplcError

CHUNK_BYTES = 1024 * 1024
DEFAULT_CACHE = Path("runs") / "cache" / "artifacts"


class ArtifactError(SplcError, RuntimeError):
    """An artifact could not be fetched or failed its hash check."""


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass
class ArtifactCache:
    root: Path = DEFAULT_CACHE

    def path(self, sha256: str) -> Path:
        return self.root / sha256[:2] / sha256

    def has(self, sha256: str) -> bool:
        return self.path(sha256).exists()

    def put(self, source: Path, sha256: str) -> Path:
        dst = self.path(sha256)
        if not dst.exists():
            dst.parent.mkdir(parents=True, exist_ok=True)
            tmp = dst.with_suffix(".part")
            shutil.copyfile(source, tmp)
            tmp.replace(dst)
        return dst


class ArtifactServer:
    """Serves a service's artifacts; one queryable per artifact."""

    def __init__(self, bus: Bus, producer: str, cache: ArtifactCache | None = None) -> None:
        self.bus, self.producer = bus, producer
        self.cache = cache or ArtifactCache()
        self.served: dict[str, ArtifactAnnounced] = {}
        self._announcers: dict[str, object] = {}

    def offer(self, path: str | Path, kind: str, meta: dict[str, str] | None = None) -> ArtifactAnnounced:
        src = Path(path)
        sha = sha256_file(src)
        cached = self.cache.put(src, sha)
        ann = ArtifactAnnounced(kind=kind, name=src.name, sha256=sha, size_bytes=cached.stat().st_size,
                                producer=self.producer, meta=dict(meta or {}))
        if sha not in self.served:
            self.bus.serve(keys.artifact_data(sha), lambda q, p=cached, a=ann: self._reply(q, p, a))
            self.served[sha] = ann
        pub = self._announcers.get(kind)
        if pub is None:
            pub = self._announcers[kind] = self.bus.publisher(ArtifactAnnounced, keys.artifact_announce(kind))
        pub.publish(ann)  # type: ignore[attr-defined]
        return ann

    def _reply(self, query: zenoh.Query, path: Path, ann: ArtifactAnnounced) -> None:
        params = query.parameters
        index = int(params.get("chunk") or 0)
        count = max(1, -(-ann.size_bytes // CHUNK_BYTES))
        if not 0 <= index < count:
            query.reply_err(f"chunk {index} out of range 0..{count - 1}")
            return
        with open(path, "rb") as f:
            f.seek(index * CHUNK_BYTES)
            data = f.read(CHUNK_BYTES)
        chunk = ArtifactChunk(sha256=ann.sha256, index=index, count=count, size_bytes=ann.size_bytes, data=data)
        query.reply(query.key_expr, chunk.encode())


def fetch(bus: Bus, sha256: str, cache: ArtifactCache | None = None, timeout_s: float = 10.0) -> Path:
    """The local path of artifact ``sha256``, fetched over the bus unless cached."""
    cache = cache or ArtifactCache()
    if cache.has(sha256):
        return cache.path(sha256)
    key = keys.artifact_data(sha256)
    h = hashlib.sha256()
    with tempfile.NamedTemporaryFile(delete=False, dir=_tmpdir(cache)) as out:
        index, count = 0, 1
        while index < count:
            replies = bus.query(f"{key}?chunk={index}", timeout_s=timeout_s)
            if not replies:
                raise ArtifactError(f"artifact {sha256[:12]}: no server answered for chunk {index}")
            try:
                chunk = ArtifactChunk.decode(replies[0][1])
            except ContractError as exc:
                raise ArtifactError(f"artifact {sha256[:12]}: bad chunk {index}: {exc}") from None
            if chunk.index != index or chunk.sha256 != sha256:
                raise ArtifactError(f"artifact {sha256[:12]}: got chunk {chunk.index} of {chunk.sha256[:12]}")
            out.write(chunk.data)
            h.update(chunk.data)
            count = chunk.count
            index += 1
    if h.hexdigest() != sha256:
        Path(out.name).unlink(missing_ok=True)
        raise ArtifactError(f"artifact {sha256[:12]}: content hash mismatch")
    dst = cache.path(sha256)
    dst.parent.mkdir(parents=True, exist_ok=True)
    Path(out.name).replace(dst)
    return dst


def _tmpdir(cache: ArtifactCache) -> Path:
    d = cache.root / "tmp"
    d.mkdir(parents=True, exist_ok=True)
    return d
