"""Files that travel between the driver and the nodes by content: sha256 names, a per-node cache.

A cell's inputs and outputs are trees of files. Each file travels once per node as a blob named by
its sha256 (checked on arrival), so a dataset that five cells read crosses the network to a node once,
and a relabelled copy of a dataset (hard links to the same arrays plus one new column) sends only its
new column back.

Nothing here knows Ray: the executor moves the blobs, this module names, checks, caches and places them.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import threading
import uuid
from collections.abc import Iterator
from pathlib import Path

from adapters.artifacts import ArtifactError, sha256_file

CACHE_ENV = "SPLC_CELL_CACHE"
"""Where a node keeps its blobs and the cells' working directories (default ``~/.cache/splc/cells``)."""


@dataclasses.dataclass(frozen=True)
class Entry:
    """One file of a tree, by its path relative to the tree's root (``/``-separated)."""

    path: str
    sha256: str
    size: int


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class Hasher:
    """sha256 of files, remembered by (size, mtime): the driver hashes a 300 MB dataset once per run, not per cell."""

    def __init__(self) -> None:
        self._known: dict[str, tuple[int, int, str]] = {}
        self._lock = threading.Lock()

    def file(self, path: Path) -> str:
        st = path.stat()
        key = str(path)
        with self._lock:
            hit = self._known.get(key)
        if hit is not None and hit[:2] == (st.st_size, st.st_mtime_ns):
            return hit[2]
        digest = sha256_file(path)
        with self._lock:
            self._known[key] = (st.st_size, st.st_mtime_ns, digest)
        return digest

    def tree(self, root: Path) -> list[Entry]:
        """Every file under ``root`` (or ``root`` itself when it is a file, as the entry ``""``)."""
        if root.is_file():
            return [Entry("", self.file(root), root.stat().st_size)]
        return [Entry(str(p.relative_to(root)), self.file(p), p.stat().st_size) for p in _files(root)]


def _files(root: Path) -> Iterator[Path]:
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for name in sorted(filenames):
            yield Path(dirpath) / name


def directories(root: Path) -> list[str]:
    """The directories under ``root`` (relative), so that empty ones (a service's log folder) travel too."""
    if not root.is_dir():
        return []
    return sorted(str(Path(d).relative_to(root)) for d, _, _ in os.walk(root) if Path(d) != root)


def cache_root() -> Path:
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "splc" / "cells")


class NodeCache:
    """A node's blobs by sha256 and the working directories of the cells it runs.

    Blobs are written once (to a temporary name, checked, then renamed), so two cells of one node that
    fetch the same blob at once both end with one good copy."""

    def __init__(self, root: Path | None = None) -> None:
        self.root = root or cache_root()
        (self.root / "blobs").mkdir(parents=True, exist_ok=True)

    def blob(self, sha: str) -> Path:
        return self.root / "blobs" / sha[:2] / sha

    def has(self, sha: str) -> bool:
        return self.blob(sha).is_file()

    def put(self, sha: str, data: bytes, name: str = "") -> Path:
        """Keep ``data`` as blob ``sha`` after checking it; ``name`` (the file it stands for) goes in the error."""
        got = sha256_bytes(data)
        if got != sha:
            raise ArtifactError(f"{name or sha}: arrived with sha256 {got[:12]}..., expected {sha[:12]}...")
        target = self.blob(sha)
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f".{sha}.{uuid.uuid4().hex}")
        tmp.write_bytes(data)
        tmp.replace(target)
        return target

    def place(self, sha: str, dest: Path, link: bool) -> None:
        """Blob ``sha`` at ``dest``: hard-linked when the cell only reads it, copied when the cell may write it
        (a linked file written in place would change the cached blob)."""
        dest.parent.mkdir(parents=True, exist_ok=True)
        if dest.exists():
            dest.unlink()
        if link:
            try:
                os.link(self.blob(sha), dest)
                return
            except OSError:  # another filesystem: a copy does
                pass
        shutil.copyfile(self.blob(sha), dest)

    def workdir(self) -> Path:
        d = self.root / "work" / uuid.uuid4().hex[:12]
        d.mkdir(parents=True)
        return d


def place_file(data: bytes, dest: Path) -> None:
    """Write ``dest`` so that a reader never sees half of it (temporary name, then rename)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.{uuid.uuid4().hex[:8]}.part")
    tmp.write_bytes(data)
    tmp.replace(dest)


def link_or_copy(src: Path, dest: Path) -> None:
    """``dest`` with ``src``'s content, sharing its bytes where the filesystem allows (as a local relabelling does)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.{uuid.uuid4().hex[:8]}.part")
    try:
        os.link(src, tmp)
    except OSError:
        shutil.copyfile(src, tmp)
    tmp.replace(dest)
