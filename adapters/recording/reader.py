"""Reading recordings: raw records or decoded contracts, from one or many files, in time order.

A file whose writer was killed has no summary and may end in a torn record. Every
reader here then falls back to a scan of its complete chunks, in file order (as
rosbag2's MCAP storage does with ``AllowFallbackScan``): what the recorder had
flushed is read, the torn tail is skipped, and the file is named once in a
warning (and in ``unfinished`` when the caller passes a list). A complete chunk
that fails its CRC is still an error (:class:`RecordingDamaged`), and a file with
no complete chunk at all is :class:`RecordingUnfinished`.
"""
from __future__ import annotations

import heapq
import logging
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import McapReader, NonSeekingReader, make_reader
from mcap.summary import Summary

from contracts import REGISTRY, Contract, ContractError
from contracts.errors import SplcError

C = TypeVar("C", bound=Contract)


@dataclass(frozen=True)
class Record:
    key: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    publisher: str
    data: bytes


def expand(paths: Iterable[str | Path]) -> list[Path]:
    """Files, or directories holding ``*.mcap`` files, in name order."""
    out: list[Path] = []
    for p in map(Path, paths):
        out.extend(sorted(p.glob("*.mcap")) if p.is_dir() else [p])
    return out


class RecordingDamaged(SplcError, ValueError):
    """A recording's chunk fails its CRC or does not decompress; the message names the file and the chunk's offset."""


class RecordingUnfinished(SplcError, ValueError):
    """A recording that was never closed holds not one complete chunk: there is nothing to read."""


@dataclass(frozen=True)
class Unfinished:
    """A file read by the fallback scan: the ``messages`` of its complete chunks (before any key or contract
    filter); its torn tail was skipped."""

    path: Path
    messages: int
    size: int

    def describe(self) -> str:
        return (f"{self.path}: not closed (its recorder was killed?): read the {self.messages} messages of its "
                f"complete chunks, skipped the torn tail; splc recover {self.path} writes a closed copy")


log = logging.getLogger("splc.recording")
_TORN_TAIL = (EndOfFile, struct.error)
"""What the mcap reader raises where a record runs past the end of the file: the tail a killed writer leaves."""


def damaged_chunk(path: Path) -> tuple[int, str] | None:
    """The offset of the first chunk of ``path`` that fails its CRC or its decompression, and why (None: all good).
    A diagnostic pass over the chunk index, run once reading has failed."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader, get_chunk_data_stream

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        if summary is None:
            return None
        for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            f.seek(index.chunk_start_offset)
            try:
                record = next(iter(StreamReader(f, skip_magic=True, emit_chunks=True).records))
                if not isinstance(record, Chunk):
                    return index.chunk_start_offset, f"no chunk there ({type(record).__name__})"
                get_chunk_data_stream(record, validate_crc=True)
            except Exception as exc:  # CRCValidationError, a zstd error, a torn record
                return index.chunk_start_offset, f"{type(exc).__name__}: {exc}"
    return None


def _iter_file(path: Path, keys: set[str] | None, contract: str | None = None,
               unfinished: list[Unfinished] | None = None) -> Iterator[tuple[int, int, Record]]:
    with open(path, "rb") as f:
        try:
            reader = make_reader(f, validate_crcs=True)  # a flipped byte is an error, never a wrong value
            summary = reader.get_summary()  # kept by the reader: iter_messages does not read it again
            finished = True
        except (McapError, struct.error, ValueError):  # no footer (or not even the magic, a writer killed at once): never finished
            summary, finished = None, False
        if finished:
            try:
                yield from _iter_finished(reader, summary, keys, contract)
            except (ValueError, OSError, zstandard.ZstdError) as exc:  # mcap's CRCValidationError is a ValueError
                if isinstance(exc, SplcError):
                    raise
                bad = damaged_chunk(path)
                if bad is None:
                    raise
                raise RecordingDamaged(f"{path}: the chunk at byte offset {bad[0]} is damaged ({bad[1]})") from None
            return
    yield from _scan_complete_chunks(path, keys, contract, unfinished)


def _scan_complete_chunks(path: Path, keys: set[str] | None, contract: str | None,
                          unfinished: list[Unfinished] | None) -> Iterator[tuple[int, int, Record]]:
    """Every message of every complete chunk of an unfinished file, in file order; the torn tail ends the scan."""
    n = total = 0
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        try:
            for _schema, channel, message in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                total += 1
                if keys is not None and channel.topic not in keys:
                    continue
                if contract is not None and channel.metadata.get("contract") != contract:
                    continue
                n += 1
                yield message.log_time, n, Record(channel.topic, message.log_time, message.publish_time, message.sequence,
                                                  channel.metadata.get("publisher", ""), bytes(message.data))
        except _TORN_TAIL:
            pass
        except (McapError, ValueError, zstandard.ZstdError) as exc:  # a complete chunk that fails its CRC, say
            raise RecordingDamaged(f"{path}: damaged before byte {f.tell()} ({type(exc).__name__}: {exc})") from None
    if total == 0:
        raise RecordingUnfinished(f"{path}: not closed, and not one chunk of it is complete: nothing to read")
    report = Unfinished(path, total, size)
    log.warning("%s", report.describe())
    if unfinished is not None:
        unfinished.append(report)


def _iter_finished(reader: McapReader, summary: Summary | None, keys: set[str] | None,
                   contract: str | None) -> Iterator[tuple[int, int, Record]]:
    topics = None
    if contract is not None and summary is not None:  # read only the chunks of channels that carry this contract
        topics = sorted({c.topic for c in summary.channels.values() if c.metadata.get("contract") == contract})
        if not topics:
            return
    for n, (_schema, channel, message) in enumerate(reader.iter_messages(topics=topics, log_time_order=True)):
        if keys is not None and channel.topic not in keys:
            continue
        if contract is not None and channel.metadata.get("contract") != contract:
            continue
        rec = Record(channel.topic, message.log_time, message.publish_time, message.sequence,
                     channel.metadata.get("publisher", ""), bytes(message.data))
        yield message.log_time, n, rec


def iter_records(paths: Iterable[str | Path], keys: Iterable[str] | None = None, contract: str | None = None,
                 unfinished: list[Unfinished] | None = None) -> Iterator[Record]:
    """Every message of every file, merged by log time (ties keep file order).

    ``contract`` keeps only channels recorded with that contract name. Files that were never closed are read by
    the fallback scan and appended to ``unfinished``.
    """
    wanted = set(keys) if keys is not None else None
    streams = [
        ((t, i, n, r) for t, n, r in _iter_file(p, wanted, contract, unfinished)) for i, p in enumerate(expand(paths))
    ]
    for _t, _i, _n, rec in heapq.merge(*streams):
        yield rec


def iter_contracts(paths: Iterable[str | Path], contract: type[C] | None = None,
                   keys: Iterable[str] | None = None, errors: list[ContractError] | None = None,
                   unfinished: list[Unfinished] | None = None) -> Iterator[tuple[Record, Contract]]:
    """Decoded messages; undecodable ones are skipped and appended to ``errors`` if given."""
    import msgpack

    for rec in iter_records(paths, keys, contract.NAME if contract is not None else None, unfinished):
        try:
            if contract is not None:
                yield rec, contract.decode(rec.data)
                continue
            raw = msgpack.unpackb(rec.data, raw=False)
            cls = REGISTRY.get(raw.get("_c")) if isinstance(raw, dict) else None
            if cls is None:
                raise ContractError("?", "_c", f"unknown contract on {rec.key}")
            yield rec, cls.from_wire(raw)
        except ContractError as exc:
            if errors is not None:
                errors.append(exc)
        except Exception as exc:  # malformed msgpack in a foreign file
            if errors is not None:
                errors.append(ContractError("?", "<payload>", str(exc)))
