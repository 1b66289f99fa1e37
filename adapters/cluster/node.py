"""What runs on a Ray node for one cell: place its inputs, run it on the node's own bus, send back what it made.

``run_cell`` is a generator task. It yields, in order: ``started`` (the node), ``progress`` (the cell's
step, total and rate, read from its services' status replies on the node's bus), ``resume`` (each new
resume point, so that a retry on another node continues from it), ``listing`` (every output file by
sha256), one ``blob`` per output the driver does not have yet, and ``done`` (the cell's record, its
paths the driver's). An exception in the cell ends the generator with that exception: the driver
tells it from a lost node by Ray's error type.

The cell's files sit under a fresh working directory that mirrors the driver's absolute paths
(``<work>/var/tmp/run/...``), so every path in its record maps back by dropping one prefix.
"""
from __future__ import annotations

import dataclasses
import os
import queue
import re
import shutil
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from adapters.bus import Bus, BusConfig, free_hub_port
from adapters.cluster.blobs import Entry, Hasher, NodeCache, directories
from adapters.cluster.rebase import rebase
from adapters.learning.resume_file import RESUME_FILE
from contracts import ContractError, ServiceStatus, keys

POLL_S = 0.5
STATUS_EVERY_S = 2.0

_STEP = re.compile(r"step (\d+)/(\d+)")
_RATE = re.compile(r"([\d.]+) steps/s")


@dataclasses.dataclass(frozen=True)
class Tree:
    """One input or output of a cell as the driver has it: a file (one entry ``""``) or a directory."""

    path: str
    entries: tuple[Entry, ...]
    dirs: tuple[str, ...] = ()
    writable: bool = False
    """The cell writes here (an output directory): its files are copies, not links to the node's cache."""


@dataclasses.dataclass(frozen=True)
class Order:
    """A cell as it travels: the function by name, its arguments with the driver's paths, its trees, and a
    handle per blob (``blobs``: sha256 -> an object-store reference; fetched only when the node lacks it)."""

    name: str
    fn: Callable[..., dict[str, Any]]
    kwargs: Mapping[str, Any]
    trees: tuple[Tree, ...]
    outputs: tuple[str, ...]
    blobs: Mapping[str, Any]


def loopback_bus() -> BusConfig:
    """A bus of the cell's own: the embedded loopback mesh on a free hub port, so cells on one node never meet."""
    return BusConfig(hub=f"tcp/127.0.0.1:{free_hub_port()}")


def parse_progress(message: str) -> dict[str, float] | None:
    """``step 300/1000 (25 steps/s)`` (a trainer's, a reward learner's status message) as numbers."""
    m = _STEP.search(message)
    if not m:
        return None
    out = {"step": float(m.group(1)), "steps": float(m.group(2))}
    r = _RATE.search(message)
    if r:
        out["steps_per_s"] = float(r.group(1))
    return out


def _fetch(order: Order, cache: NodeCache, get: Callable[[Any], bytes]) -> int:
    """Blobs the node lacks, from the object store; returns the bytes that crossed."""
    names = {e.sha256: f"{t.path}/{e.path}".rstrip("/") for t in order.trees for e in t.entries}
    moved = 0
    for sha, ref in order.blobs.items():
        if not cache.has(sha):
            data = get(ref)
            cache.put(sha, data, names.get(sha, ""))
            moved += len(data)
    return moved


def _place(order: Order, cache: NodeCache, work: Path) -> None:
    for tree in order.trees:
        base = Path(str(work) + tree.path)
        for d in tree.dirs:
            (base / d).mkdir(parents=True, exist_ok=True)
        for e in tree.entries:
            cache.place(e.sha256, base / e.path if e.path else base, link=not tree.writable)
    for out in order.outputs:
        Path(str(work) + out).mkdir(parents=True, exist_ok=True)


def _progress(bus: Bus) -> dict[str, Any] | None:
    for _key, payload in bus.query(keys.SERVICE_STATUS_ALL, timeout_s=1.0, max_bytes=ServiceStatus.MAX_BYTES):
        try:
            st = ServiceStatus.decode(payload)
        except ContractError:
            continue
        p = parse_progress(st.message)
        if p is not None:
            return {**p, "service": st.service, "message": st.message}
    return None


def run_cell(order: Order) -> Iterator[dict[str, Any]]:
    """The generator task (see the module's docstring)."""
    import ray

    ctx = ray.get_runtime_context()
    yield {"kind": "started", "node": ctx.get_node_id(), "pid": os.getpid()}
    cache = NodeCache()
    work = cache.workdir()
    forward = {t.path: str(work) + t.path for t in order.trees} | {o: str(work) + o for o in order.outputs}
    try:
        t0 = time.perf_counter()
        fetched = _fetch(order, cache, ray.get)
        _place(order, cache, work)
        yield {"kind": "placed", "fetched_bytes": fetched, "place_s": time.perf_counter() - t0}
        yield from _run(order, rebase(dict(order.kwargs), forward), work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _run(order: Order, kwargs: dict[str, Any], work: Path) -> Iterator[dict[str, Any]]:
    bus_config = loopback_bus()
    outcome: queue.SimpleQueue[tuple[bool, Any]] = queue.SimpleQueue()

    def target() -> None:
        try:
            outcome.put((True, order.fn(bus_config=bus_config, **kwargs)))
        except BaseException as exc:  # noqa: BLE001 - re-raised in the generator, where Ray reports it
            outcome.put((False, exc))

    node_outputs = [Path(str(work) + o) for o in order.outputs]
    sent = _resume_stamps(node_outputs)  # a resume point the cell came with is the driver's already
    with Bus.open(bus_config) as bus:  # first on the port: the cell's services join this node-local hub
        thread = threading.Thread(target=target, name=f"cell-{order.name}", daemon=True)
        thread.start()
        last_status = 0.0
        while True:
            try:
                ok, value = outcome.get(timeout=POLL_S)
                break
            except queue.Empty:
                pass
            fresh = list(_new_resume_points(node_outputs, sent, work))
            if fresh:
                p = _progress(bus)  # the step the point was written at, near enough: the job's last status
                for event in fresh:
                    yield {**event, "step": p["step"] if p else float("nan")}
            if time.monotonic() - last_status > STATUS_EVERY_S:
                last_status = time.monotonic()
                p = _progress(bus)
                if p is not None:
                    yield {"kind": "progress", **p}
        thread.join()
    if not ok:
        raise value
    yield from _results(order, value, node_outputs, work)


def _resume_stamps(outputs: list[Path]) -> dict[Path, tuple[int, int]]:
    out = {}
    for o in outputs:
        for p in o.rglob(RESUME_FILE):
            st = p.stat()
            out[p] = (st.st_size, st.st_mtime_ns)
    return out


def _new_resume_points(outputs: list[Path], sent: dict[Path, tuple[int, int]], work: Path) -> Iterator[dict[str, Any]]:
    for out in outputs:
        for p in out.rglob(RESUME_FILE):
            try:
                st = p.stat()
                stamp = (st.st_size, st.st_mtime_ns)
                if sent.get(p) == stamp:
                    continue
                data = p.read_bytes()  # written by rename, so whole
            except FileNotFoundError:  # removed as training ended
                continue
            sent[p] = stamp
            yield {"kind": "resume", "path": str(p)[len(str(work)):], "data": data}


def _results(order: Order, record: dict[str, Any], outputs: list[Path], work: Path) -> Iterator[dict[str, Any]]:
    hasher = Hasher()
    known = {e.sha256 for t in order.trees for e in t.entries}
    listing: dict[str, dict[str, Any]] = {}
    files: dict[str, Path] = {}
    for out, driver_path in zip(outputs, order.outputs):
        entries = hasher.tree(out)
        listing[driver_path] = {"entries": entries, "dirs": directories(out)}
        for e in entries:
            files.setdefault(e.sha256, out / e.path)
    yield {"kind": "listing", "outputs": listing}
    sent = 0
    for sha, path in files.items():
        if sha not in known:
            data = path.read_bytes()
            sent += len(data)
            yield {"kind": "blob", "sha256": sha, "data": data}
    yield {"kind": "done", "record": rebase(record, {str(work): ""}), "returned_bytes": sent}
