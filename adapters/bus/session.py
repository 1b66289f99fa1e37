"""The Zenoh bus: typed publishers and subscribers of contracts, queries, liveliness.

Every publisher stamps a per-publisher sequence number in the attachment; every
subscriber decodes on its own worker thread, counts what it rejects, and never
lets a bad message or a failing handler kill the process.
"""
from __future__ import annotations

import collections
import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Generic, TypeVar

import zenoh

from adapters.bus.config import BusConfig
from adapters.bus.ratelimit import RateLimitedLog
from adapters.bus.stamps import GapCounter, Stamp, Stamper, parse_stamp
from contracts import MAX_BYTES, Contract, ContractError, Qos
from contracts.errors import SplcError

log = logging.getLogger("splc.bus")
C = TypeVar("C", bound=Contract)


class BusError(SplcError, RuntimeError):
    """The bus could not be opened or used."""


class BusConnectError(BusError):
    """No peer or router answered: wrong credentials, wrong endpoint, or nothing running."""


@dataclass
class Counters:
    """Per-bus traffic counters, the ones ``splc status`` shows."""

    received: int = 0
    published: int = 0
    dropped: int = 0
    lost: int = 0
    skipped: int = 0
    handler_errors: int = 0
    invalid_stamps: int = 0
    """Attachments whose sequence jumped implausibly far (adapters.bus.stamps.MAX_PLAUSIBLE_GAP): not losses."""
    oversize: int = 0
    """Payloads over their key's size limit (the contract's ``MAX_BYTES``), dropped before they were copied or
    decoded; also counted in ``dropped``."""
    superseded: int = 0
    """Samples of a newest-only (LATEST) subscription replaced by a newer one before they were handled (a gap in a
    publisher's sequence shows as ``skipped``; this counts them even without sequence stamps)."""

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Received(Generic[C]):
    msg: C
    key: str
    stamp: Stamp | None


@dataclass(frozen=True)
class RawSample:
    key: str
    payload: bytes
    attachment: bytes | None
    received_ns: int


def _qos_args(qos: Qos) -> dict[str, object]:
    if qos is Qos.LOSSLESS:
        return {"congestion_control": zenoh.CongestionControl.BLOCK, "priority": zenoh.Priority.DATA}
    return {"congestion_control": zenoh.CongestionControl.DROP, "priority": zenoh.Priority.DATA_HIGH, "express": True}


class Publisher:
    """Publishes raw payloads on one key with a sequence stamp."""

    def __init__(self, bus: Bus, key: str, qos: Qos) -> None:
        self.key, self.qos, self._bus = key, qos, bus
        self._pub = bus.session.declare_publisher(key, **_qos_args(qos))
        bus.published_keys.add(key)
        self.stamper = Stamper()

    def put_bytes(self, payload: bytes) -> None:
        self._pub.put(payload, attachment=self.stamper.next())
        self._bus.counters.published += 1

    def matching(self) -> bool:
        """True when at least one subscriber is known for this key."""
        return bool(self._pub.matching_status.matching)

    def wait_for_subscribers(self, timeout_s: float, stop: threading.Event | None = None) -> bool:
        """True once a subscriber matches; False after ``timeout_s`` or when ``stop`` is set (a service stopping)."""
        deadline = time.monotonic() + timeout_s
        while not self.matching():
            if time.monotonic() > deadline or (stop is not None and stop.is_set()):
                return False
            time.sleep(0.01)
        return True

    def close(self) -> None:
        try:
            self._pub.undeclare()
        except zenoh.ZError:
            pass


class ContractPublisher(Publisher, Generic[C]):
    def __init__(self, bus: Bus, contract: type[C], key: str, qos: Qos) -> None:
        super().__init__(bus, key, qos)
        self.contract = contract

    def publish(self, msg: C) -> None:
        if not isinstance(msg, self.contract):
            raise TypeError(f"{self.key} carries {self.contract.NAME}, not {type(msg).__name__}")
        self.put_bytes(msg.encode())


class Subscription:
    """A Zenoh subscriber whose samples are handled in order on a worker thread.

    LOSSLESS: a bounded queue that blocks the transport when full (back-pressure, no
    loss). LATEST: a ring of one, so the handler always sees the newest sample; the
    sequence gaps it jumps over are counted as ``skipped``.
    """

    def __init__(self, bus: Bus, key: str, qos: Qos, handle: Callable[[RawSample], None], capacity: int = 4096,
                 max_bytes: int = MAX_BYTES) -> None:
        self.key, self.qos, self._bus, self._handle, self.max_bytes = key, qos, bus, handle, max_bytes
        self.gaps = GapCounter()
        self.received = self.dropped = self.skipped = self.lost = 0
        self._queue: collections.deque[RawSample] = collections.deque(maxlen=1 if qos is Qos.LATEST else None)
        self._capacity = 1 if qos is Qos.LATEST else capacity
        self._cond = threading.Condition()
        self._closed = False
        bus.subscribed_keys.add(key)
        self._thread = threading.Thread(target=self._run, name=f"sub:{key}", daemon=True)
        self._thread.start()
        self._sub = bus.session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        size = len(sample.payload)
        if size > self.max_bytes:  # before the copy out of Zenoh's buffer and before any decoding or logging
            self.dropped += 1
            self._bus.counters.dropped += 1
            self._bus.counters.oversize += 1
            self._bus.ratelog.warning(f"oversize:{self.key}", "dropped a %d-byte message on %s (limit %d bytes)",
                                      size, self.key, self.max_bytes)
            return
        att = sample.attachment
        raw = RawSample(str(sample.key_expr), sample.payload.to_bytes(), att.to_bytes() if att is not None else None, time.time_ns())
        with self._cond:
            if self.qos is Qos.LOSSLESS:
                while len(self._queue) >= self._capacity and not self._closed:
                    self._cond.wait(0.1)  # back-pressure onto the Zenoh transport
            elif self._queue:  # the ring of one: the sample waiting is replaced, never handled
                self._bus.counters.superseded += 1
            self._queue.append(raw)
            self._cond.notify_all()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closed:
                    self._cond.wait(0.5)
                if self._closed and not self._queue:
                    return
                raw = self._queue.popleft()
                self._cond.notify_all()
            stamp = parse_stamp(raw.attachment)
            if stamp is not None:
                invalid = self.gaps.invalid
                missed = self.gaps.observe(stamp)
                if self.gaps.invalid != invalid:
                    self._bus.counters.invalid_stamps += 1
                if missed:
                    if self.qos is Qos.LATEST:
                        self.skipped += missed
                        self._bus.counters.skipped += missed
                    else:
                        self.lost += missed
                        self._bus.counters.lost += missed
            try:
                self._handle(raw)
            except Exception as exc:  # a handler bug must not kill the service
                self._bus.counters.handler_errors += 1
                self._bus.ratelog.warning(f"handler:{self.key}", "handler for %s failed: %r", self.key, exc)

    def backlog(self) -> int:
        return len(self._queue)

    def drain(self, timeout_s: float = 5.0) -> bool:
        """Wait until every queued sample has been handled."""
        deadline = time.monotonic() + timeout_s
        while self._queue and time.monotonic() < deadline:
            time.sleep(0.005)
        return not self._queue

    def close(self) -> None:
        try:
            self._sub.undeclare()
        except (zenoh.ZError, RuntimeError):
            pass
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(timeout=5.0)


class Bus:
    """One Zenoh session plus the bookkeeping every service needs."""

    def __init__(self, session: zenoh.Session, config: BusConfig) -> None:
        self.session, self.config = session, config
        self.counters = Counters()
        self.ratelog = RateLimitedLog(log)
        self._closeables: list[object] = []
        self._lock = threading.Lock()
        self.published_keys: set[str] = set()  # what this session declared publishers on (for ACL checks)
        self.subscribed_keys: set[str] = set()  # what it subscribes to (in status replies: what a fuzzer may aim at)

    # -- lifecycle ------------------------------------------------------------------
    @classmethod
    def open(cls, config: BusConfig | None = None) -> Bus:
        config = config or BusConfig()
        if config.embedded:
            try:
                session = zenoh.open(_zenoh_config(config, claim_hub=True))
            except zenoh.ZError as exc:
                if "in use" not in str(exc):
                    raise BusError(f"cannot open Zenoh session: {exc}") from None
                session = zenoh.open(_zenoh_config(config, claim_hub=False))
        else:
            session = _open_with_retry(config)
        bus = cls(session, config)
        if config.require_peers_s > 0:
            bus.wait_for_peers(config.require_peers_s)
        return bus

    def wait_for_peers(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.peers():
            if time.monotonic() > deadline:
                self.close()
                raise BusConnectError(
                    f"no Zenoh peer or router reachable within {timeout_s:.1f} s "
                    f"(mode {self.config.mode}, connect {list(self.config.connect) or [self.config.hub]}): "
                    "check the endpoint and the credentials; a wrong password is only visible this way"
                )
            time.sleep(0.05)

    def peers(self) -> list[str]:
        info = self.session.info
        return [str(z) for z in list(info.peers_zid()) + list(info.routers_zid())]

    def close(self) -> None:
        with self._lock:
            items, self._closeables = self._closeables, []
        for item in reversed(items):
            try:
                item.close()  # type: ignore[attr-defined]
            except Exception:
                pass
        try:
            self.session.close()
        except zenoh.ZError:
            pass

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _keep(self, item: object) -> None:
        with self._lock:
            self._closeables.append(item)

    # -- pub/sub --------------------------------------------------------------------
    def publisher(self, contract: type[C], key: str, qos: Qos | None = None) -> ContractPublisher[C]:
        pub = ContractPublisher(self, contract, key, qos or contract.QOS)
        self._keep(pub)
        return pub

    def raw_publisher(self, key: str, qos: Qos) -> Publisher:
        pub = Publisher(self, key, qos)
        self._keep(pub)
        return pub

    def subscribe(
        self,
        contract: type[C],
        key: str,
        handler: Callable[[Received[C]], None],
        qos: Qos | None = None,
        capacity: int = 4096,
    ) -> Subscription:
        """Decode ``contract`` messages on ``key``; malformed ones are counted and dropped."""

        def handle(raw: RawSample) -> None:
            try:
                msg = contract.decode(raw.payload)
            except ContractError as exc:
                self.counters.dropped += 1
                sub.dropped += 1
                self.ratelog.warning(f"bad:{key}", "dropped malformed message on %s: %s", raw.key, exc)
                return
            self.counters.received += 1
            sub.received += 1
            handler(Received(msg, raw.key, parse_stamp(raw.attachment)))

        sub = Subscription(self, key, qos or contract.QOS, handle, capacity, max_bytes=contract.MAX_BYTES)
        self._keep(sub)
        return sub

    def subscribe_raw(self, key: str, handler: Callable[[RawSample], None], qos: Qos = Qos.LOSSLESS, capacity: int = 65536,
                      max_bytes: int = MAX_BYTES) -> Subscription:
        """Undecoded samples; larger than ``max_bytes`` (pass the contract's ``MAX_BYTES`` when there is one) dropped."""
        sub = Subscription(self, key, qos, handler, capacity, max_bytes)
        self._keep(sub)
        return sub

    # -- queries --------------------------------------------------------------------
    def serve(self, key: str, handler: Callable[[zenoh.Query], None]) -> object:
        """Declare a queryable; the handler replies with ``query.reply(key, payload)``."""

        def on_query(query: zenoh.Query) -> None:
            try:
                handler(query)
            except Exception as exc:
                self.counters.handler_errors += 1
                self.ratelog.warning(f"query:{key}", "query handler for %s failed: %r", key, exc)
                try:
                    query.reply_err(str(exc))
                except Exception:
                    pass

        q = self.session.declare_queryable(key, on_query)
        self._keep(_Undeclarer(q))
        return q

    def query(self, selector: str, payload: bytes | None = None, timeout_s: float = 2.0,
              max_bytes: int = MAX_BYTES) -> list[tuple[str, bytes]]:
        """All ok replies as (key, payload); error replies, and replies over ``max_bytes``, are logged and skipped."""
        out = []
        for reply in self.session.get(selector, payload=payload, timeout=timeout_s):
            if reply.ok is not None:
                if len(reply.ok.payload) > max_bytes:
                    self.counters.oversize += 1
                    self.ratelog.warning(f"oversize-reply:{selector}", "skipped a %d-byte reply to %s (limit %d bytes)",
                                         len(reply.ok.payload), selector, max_bytes)
                    continue
                out.append((str(reply.ok.key_expr), reply.ok.payload.to_bytes()))
            else:
                log.debug("error reply to %s: %s", selector, reply.err.payload.to_bytes())
        return out

    # -- liveliness -----------------------------------------------------------------
    def declare_token(self, key: str) -> object:
        token = self.session.liveliness().declare_token(key)
        self._keep(_Undeclarer(token))
        return token

    def tokens(self, pattern: str, timeout_s: float = 1.0) -> list[str]:
        return sorted({str(r.ok.key_expr) for r in self.session.liveliness().get(pattern, timeout=timeout_s) if r.ok is not None})

    def watch_tokens(self, pattern: str, on_change: Callable[[str, bool], None]) -> object:
        """Calls ``on_change(key, alive)`` for current tokens and for every later change."""

        def cb(sample: zenoh.Sample) -> None:
            on_change(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        sub = self.session.liveliness().declare_subscriber(pattern, cb, history=True)
        self._keep(_Undeclarer(sub))
        return sub


@dataclass
class _Undeclarer:
    entity: object
    done: bool = field(default=False)

    def close(self) -> None:
        if not self.done:
            self.done = True
            try:
                self.entity.undeclare()  # type: ignore[attr-defined]
            except Exception:
                pass


def _open_with_retry(config: BusConfig) -> zenoh.Session:
    """A client cannot open before its router listens: retry for ``require_peers_s``."""
    deadline = time.monotonic() + max(config.require_peers_s, 0.0)
    while True:
        try:
            return zenoh.open(_zenoh_config(config, claim_hub=False))
        except zenoh.ZError as exc:
            if time.monotonic() >= deadline:
                raise BusConnectError(f"cannot open Zenoh session ({config.mode}): {exc}") from None
            time.sleep(0.2)


def _zenoh_config(config: BusConfig, claim_hub: bool) -> zenoh.Config:
    conf = zenoh.Config.from_file(config.config_file) if config.config_file else zenoh.Config()
    for key, value in config.zenoh_settings(claim_hub):
        try:
            conf.insert_json5(key, value)
        except zenoh.ZError as exc:
            raise BusError(f"bus setting {key}={value}: {exc}") from None
    return conf
