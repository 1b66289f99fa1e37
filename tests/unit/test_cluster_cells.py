"""Cells and the files they move (issue 16), without a cluster: paths rebased, blobs checked and cached, and a
cell's outputs landing in the driver's run directory exactly as the node left them."""
from __future__ import annotations

import dataclasses
import hashlib
import threading
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from adapters.artifacts import ArtifactError
from adapters.bus import BusConfig
from adapters.cluster import Cell, LocalExecutor
from adapters.cluster.blobs import Entry, Hasher, NodeCache
from adapters.cluster.node import Order, Tree, _fetch, _place, _results, parse_progress
from adapters.cluster.ray_executor import _Landing
from adapters.cluster.rebase import rebase

pytestmark = pytest.mark.unit


@dataclasses.dataclass(frozen=True)
class Job:
    dataset: str
    out: Path
    steps: int = 3


def test_rebase_moves_paths_under_a_prefix_and_nothing_else() -> None:
    mapping = {"/runs/a": "/node/w/runs/a", "/runs/a/data": "/elsewhere/data"}
    value = {"out": "/runs/a/policy/p.pt", "twin": "/runs/ab/x", "same": "/runs/a", "n": 3,
             "paths": [Path("/runs/a/eval"), ("/runs/a/data/meta.json", "hr")], "job": Job("/runs/a/collect", Path("/tmp/x"))}
    moved = rebase(value, mapping)
    assert moved["out"] == "/node/w/runs/a/policy/p.pt" and moved["same"] == "/node/w/runs/a"
    assert moved["twin"] == "/runs/ab/x" and moved["n"] == 3  # not on a path boundary; not a path
    assert moved["paths"] == [Path("/node/w/runs/a/eval"), ("/elsewhere/data/meta.json", "hr")]  # the longest prefix wins
    assert moved["job"] == Job("/node/w/runs/a/collect", Path("/tmp/x"))
    assert rebase(moved, {"/node/w": ""})["out"] == "/runs/a/policy/p.pt"  # and back, by dropping the prefix


def test_a_blob_that_does_not_match_its_hash_is_refused_naming_the_file(tmp_path: Path) -> None:
    cache = NodeCache(tmp_path / "cache")
    good = hashlib.sha256(b"abc").hexdigest()
    with pytest.raises(ArtifactError, match="data/meta.json: arrived with sha256"):
        cache.put(good, b"abd", "data/meta.json")
    assert not cache.has(good)
    cache.put(good, b"abc")
    assert cache.has(good) and cache.blob(good).read_bytes() == b"abc"


def test_a_written_input_is_a_copy_and_a_read_one_a_link(tmp_path: Path) -> None:
    cache = NodeCache(tmp_path / "cache")
    sha = hashlib.sha256(b"arrays").hexdigest()
    cache.put(sha, b"arrays")
    cache.place(sha, tmp_path / "read" / "x.npy", link=True)
    cache.place(sha, tmp_path / "written" / "meta.json", link=False)
    assert (tmp_path / "read" / "x.npy").stat().st_ino == cache.blob(sha).stat().st_ino
    (tmp_path / "written" / "meta.json").write_bytes(b"changed in place")
    assert cache.blob(sha).read_bytes() == b"arrays"


def test_the_hasher_sees_a_changed_file(tmp_path: Path) -> None:
    f = tmp_path / "f"
    f.write_bytes(b"one")
    h = Hasher()
    first = h.file(f)
    f.write_bytes(b"two!")
    assert h.file(f) != first == hashlib.sha256(b"one").hexdigest()
    assert [e.path for e in h.tree(tmp_path)] == ["f"] and h.tree(f) == [Entry("", h.file(f), 4)]


def test_progress_is_read_from_the_trainers_and_the_reward_learners_messages() -> None:
    assert parse_progress("step 300/1000 (25 steps/s)") == {"step": 300.0, "steps": 1000.0, "steps_per_s": 25.0}
    assert parse_progress("step 40/300: loss 0.6931 acc 0.500 (1.1 steps/s)") == {"step": 40.0, "steps": 300.0, "steps_per_s": 1.1}
    assert parse_progress("run 3: 12 episodes") is None


def test_the_local_executor_calls_the_cell_on_its_bus() -> None:
    seen: dict[str, Any] = {}

    def step(x: int, *, bus_config: BusConfig) -> dict[str, Any]:
        seen.update(x=x, bus=bus_config)
        return {"x": x}

    bus = BusConfig(hub="tcp/127.0.0.1:7998")
    ex = LocalExecutor(bus, workers=2)
    assert ex.execute(Cell("s", step, {"x": 4})) == {"x": 4} and seen == {"x": 4, "bus": bus}
    assert (ex.instance(3), ex.threads, LocalExecutor(bus).instance(3), LocalExecutor(bus).threads) == ("c3", 1, "", 0)
    with pytest.raises(ValueError, match="not an absolute path"):
        Cell("s", step, {}, inputs=(Path("relative"),))


def _relabel(data: str, dataset: str) -> dict[str, Any]:
    """A relabelling, as the node runs it: links the dataset's arrays, adds a column, rewrites meta.json."""
    d, src = Path(data), Path(dataset)
    d.mkdir(parents=True, exist_ok=True)
    target = d / "obs.npy"
    if target.exists():
        target.unlink()
    target.hardlink_to(src / "obs.npy")
    (d / "reward_splc.npy").write_bytes(b"column")
    (d / "meta.json").write_text('{"columns": ["hr", "splc"]}')
    (d / "resume.pt").unlink()  # finished: nothing left to resume
    return {"out": str(d), "metrics": {"n": 1.0}}


def test_a_cells_outputs_land_on_the_driver_as_the_node_left_them(tmp_path: Path) -> None:
    """What the driver had (the dataset, the column before) travels by hash; only the new column comes back;
    the driver's copy shares the dataset's bytes; a file the cell removed is removed."""
    run = tmp_path / "driver" / "run"
    (run / "collect" / "dataset").mkdir(parents=True)
    (run / "collect" / "dataset" / "obs.npy").write_bytes(b"observations")
    (run / "data").mkdir()
    (run / "data" / "obs.npy").hardlink_to(run / "collect" / "dataset" / "obs.npy")
    (run / "data" / "meta.json").write_text('{"columns": ["hr"]}')
    (run / "data" / "resume.pt").write_bytes(b"a resume point")
    hasher = Hasher()
    trees = (Tree(str(run / "collect" / "dataset"), tuple(hasher.tree(run / "collect" / "dataset"))),
             Tree(str(run / "data"), tuple(hasher.tree(run / "data")), writable=True))
    store = {e.sha256: (Path(t.path) / e.path).read_bytes() for t in trees for e in t.entries}
    order = Order("relabel-splc", _relabel, {"data": str(run / "data"), "dataset": str(run / "collect" / "dataset")},
                  trees, (str(run / "data"),), {sha: sha for sha in store})

    cache, work = NodeCache(tmp_path / "node"), tmp_path / "node" / "work" / "w1"
    assert _fetch(order, cache, store.__getitem__) == sum(len(b) for b in store.values())
    assert _fetch(order, cache, lambda ref: pytest.fail("fetched twice")) == 0  # cached on the node
    _place(order, cache, work)
    kwargs = rebase(dict(order.kwargs), {t.path: str(work) + t.path for t in trees})
    record = _relabel(**kwargs)
    events = list(_results(order, record, [Path(str(work) + o) for o in order.outputs], work))
    kinds = [e["kind"] for e in events]
    assert kinds == ["listing", "blob", "blob", "done"]  # the new column and meta.json; not the linked arrays
    assert events[-1]["record"] == {"out": str(run / "data"), "metrics": {"n": 1.0}}

    driver = SimpleNamespace(hasher=hasher, _lock=threading.Lock(),
                             _where={e.sha256: Path(t.path) / e.path for t in trees for e in t.entries})
    landing = _Landing(Cell("relabel-splc", _relabel, {}))
    landing.listing = events[0]["outputs"]
    for e in events[1:-1]:
        landing.land_blob(e["sha256"], e["data"], driver)  # type: ignore[arg-type]
    landing.finish(driver)  # type: ignore[arg-type]
    assert sorted(p.name for p in (run / "data").iterdir()) == ["meta.json", "obs.npy", "reward_splc.npy"]
    assert (run / "data" / "meta.json").read_text() == '{"columns": ["hr", "splc"]}'
    assert (run / "data" / "obs.npy").stat().st_ino == (run / "collect" / "dataset" / "obs.npy").stat().st_ino
    with pytest.raises(Exception, match="damaged"):
        landing.land_blob(events[1]["sha256"], b"not it", driver)  # type: ignore[arg-type]
