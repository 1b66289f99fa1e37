"""MCAP writing for bus recordings.

One MCAP channel per (key, publisher): the topic is the Zenoh key, the channel
metadata names the publisher id, and the message ``sequence`` field carries its
sequence number, so losses stay countable in the file. Message encoding is
``msgpack`` (a registered MCAP encoding); the schema is the contract's JSON
Schema (encoding ``jsonschema``), or schema id 0 for payloads of unknown type.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import msgpack
from mcap.writer import CompressionType, Writer

from contracts import REGISTRY, json_schema, peek_header

MESSAGE_ENCODING = "msgpack"
SCHEMA_ENCODING = "jsonschema"
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def contract_name_of(payload: bytes) -> str | None:
    """The contract name in a payload's header, or None if it has none."""
    try:
        header = peek_header(msgpack.unpackb(payload, raw=False))
    except Exception:
        return None
    return header[0] if header else None


@dataclass
class McapFile:
    """An open MCAP file that registers schemas and channels on first use."""

    path: Path
    compression: str = "zstd"
    chunk_size: int = 1024 * 1024
    _stream: BinaryIO = field(init=False)
    _writer: Writer = field(init=False)
    _schemas: dict[str, int] = field(default_factory=dict, init=False)
    _channels: dict[tuple[str, str], int] = field(default_factory=dict, init=False)
    messages: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = open(self.path, "wb")
        self._writer = Writer(self._stream, chunk_size=self.chunk_size, compression=COMPRESSIONS[self.compression])
        self._writer.start(profile="", library="splc-recorder")

    def channel(self, key: str, publisher: str, payload: bytes, qos: str = "") -> int:
        found = self._channels.get((key, publisher))
        if found is not None:
            return found
        name = contract_name_of(payload)
        schema_id = self._schema(name) if name else 0
        meta = {"publisher": publisher, "contract": name or "", "qos": qos}
        cid = self._writer.register_channel(topic=key, message_encoding=MESSAGE_ENCODING, schema_id=schema_id, metadata=meta)
        self._channels[(key, publisher)] = cid
        return cid

    def _schema(self, name: str) -> int:
        if name in self._schemas:
            return self._schemas[name]
        cls = REGISTRY.get(name)
        if cls is None:
            return 0
        data = json.dumps(json_schema(cls), separators=(",", ":")).encode()
        sid = self._writer.register_schema(name=name, encoding=SCHEMA_ENCODING, data=data)
        self._schemas[name] = sid
        return sid

    def write(self, channel_id: int, log_time_ns: int, publish_time_ns: int, sequence: int, payload: bytes) -> None:
        self._writer.add_message(channel_id, log_time=log_time_ns, data=payload,
                                 publish_time=publish_time_ns, sequence=sequence & 0xFFFFFFFF)
        self.messages += 1

    def flush(self) -> None:
        """End the open chunk and push it to the OS, so a killed process loses at most this period."""
        self._writer.flush()

    def size(self) -> int:
        return self._stream.tell()

    def close(self) -> None:
        self._writer.finish()
        self._stream.close()
