"""One ROS 2 topic over Zenoh, either mapping: publish CDR with the attachment rmw_zenoh needs, subscribe safely.

Used by both sides: the TurtleBot adapter (:mod:`adapters.turtlebot.robot`)
and the emulator service. Handlers run on a Zenoh callback thread; every
exception they raise is counted here and never propagates into Zenoh.
"""
from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Callable

import zenoh

from adapters.turtlebot.ros_keys import AttachmentStamper, RmwAttachment, RosMapping, SequenceGaps

log = logging.getLogger("splc.turtlebot")
Handler = Callable[[bytes, "RmwAttachment | None", int], None]  # payload, attachment, received ns


@dataclass
class TopicCounters:
    """What one subscriber saw."""

    received: int = 0
    """Samples handled."""
    rejected: int = 0
    """Samples dropped for a missing or malformed rmw_zenoh attachment (strict subscribers only)."""
    errors: int = 0
    """Samples whose handler raised (undecodable CDR, wrong type)."""
    lost: int = 0
    """Samples missed, from gaps in rmw_zenoh sequence numbers."""


class RosPublisher:
    """Publishes CDR payloads of one topic; under rmw_zenoh each with a fresh attachment."""

    def __init__(self, session: zenoh.Session, mapping: RosMapping, topic: str, msgtype: str, *,
                 gid: bytes | None = None, express: bool = True) -> None:
        self.mapping, self.topic, self.msgtype = mapping, topic, msgtype
        self.key = mapping.key(topic, msgtype)
        self.stamper = AttachmentStamper(gid) if mapping.needs_attachment else None
        self._pub = session.declare_publisher(self.key, congestion_control=zenoh.CongestionControl.DROP,
                                              priority=zenoh.Priority.DATA_HIGH, express=express)
        self.published = 0

    def put(self, payload: bytes, timestamp_ns: int | None = None) -> None:
        if self.stamper is not None:
            self._pub.put(payload, attachment=self.stamper.next(timestamp_ns))
        else:
            self._pub.put(payload)
        self.published += 1

    def matching(self) -> bool:
        return bool(self._pub.matching_status.matching)

    def close(self) -> None:
        try:
            self._pub.undeclare()
        except (zenoh.ZError, RuntimeError):
            pass


class RosSubscriber:
    """Calls ``handler(payload, attachment, received_ns)`` for each sample of one topic.

    ``strict``: drop samples without a valid rmw_zenoh attachment, as rmw_zenoh
    itself does (only meaningful under the rmw_zenoh mapping).
    """

    def __init__(self, session: zenoh.Session, mapping: RosMapping, topic: str, msgtype: str, handler: Handler,
                 *, strict: bool = False) -> None:
        self.mapping, self.topic, self.msgtype = mapping, topic, msgtype
        self.key = mapping.key(topic, msgtype)
        self.strict = strict and mapping.needs_attachment
        self.counters = TopicCounters()
        self._gaps = SequenceGaps()
        self._handler = handler
        self._lock = threading.Lock()
        self._last_warn = 0.0
        self._sub = session.declare_subscriber(self.key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            now = time.time_ns()
            att = RmwAttachment.parse(sample.attachment) if self.mapping.needs_attachment else None
            if self.strict and att is None:
                self.counters.rejected += 1
                return
            if att is not None:
                with self._lock:
                    self.counters.lost += self._gaps.observe(att)
            self._handler(sample.payload.to_bytes(), att, now)
            self.counters.received += 1
        except Exception as exc:  # never into Zenoh's callback thread
            self.counters.errors += 1
            if time.monotonic() - self._last_warn > 5.0:
                self._last_warn = time.monotonic()
                log.warning("dropped a sample on %s (%s): %r", self.key, self.msgtype, exc)

    def close(self) -> None:
        try:
            self._sub.undeclare()
        except (zenoh.ZError, RuntimeError):
            pass
