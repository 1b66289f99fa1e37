"""A minimal Foxglove WebSocket client, as a test's independent reader of ``splc view``.

The protocol is Foxglove's WebSocket protocol: ``foxglove.websocket.v1``, which the Foxglove SDK's
server (0.30) offers under its newer name ``foxglove.sdk.v1``; the client asks for both. It speaks it with the ``websockets`` package: it reads the server's ``serverInfo`` and
``advertise`` operations, subscribes to every advertised channel, and decodes each binary message-data
frame (opcode 1: subscription id u32, log time u64, payload) with the schema the channel advertised:
protobuf (a base64 ``FileDescriptorSet``, read with ``google.protobuf``) or JSON.
"""
from __future__ import annotations

import base64
import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


@dataclass
class Channel:
    id: int
    topic: str
    encoding: str
    schema_name: str
    schema: str
    schema_encoding: str
    decode: Any = None
    messages: list[Any] = field(default_factory=list)


def protobuf_decoder(schema_name: str, schema_b64: str) -> Any:
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(schema_b64))
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:  # dependencies come first in a FileDescriptorSet
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))
    return cls.FromString


def receive_from_every_channel(url: str, within_s: float, want: set[str] | None = None) -> dict[str, Channel]:
    """Subscribes to every advertised channel and collects messages until each channel (or each of ``want``) has
    one, or ``within_s`` passes. Returns the channels by topic with their decoded messages."""
    from websockets.sync.client import connect

    channels: dict[int, Channel] = {}
    subscribed: dict[int, int] = {}  # subscription id -> channel id
    deadline = time.monotonic() + within_s
    with connect(url, subprotocols=SUBPROTOCOLS, open_timeout=10, max_size=None) as ws:  # type: ignore[arg-type]
        assert ws.subprotocol in SUBPROTOCOLS
        while time.monotonic() < deadline:
            try:
                frame = ws.recv(timeout=max(0.05, deadline - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(frame, str):
                op = json.loads(frame)
                if op.get("op") == "advertise":
                    new = []
                    for c in op["channels"]:
                        ch = Channel(c["id"], c["topic"], c["encoding"], c.get("schemaName", ""), c.get("schema", ""),
                                     c.get("schemaEncoding", ""))
                        ch.decode = (protobuf_decoder(ch.schema_name, ch.schema) if ch.encoding == "protobuf" else json.loads)
                        channels[ch.id] = ch
                        sub = len(subscribed) + 1
                        subscribed[sub] = ch.id
                        new.append({"id": sub, "channelId": ch.id})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            if frame[0] == MESSAGE_DATA:
                sub, _log_time = struct.unpack_from("<IQ", frame, 1)
                ch = channels[subscribed[sub]]
                ch.messages.append(ch.decode(bytes(frame[13:])))
            topics = {c.topic for c in channels.values() if c.messages}
            if channels and (topics >= want if want else len(topics) == len(channels)):
                break
    return {c.topic: c for c in channels.values()}
