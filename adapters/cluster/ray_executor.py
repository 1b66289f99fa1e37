"""Cells on a Ray cluster: Ray decides where each runs and moves its files; Zenoh stays inside the cell.

The driver (``splc compare`` or ``splc pipeline`` with ``--executor ray``) hashes a cell's inputs, puts
each blob the cluster has not seen into Ray's object store once, and submits ``adapters.cluster.node.
run_cell`` with the cell's CPUs (and a GPU when it trains on CUDA), spread over the nodes. The node fetches
the blobs it lacks, runs the cell on a bus of its own and streams back progress, resume points and
finally the outputs, which land in the driver's run directory at the paths a local run writes.

Why the object store and not the project's artifact service over Zenoh: a cell needs no bus traffic
between nodes, and Ray already owns the transfer (node-to-node pulls, spilling, the objects' lifetimes
tied to the driver); the artifact service would need a bus spanning the cluster for nothing else.

Faults: a node lost under a cell (Ray's NodeDiedError, WorkerCrashedError, ...) sends the cell again,
with the resume point it last streamed, to whichever node has room; an error of the cell itself (a bad
config, a failed job) is raised at once as ``CellError`` with the cell's message.
"""
from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from adapters.cluster.blobs import Hasher, directories, link_or_copy, place_file
from adapters.cluster.cell import Cell, CellError
from adapters.cluster.node import Order, Tree, run_cell

LOST = "lost"


def _fmt_eta(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "?"
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} h"
    if seconds >= 60:
        return f"{seconds / 60:.0f} min"
    return f"{seconds:.0f} s"


class RayExecutor:
    """See the module's docstring. ``board`` (optional) shows the cells under way to ``splc status``."""

    fail_fast = True
    workers = 256  # cells handed to Ray at once; Ray queues those the cluster has no room for

    def __init__(self, address: str | None, say: Callable[[str], None] = print, cpus_per_cell: int = 1,
                 attempts: int = 3, progress_every_s: float = 15.0, board: Any = None) -> None:
        try:
            import ray
        except ImportError:
            raise CellError("--executor ray needs Ray: pip install -e '.[cluster]'") from None
        self.ray = ray
        if cpus_per_cell < 1:
            raise CellError(f"cpus per cell: at least 1, got {cpus_per_cell}")
        if attempts < 1:
            raise CellError(f"attempts: at least 1, got {attempts}")
        # address None: join the Ray instance ``ray start`` made on this machine, or start one
        ray.init(address=address or None, log_to_driver=False, configure_logging=False)
        self.say, self.threads, self.cpus, self.attempts = say, cpus_per_cell, cpus_per_cell, attempts
        self.progress_every_s, self.board = progress_every_s, board
        self.hasher = Hasher()
        self._refs: dict[str, Any] = {}  # sha256 -> object-store reference, put once per run
        self._where: dict[str, Path] = {}  # sha256 -> a driver file with that content (to link outputs to)
        self._lock = threading.Lock()
        self._running: dict[str, Any] = {}
        self._cancelled = threading.Event()
        self._nodes: dict[str, str] = {}
        self._task = ray.remote(run_cell)

    # -- the executor port ----------------------------------------------------------------
    def instance(self, index: int) -> str:
        return ""  # each cell has a bus of its own

    def describe(self) -> dict[str, Any]:
        nodes = [n for n in self.ray.nodes() if n.get("Alive")]
        return {"executor": "ray", "cpus_per_cell": self.cpus, "nodes": len(nodes),
                "cluster_cpus": sum(n.get("Resources", {}).get("CPU", 0.0) for n in nodes)}

    def execute(self, cell: Cell) -> dict[str, Any]:
        record: dict[str, Any] = {"attempts": []}
        for attempt in range(1, self.attempts + 1):
            if self._cancelled.is_set():
                raise CellError(f"{cell.name}: cancelled")
            outcome = self._attempt(cell, attempt, record)
            if outcome is not LOST:
                self._log(cell, record)
                return outcome
        self._log(cell, record)
        raise CellError(f"{cell.name}: lost its node {self.attempts} times; giving up")

    def cancel(self) -> None:
        self._cancelled.set()
        with self._lock:
            running = list(self._running.values())
        for gen in running:
            try:
                self.ray.cancel(gen, force=True)
            except Exception:  # already finished
                pass

    def close(self) -> None:
        self.cancel()
        if self.board is not None:
            self.board.close()
        self.ray.shutdown()

    # -- one attempt ----------------------------------------------------------------------
    def _attempt(self, cell: Cell, attempt: int, record: dict[str, Any]) -> Any:
        ray = self.ray
        order, sent_bytes = self._order(cell)
        gen = self._task.options(num_cpus=self.cpus, num_gpus=cell.gpus, max_retries=0, name=cell.name,
                                 scheduling_strategy="SPREAD").remote(order)
        with self._lock:
            self._running[cell.name] = gen
        info: dict[str, Any] = {"attempt": attempt, "put_bytes": sent_bytes, "started": time.time()}
        record["attempts"].append(info)
        state = _Landing(cell)
        try:
            for ref in gen:
                event = ray.get(ref)
                result = self._on_event(cell, event, info, state)
                if result is not None:
                    return result
            raise CellError(f"{cell.name}: the node ended the cell without a result")
        except ray.exceptions.RayTaskError as exc:  # the cell's own error
            cause = exc.cause if getattr(exc, "cause", None) is not None else exc
            info["error"] = str(cause)
            raise CellError(str(cause)) from None
        except ray.exceptions.TaskCancelledError:
            raise CellError(f"{cell.name}: cancelled") from None
        except ray.exceptions.RayError as exc:  # the node or the worker is gone: try again elsewhere
            info["lost"] = f"{type(exc).__name__}"
            step = state.last_step
            again = (f"again from its resume point (near step {step:.0f})" if state.resume_points else "again from the start")
            self.say(f"{cell.name}: lost node {info.get('node_name', '?')} ({type(exc).__name__})"
                     + (f"; {again}, attempt {attempt + 1} of {self.attempts}" if attempt < self.attempts else ""))
            return LOST
        finally:
            with self._lock:
                self._running.pop(cell.name, None)
            if self.board is not None:
                self.board.remove(cell.name)

    def _order(self, cell: Cell) -> tuple[Order, int]:
        """The cell's trees (inputs, and what its outputs hold already) with a reference per blob."""
        ray = self.ray
        trees: list[Tree] = []
        outputs = tuple(str(p) for p in cell.outputs)
        for p in cell.inputs:
            if not p.exists():
                raise CellError(f"{cell.name}: input {p} does not exist")
            trees.append(Tree(str(p), tuple(self.hasher.tree(p)), tuple(directories(p)),
                              writable=any(_under(str(p), o) for o in outputs)))
        for o in cell.outputs:
            if o.is_dir() and not any(t.path == str(o) for t in trees):
                trees.append(Tree(str(o), tuple(self.hasher.tree(o)), tuple(directories(o)), writable=True))
        sent = 0
        blobs: dict[str, Any] = {}
        for t in trees:
            base = Path(t.path)
            for e in t.entries:
                path = base / e.path if e.path else base
                with self._lock:
                    self._where.setdefault(e.sha256, path)
                    ref = self._refs.get(e.sha256)
                if ref is None:
                    ref = ray.put(path.read_bytes())
                    sent += e.size
                    with self._lock:
                        self._refs[e.sha256] = ref
                blobs[e.sha256] = ref
        return Order(cell.name, cell.fn, dict(cell.kwargs), tuple(trees), outputs, blobs), sent

    def _on_event(self, cell: Cell, ev: dict[str, Any], info: dict[str, Any], state: "_Landing") -> dict[str, Any] | None:
        kind = ev["kind"]
        if kind == "started":
            info["node"] = ev["node"]
            info["node_name"] = self._node_name(ev["node"])
            self.say(f"{cell.name}: on node {info['node_name']} (attempt {info['attempt']})")
            self._show(cell, info, {})
        elif kind == "placed":
            info["fetched_bytes"] = ev["fetched_bytes"]
        elif kind == "progress":
            state.last_step = ev["step"]
            self._show(cell, info, ev)
            now = time.monotonic()
            if now - state.last_said >= self.progress_every_s:
                state.last_said = now
                rate = ev.get("steps_per_s", float("nan"))
                eta = (ev["steps"] - ev["step"]) / rate if rate and rate == rate else float("nan")
                self.say(f"{cell.name} | node {info['node_name']}: step {ev['step']:.0f}/{ev['steps']:.0f}, "
                         f"{rate:.0f} steps/s, ETA {_fmt_eta(eta)}")
        elif kind == "resume":
            place_file(ev["data"], Path(ev["path"]))
            state.resume_points += 1
            if ev.get("step") == ev.get("step"):
                state.last_step = ev["step"]
            self.say(f"{cell.name}: resume point from node {info['node_name']} kept on the driver "
                     f"({len(ev['data']) / 1e6:.1f} MB, near step {state.last_step:.0f})")
        elif kind == "listing":
            state.listing = ev["outputs"]
        elif kind == "blob":
            state.land_blob(ev["sha256"], ev["data"], self)
        elif kind == "done":
            state.finish(self)
            info.update(returned_bytes=ev["returned_bytes"], wall_s=time.time() - info["started"])
            return ev["record"]
        return None

    def _node_name(self, node_id: str) -> str:
        if node_id not in self._nodes:
            for n in self.ray.nodes():
                self._nodes[n["NodeID"]] = f"{n.get('NodeName', '?')}/{n['NodeID'][:8]}"
        return self._nodes.get(node_id, node_id[:8])

    def _show(self, cell: Cell, info: dict[str, Any], progress: dict[str, Any]) -> None:
        if self.board is not None:
            self.board.update(cell.name, node=info.get("node_name", ""), attempt=info["attempt"], **{
                k: v for k, v in progress.items() if k in ("step", "steps", "steps_per_s")})

    def _log(self, cell: Cell, record: dict[str, Any]) -> None:
        """``cluster.json`` beside the cells' outputs: where each cell ran, how often, and the bytes moved."""
        if not cell.outputs:
            return
        root = _common_root([Path(o) for o in cell.outputs])
        with self._lock:
            path = _run_root(root) / "cluster.json"
            old = json.loads(path.read_text()) if path.exists() else {}
            old[cell.name] = record
            place_file(json.dumps(old, indent=2, default=str).encode(), path)


class _Landing:
    """A cell's outputs arriving on the driver: the listing first, then the blobs it lacked."""

    def __init__(self, cell: Cell) -> None:
        self.cell = cell
        self.listing: dict[str, dict[str, Any]] = {}
        self.last_step = float("nan")
        self.last_said = 0.0
        self.resume_points = 0
        self.landed: set[str] = set()

    def _destinations(self, sha: str) -> list[Path]:
        out = []
        for root, tree in self.listing.items():
            for e in tree["entries"]:
                if e.sha256 == sha:
                    out.append(Path(root) / e.path if e.path else Path(root))
        return out

    def land_blob(self, sha: str, data: bytes, ex: RayExecutor) -> None:
        from adapters.cluster.blobs import sha256_bytes

        if sha256_bytes(data) != sha:
            raise CellError(f"{self.cell.name}: an output arrived damaged (sha256 mismatch)")
        first: Path | None = None
        for dest in self._destinations(sha):
            if first is None:
                place_file(data, dest)
                first = dest
            else:
                link_or_copy(first, dest)
        if first is not None:
            with ex._lock:
                ex._where[sha] = first
        self.landed.add(sha)

    def finish(self, ex: RayExecutor) -> None:
        """Outputs the driver had already (a dataset's arrays in its relabelled copy), and files the cell removed."""
        for root, tree in self.listing.items():
            base = Path(root)
            for d in tree["dirs"]:
                (base / d).mkdir(parents=True, exist_ok=True)
            base.mkdir(parents=True, exist_ok=True)
            keep = set()
            for e in tree["entries"]:
                dest = base / e.path if e.path else base
                keep.add(dest)
                if e.sha256 in self.landed:
                    continue
                if dest.is_file() and ex.hasher.file(dest) == e.sha256:
                    continue
                with ex._lock:
                    src = ex._where.get(e.sha256)
                if src is None or not src.is_file() or ex.hasher.file(src) != e.sha256:
                    raise CellError(f"{self.cell.name}: output {dest} was not sent and the driver has no copy")
                link_or_copy(src, dest)
            if base.is_dir():  # a file the cell removed (its resume point, once the model was written)
                for p in [q for q in base.rglob("*") if q.is_file()]:
                    if p not in keep:
                        p.unlink()


def _under(path: str, root: str) -> bool:
    return path == root or path.startswith(root.rstrip("/") + "/")


def _common_root(paths: list[Path]) -> Path:
    import os

    return Path(os.path.commonpath([str(p) for p in paths]))


def _run_root(path: Path) -> Path:
    """The run directory above a cell's output (the one holding ``steps.json``), else the output's parent."""
    for p in (path, *path.parents):
        if (p / "steps.json").exists() or (p / "run.json").exists():
            return p
    return path.parent
