"""The key-expression scheme. No other module writes key strings by hand.

    splc/<robot>/<stream>              data streams of one robot or simulated world group
    splc/health/<service>              liveliness token of a running service
    splc/svc/<service>/<query>         a service's queryables (status, counters)
    splc/artifacts/announce/<kind>     artifact announcements (datasets, models, reports)
    splc/artifacts/data/<sha256>       artifact bytes, served by a queryable
    splc/control/<robot>/stop          emergency stop, always wins
"""
from __future__ import annotations

import re

ROOT = "splc"
_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")


def _chunk(value: str, what: str) -> str:
    if not _CHUNK.match(value):
        raise ValueError(f"{what} {value!r} must be a non-empty key chunk of [A-Za-z0-9_.-]")
    return value


def stream(robot: str, name: str) -> str:
    """Key of a data stream, e.g. ``splc/sim0/odom``. ``name`` may hold several chunks."""
    parts = name.split("/")
    for p in parts:
        _chunk(p, "stream")
    return f"{ROOT}/{_chunk(robot, 'robot')}/{name}"


def streams_under(robot: str, prefix: str) -> str:
    """Every stream of ``robot`` below ``prefix``, e.g. ``splc/sim0/preferences/**``."""
    return stream(robot, prefix) + "/**"


def robot_streams(robot: str) -> str:
    """Every stream of one robot."""
    return f"{ROOT}/{_chunk(robot, 'robot')}/**"


def health(service: str) -> str:
    return f"{ROOT}/health/{_chunk(service, 'service')}"


HEALTH_ALL = f"{ROOT}/health/**"


def service_of_health_key(key: str) -> str:
    prefix = f"{ROOT}/health/"
    if not key.startswith(prefix):
        raise ValueError(f"not a health key: {key!r}")
    return key[len(prefix):]


def service_query(service: str, query: str) -> str:
    return f"{ROOT}/svc/{_chunk(service, 'service')}/{_chunk(query, 'query')}"


SERVICE_STATUS_ALL = f"{ROOT}/svc/*/status"
"""Every service's status queryable (a cell's progress is read from its services' replies)."""


def service_queries(service: str) -> str:
    return f"{ROOT}/svc/{_chunk(service, 'service')}/**"


def artifact_announce(kind: str) -> str:
    return f"{ROOT}/artifacts/announce/{_chunk(kind, 'artifact kind')}"


ARTIFACT_ANNOUNCE_ALL = f"{ROOT}/artifacts/announce/*"


def artifact_data(sha256: str) -> str:
    if not re.fullmatch(r"[0-9a-f]{64}", sha256):
        raise ValueError(f"artifact hash {sha256!r} must be 64 lowercase hex digits")
    return f"{ROOT}/artifacts/data/{sha256}"


def stop(robot: str) -> str:
    return f"{ROOT}/control/{_chunk(robot, 'robot')}/stop"


STOP_ALL = f"{ROOT}/control/*/stop"
"""Every robot's stop key (the launcher may stop any robot whose path froze)."""


EVERYTHING = f"{ROOT}/**"
