"""Field specifications for contracts: units, ranges and array layouts.

A contract field is a dataclass field annotated with ``typing.Annotated[T, Spec]``.
The spec carries what the wire format cannot: the SI unit, the allowed range and,
for arrays, the dtype and shape. Validation and the JSON Schema are both derived
from these specs, so there is one place to read what a message means.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Qos(Enum):
    """Delivery policy of a stream; the bus adapter maps it to Zenoh QoS."""

    LOSSLESS = "lossless"  # congestion control BLOCK: datasets, labels, artifacts, events
    LATEST = "latest"  # drop under pressure, ring buffer of 1: sensors and commands


@dataclass(frozen=True)
class F:
    """A scalar field: ``unit`` is SI (REP-103 frames), bounds are inclusive."""

    unit: str = ""
    doc: str = ""
    ge: float | None = None
    le: float | None = None
    choices: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Arr:
    """A numeric array field, sent as packed little-endian bytes with dtype and shape.

    ``shape`` entries of ``None`` accept any length on that axis. ``finite``
    rejects NaN and Inf for float dtypes; with ``finite=False`` Inf is allowed
    (a LiDAR beam with no return) but NaN is still rejected.
    """

    dtype: str
    shape: tuple[int | None, ...]
    unit: str = ""
    doc: str = ""
    finite: bool = True
    ge: float | None = None
    le: float | None = None
