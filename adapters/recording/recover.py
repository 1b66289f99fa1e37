"""Salvage a recording whose writer was killed: every completed chunk comes back.

A killed writer leaves no summary and possibly a torn last record. The
non-seeking reader, in file order, yields every message of every complete chunk
before it hits the damage; those are written to a new, complete file.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.reader import NonSeekingReader
from mcap.records import Channel, Schema
from mcap.writer import CompressionType, Writer


@dataclass(frozen=True)
class RecoverReport:
    source: str
    output: str
    messages: int
    channels: int
    complete: bool
    error: str

    def as_dict(self) -> dict[str, object]:
        return dict(self.__dict__)


def recover(source: str | Path, output: str | Path | None = None) -> RecoverReport:
    src = Path(source)
    dst = Path(output) if output else src.with_name(src.stem + ".recovered.mcap")
    if dst.resolve() == src.resolve():
        raise ValueError("recover: output must differ from the source")
    count, error, complete = 0, "", False
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with open(src, "rb") as f, open(dst, "wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile="", library="splc-recover")
        reader = NonSeekingReader(f, validate_crcs=True)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                cid = channel_ids.get(channel.id)
                if cid is None:
                    cid = _copy_channel(writer, schema, channel, schema_ids)
                    channel_ids[channel.id] = cid
                writer.add_message(cid, log_time=message.log_time, data=message.data,
                                   publish_time=message.publish_time, sequence=message.sequence)
                count += 1
            complete = True
        except Exception as exc:  # the torn tail of a killed file ends the salvage
            error = f"{type(exc).__name__}: {exc}"
        writer.finish()
    return RecoverReport(str(src), str(dst), count, len(channel_ids), complete, error)


def _copy_channel(writer: Writer, schema: Schema | None, channel: Channel, schema_ids: dict[int, int]) -> int:
    sid = 0
    if schema is not None and schema.id != 0:
        sid = schema_ids.get(schema.id, 0)
        if not sid:
            sid = writer.register_schema(schema.name, schema.encoding, schema.data)
            schema_ids[schema.id] = sid
    return writer.register_channel(channel.topic, channel.message_encoding, sid, dict(channel.metadata))
