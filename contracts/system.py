"""Contracts of the service runtime itself: status, counters, artifacts, benchmarks."""
from __future__ import annotations

from typing import Annotated

from contracts._base import Contract, contract
from contracts._fields import F, Qos


@contract("splc.ServiceStatus", version=1, stream="status", qos=Qos.LOSSLESS, max_bytes=256 * 1024)
class ServiceStatus(Contract):
    """Reply of a service's status queryable: health and per-service counters."""

    service: Annotated[str, F(doc="service instance name")]
    kind: Annotated[str, F(doc="service type, e.g. sim or recorder")]
    state: Annotated[str, F(choices=("starting", "ready", "degraded", "stopping"))]
    pid: Annotated[int, F(ge=0)]
    uptime_s: Annotated[float, F(unit="s", ge=0)]
    received: Annotated[int, F(ge=0, doc="messages decoded and handled")]
    published: Annotated[int, F(ge=0)]
    dropped: Annotated[int, F(ge=0, doc="malformed or wrong-version messages rejected")]
    lost: Annotated[int, F(ge=0, doc="messages missing from publishers' sequence numbers")]
    detail: Annotated[dict[str, float], F(doc="service-specific figures")]
    message: Annotated[str, F(doc="last notable event")] = ""


@contract("splc.ArtifactAnnounced", version=1, stream="artifacts", qos=Qos.LOSSLESS)
class ArtifactAnnounced(Contract):
    """A file a service produced, fetchable by hash from ``keys.artifact_data``."""

    kind: Annotated[str, F(doc="dataset, reward_model, policy, report, recording, ...")]
    name: Annotated[str, F(doc="human-readable file name")]
    sha256: Annotated[str, F(doc="hex SHA-256 of the bytes")]
    size_bytes: Annotated[int, F(unit="B", ge=0)]
    producer: Annotated[str, F(doc="service that serves it")]
    meta: Annotated[dict[str, str], F(doc="free-form metadata (config hash, metrics)")]


@contract("splc.ArtifactChunk", version=1, stream="artifact_chunk", qos=Qos.LOSSLESS)
class ArtifactChunk(Contract):
    """One reply of the artifact queryable."""

    sha256: Annotated[str, F()]
    index: Annotated[int, F(ge=0)]
    count: Annotated[int, F(ge=1)]
    size_bytes: Annotated[int, F(unit="B", ge=0, doc="size of the whole artifact")]
    data: Annotated[bytes, F()]


@contract("splc.Blob", version=1, stream="blob", qos=Qos.LOSSLESS)
class Blob(Contract):
    """Opaque bytes with a counter, for benchmarks and bus tests."""

    index: Annotated[int, F(ge=0)]
    stamp_ns: Annotated[int, F(unit="ns", ge=0)]
    data: Annotated[bytes, F()]


@contract("splc.JobFinished", version=1, stream="jobs/finished", qos=Qos.LOSSLESS)
class JobFinished(Contract):
    """A job service (reward training, relabelling, policy training) is done; where its outputs are."""

    job: Annotated[str, F(doc="service instance that ran the job")]
    kind: Annotated[str, F(doc="reward_model, relabel, policy, ...")]
    ok: Annotated[bool, F()]
    outputs: Annotated[dict[str, str], F(doc="name -> local path (and sha256 via the artifact announcement)")]
    metrics: Annotated[dict[str, float], F(doc="held-out accuracy, AUC, steps/s, ...")]
    message: Annotated[str, F()] = ""
