"""Recorder service: chosen key expressions into MCAP, flushed every second, rotated.

The Zenoh callback only appends to a pending list; one writer thread turns the
list into MCAP records, so a slow disk slows publishers down (lossless keys
block) instead of losing data. Per-key counts and sequence gaps are reported at
stop and in the status reply.

A stop first lets the messages in flight arrive (until the keys are quiet for
``STOP_QUIET_S``, at most ``STOP_LINGER_S``), then completes the file and its
report, and only then releases the Zenoh subscribers: a teardown of Zenoh that
hangs costs time, never the file. What still arrives after the file is complete
is counted (``after_stop``) and named in the log, not lost silently.
"""
from __future__ import annotations

import dataclasses
import json
import threading
import time
from collections import defaultdict
from pathlib import Path

import zenoh

from adapters.bus.stamps import GapCounter, parse_stamp
from adapters.recording import McapFile
from contracts import MAX_BYTES
from contracts.keys import EVERYTHING
from services.runtime import ConfigError, Service, ServiceConfig, opt

STOP_QUIET_S = 0.1
"""A stop waits until no message has arrived for this long (the ones in flight at the stop request)..."""
STOP_LINGER_S = 1.0
"""...but no longer than this on keys that never pause."""


@dataclasses.dataclass(frozen=True)
class RecorderConfig(ServiceConfig):
    keys: tuple[str, ...] = (EVERYTHING,)
    """Key expressions to record (comma-separated on the command line)."""
    out_dir: str = "runs/recordings"
    """Directory for the MCAP files."""
    prefix: str = "splc"
    """File name prefix; files are <prefix>_<UTC time>_<index>.mcap."""
    compression: str = opt("zstd", choices=("zstd", "lz4", "none"))
    """Chunk compression."""
    chunk_kib: int = opt(1024, ge=4)
    """Target chunk size before compression, KiB."""
    flush_s: float = opt(0.5, gt=0, le=1.0)
    """Longest time a message waits before its chunk is on disk (at most 1 s)."""
    rotate_mb: float = opt(1024.0, gt=0)
    """Start a new file after this many MB."""
    rotate_s: float = opt(0.0, ge=0)
    """Start a new file after this many seconds (0: never)."""
    max_pending: int = opt(200_000, ge=1000)
    """Messages buffered before the recorder applies back-pressure to the bus."""
    max_message_bytes: int = opt(MAX_BYTES, ge=1024)
    """A larger message is not recorded but counted (``oversize`` in the status and the report): a flood of huge
    payloads must not fill the recorder's memory."""

    def validate(self) -> None:
        if not self.keys:
            raise ConfigError("keys: give at least one key expression")
        for k in self.keys:
            try:
                zenoh.KeyExpr(k)
            except zenoh.ZError as exc:
                raise ConfigError(f"keys: {k!r} is not a valid key expression ({exc})") from None


class RecorderService(Service[RecorderConfig]):
    """Records bus traffic to MCAP files."""

    kind = "recorder"
    Config = RecorderConfig

    def setup(self) -> None:
        self._pending: list[tuple[str, bytes, bytes | None, int]] = []
        self._cond = threading.Condition()
        self.counts: dict[str, int] = defaultdict(int)
        self.gaps: dict[str, GapCounter] = defaultdict(GapCounter)
        self.files: list[str] = []
        self.written = 0
        self.oversize = 0
        self.flushed = 0  # messages whose chunk has been handed to the OS
        self.after_stop = 0  # arrived once the file was complete: counted, not recorded
        self._last_arrival = time.monotonic()
        self._file: McapFile | None = None
        self._file_started = 0.0
        self._index = 0
        self._closing = False
        self._subs = [self.bus.session.declare_subscriber(k, self._on_sample) for k in self.config.keys]
        self._writer_thread = threading.Thread(target=self._write_loop, name="mcap-writer", daemon=True)
        self._writer_thread.start()

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if len(sample.payload) > self.config.max_message_bytes:  # before the copy out of Zenoh's buffer
            self.oversize += 1
            self.bus.ratelog.warning(f"oversize:{sample.key_expr}", "not recorded: a %d-byte message on %s (limit %d)",
                                 len(sample.payload), sample.key_expr, self.config.max_message_bytes)
            return
        self._last_arrival = time.monotonic()
        att = sample.attachment
        item = (str(sample.key_expr), sample.payload.to_bytes(), att.to_bytes() if att is not None else None, time.time_ns())
        with self._cond:
            if self._closing:
                self.after_stop += 1
                return
            while len(self._pending) >= self.config.max_pending and not self._closing:
                self._cond.wait(0.05)  # back-pressure: lossless publishers block
            if self._closing:  # the writer has gone while this one waited
                self.after_stop += 1
                return
            self._pending.append(item)

    def _open_file(self) -> McapFile:
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
        path = Path(self.config.out_dir) / f"{self.config.prefix}_{stamp}_{self._index:03d}.mcap"
        self._index += 1
        self._file_started = time.monotonic()
        self.files.append(str(path))
        self.log.info("recording to %s", path)
        return McapFile(path, self.config.compression, self.config.chunk_kib * 1024)

    def _write_loop(self) -> None:
        last_flush = time.monotonic()
        while True:
            with self._cond:
                if not self._pending and not self._closing:
                    self._cond.wait(min(0.05, self.config.flush_s))
                batch, self._pending = self._pending, []
                self._cond.notify_all()
                closing = self._closing
            if batch:
                self._write_batch(batch)
            now = time.monotonic()
            if self._file is not None and now - last_flush >= self.config.flush_s:
                self._file.flush()
                self.flushed = self.written
                last_flush = now
                self._maybe_rotate(now)
            if closing and not batch:
                return

    def _write_batch(self, batch: list[tuple[str, bytes, bytes | None, int]]) -> None:
        if self._file is None:
            self._file = self._open_file()
        f = self._file
        for key, payload, attachment, recv_ns in batch:
            stamp = parse_stamp(attachment)
            publisher = stamp.publisher_hex if stamp else ""
            seq = stamp.seq if stamp else 0
            if stamp:
                self.gaps[key].observe(stamp)
            cid = f.channel(key, publisher, payload)
            f.write(cid, recv_ns, stamp.stamp_ns if stamp else recv_ns, seq, payload)
            self.counts[key] += 1
        self.written += len(batch)

    def _maybe_rotate(self, now: float) -> None:
        f = self._file
        if f is None:
            return
        too_big = f.size() >= self.config.rotate_mb * 1e6
        too_old = self.config.rotate_s > 0 and now - self._file_started >= self.config.rotate_s
        if too_big or too_old:
            f.close()
            self._file = self._open_file()

    def detail(self) -> dict[str, float]:
        per_key = {f"count/{k}": float(n) for k, n in list(self.counts.items())}
        return {**per_key, "written": float(self.written), "flushed": float(self.flushed), "files": float(len(self.files)),
                "gaps": float(sum(g.gaps for g in self.gaps.values())), "pending": float(len(self._pending)),
                "oversize": float(self.oversize)}

    def report(self) -> dict[str, object]:
        per_key = {k: {"messages": n, "lost": self.gaps[k].gaps if k in self.gaps else 0,
                       "invalid_stamps": self.gaps[k].invalid if k in self.gaps else 0} for k, n in sorted(self.counts.items())}
        return {"files": self.files, "messages": self.written, "lost": sum(v["lost"] for v in per_key.values()),
                "oversize": self.oversize, "after_stop": self.after_stop, "keys": per_key}

    def _linger(self) -> None:
        """Let the messages in flight at the stop request arrive: until the keys pause, at most STOP_LINGER_S."""
        deadline = time.monotonic() + STOP_LINGER_S
        while time.monotonic() < deadline and time.monotonic() - self._last_arrival < STOP_QUIET_S:
            time.sleep(0.01)

    def teardown(self) -> None:
        self._linger()
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        self._writer_thread.join(timeout=60)
        if self._file is not None:
            self._file.close()
        self._write_report()
        for s in self._subs:  # after the file is complete: if Zenoh's teardown hangs, the file is whole
            try:
                s.undeclare()
            except zenoh.ZError:
                pass
        if self.after_stop:
            self.log.warning("%d message(s) arrived after the file was complete: not recorded (after_stop in the report)",
                             self.after_stop)
            self._write_report(quiet=True)

    def _write_report(self, quiet: bool = False) -> None:
        report = self.report()
        if not self.files:
            if quiet:
                return
            self.log.info("stopped: nothing recorded%s", f" ({self.after_stop} after the stop)" if self.after_stop else "")
            return None
        out = Path(self.files[0]).with_suffix(".report.json")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, indent=2))
        if quiet:
            return
        for key, v in report["keys"].items():  # type: ignore[union-attr]
            self.log.info("recorded %s: %d messages, %d lost", key, v["messages"], v["lost"])
        self.log.info("stopped: %d messages in %d file(s), %d lost; report %s", self.written, len(self.files), report["lost"], out)
