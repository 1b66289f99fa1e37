"""Reading recordings: raw records or decoded contracts, from one or many files, in time order."""
from __future__ import annotations

import heapq
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import zstandard
from mcap.reader import make_reader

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


def _iter_file(path: Path, keys: set[str] | None, contract: str | None = None) -> Iterator[tuple[int, int, Record]]:
    try:
        yield from _iter_file_unchecked(path, keys, contract)
    except (ValueError, OSError, zstandard.ZstdError) as exc:  # mcap's CRCValidationError is a ValueError
        if isinstance(exc, SplcError):
            raise
        bad = damaged_chunk(path)
        if bad is None:
            raise
        raise RecordingDamaged(f"{path}: the chunk at byte offset {bad[0]} is damaged ({bad[1]})") from None


def _iter_file_unchecked(path: Path, keys: set[str] | None, contract: str | None) -> Iterator[tuple[int, int, Record]]:
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)  # a flipped byte is an error, never a wrong value
        topics = None
        if contract is not None:  # read only the chunks of channels that carry this contract
            summary = reader.get_summary()
            if summary is not None:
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


def iter_records(paths: Iterable[str | Path], keys: Iterable[str] | None = None, contract: str | None = None) -> Iterator[Record]:
    """Every message of every file, merged by log time (ties keep file order).

    ``contract`` keeps only channels recorded with that contract name.
    """
    wanted = set(keys) if keys is not None else None
    streams = [
        ((t, i, n, r) for t, n, r in _iter_file(p, wanted, contract)) for i, p in enumerate(expand(paths))
    ]
    for _t, _i, _n, rec in heapq.merge(*streams):
        yield rec


def iter_contracts(paths: Iterable[str | Path], contract: type[C] | None = None,
                   keys: Iterable[str] | None = None, errors: list[ContractError] | None = None) -> Iterator[tuple[Record, Contract]]:
    """Decoded messages; undecodable ones are skipped and appended to ``errors`` if given."""
    import msgpack

    for rec in iter_records(paths, keys, contract.NAME if contract is not None else None):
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
