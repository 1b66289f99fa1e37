"""Per-publisher sequence stamps carried in the Zenoh attachment, and loss counting.

Attachment layout (32 bytes, little-endian): 16-byte publisher id, uint64 sequence
number starting at 0, int64 wall-clock publish time in ns. Any receiver (a
subscriber, the recorder, a replayed file) can count gaps per publisher.
"""
from __future__ import annotations

import os
import struct
import threading
import time
from dataclasses import dataclass

_FMT = struct.Struct("<16sQq")
ATTACHMENT_SIZE = _FMT.size
_SEQ_LIMIT = 2**64 - 1  # the next expected number stays a uint64 (status replies carry it)


@dataclass(frozen=True)
class Stamp:
    publisher: bytes
    seq: int
    stamp_ns: int

    @property
    def publisher_hex(self) -> str:
        return self.publisher.hex()


def new_publisher_id() -> bytes:
    return os.urandom(16)


class Stamper:
    """Stamps consecutive sequence numbers for one publisher; thread-safe."""

    def __init__(self, publisher_id: bytes | None = None) -> None:
        self.publisher_id = publisher_id or new_publisher_id()
        self._next = 0
        self._lock = threading.Lock()

    def next(self) -> bytes:
        with self._lock:
            seq = self._next
            self._next += 1
        return _FMT.pack(self.publisher_id, seq, time.time_ns())

    @property
    def count(self) -> int:
        return self._next


def parse_stamp(attachment: bytes | None) -> Stamp | None:
    if attachment is None or len(attachment) != ATTACHMENT_SIZE:
        return None
    pub, seq, ns = _FMT.unpack(attachment)
    return Stamp(pub, seq, ns)


def pack_stamp(stamp: Stamp) -> bytes:
    return _FMT.pack(stamp.publisher, stamp.seq, stamp.stamp_ns)


MAX_PLAUSIBLE_GAP = 1_000_000
"""A jump in one publisher's sequence larger than this is not counted as lost messages but as an invalid
stamp (a crafted or corrupted attachment: a real publisher cannot lose a million messages between two that
arrive); the receiver takes the new number as that publisher's baseline."""


class GapCounter:
    """Counts sequence gaps per publisher.

    ``gaps`` are messages never seen (lost, or skipped on a latest-only stream);
    ``late`` are messages that arrived after a later one (reordering or duplicates);
    ``invalid`` are stamps whose jump exceeds :data:`MAX_PLAUSIBLE_GAP` (stamps are untrusted input,
    so no single message can add more than that to ``gaps``, and the counters stay small integers).
    The first message of a publisher sets its baseline, so joining late is not a loss;
    use ``expect_from_zero`` where the receiver was up before the publisher.
    """

    def __init__(self, expect_from_zero: bool = False) -> None:
        self._next: dict[bytes, int] = {}
        self.expect_from_zero = expect_from_zero
        self.gaps = 0
        self.late = 0
        self.invalid = 0
        self.seen = 0

    def observe(self, stamp: Stamp) -> int:
        """Record one message; returns how many were missed just before it."""
        self.seen += 1
        expected = self._next.get(stamp.publisher)
        if expected is None:
            expected = 0 if self.expect_from_zero else stamp.seq
        if stamp.seq < expected:
            self.late += 1
            return 0
        missed = stamp.seq - expected
        self._next[stamp.publisher] = min(stamp.seq + 1, _SEQ_LIMIT)
        if missed > MAX_PLAUSIBLE_GAP:
            self.invalid += 1
            return 0
        self.gaps += missed
        return missed

    def per_publisher_next(self) -> dict[str, int]:
        return {p.hex(): n for p, n in self._next.items()}
