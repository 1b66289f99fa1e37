"""``splc collect`` end to end: simulator, behaviour policy and recorder as processes."""
from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from adapters.dataset_store import load
from splc_domain.crowd import get_profile
from tests.conftest import REPO

pytestmark = pytest.mark.e2e


def splc(*args: str, cwd: Path) -> str:
    out = subprocess.run([sys.executable, "-m", "services.cli.main", *args], capture_output=True, text=True, cwd=cwd,
                         timeout=600, env={**__import__("os").environ, "PYTHONPATH": str(REPO)})
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout


def digest(dataset: Path) -> str:
    arrays = load(dataset).arrays
    h = hashlib.sha256()
    for name in sorted(arrays):
        h.update(name.encode())
        h.update(np.ascontiguousarray(arrays[name]).tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def two_collections(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, object]]:
    tmp = tmp_path_factory.mktemp("collect")
    a, b = tmp / "a", tmp / "b"
    stats = json.loads(splc("collect", "--transitions", "3000", "--worlds", "8", "--out", str(a), "--json", "--no-progress", cwd=tmp).strip().splitlines()[-1])
    splc("collect", "--transitions", "3000", "--worlds", "32", "--out", str(b), "--json", "--no-progress", cwd=tmp)
    return a, b, stats


def test_collection_is_complete_and_lossless(two_collections: tuple[Path, Path, dict[str, object]]) -> None:
    a, _b, stats = two_collections
    assert stats["transitions"] == 3000 and stats["collect_lost"] == 0
    for key in ("episodes", "success", "collision", "timeout", "nav_time_s"):
        assert key in stats
    assert 0.4 < float(stats["success"]) < 1.0  # type: ignore[arg-type]
    assert list((a / "recordings").glob("*.mcap"))


def test_dataset_does_not_depend_on_how_many_worlds_ran(two_collections: tuple[Path, Path, dict[str, object]]) -> None:
    a, b, _ = two_collections
    assert digest(a / "dataset") == digest(b / "dataset")


def test_dataset_build_and_stats_commands(two_collections: tuple[Path, Path, dict[str, object]], tmp_path: Path) -> None:
    a, _b, stats = two_collections
    splc("dataset", "build", str(a / "recordings"), "-o", str(tmp_path / "d"), "--transitions", "3000", cwd=tmp_path)
    assert digest(tmp_path / "d") == digest(a / "dataset")
    again = json.loads(splc("dataset", "stats", str(tmp_path / "d"), "--json", cwd=tmp_path))
    assert again["success"] == stats["success"] and again["transitions"] == 3000
    built = load(tmp_path / "d")
    arrays = built.arrays
    assert arrays["observations"].shape == (3000, 78) and arrays["observations"].dtype == np.float32
    assert built.meta["fields"]["actions"]["shape"] == [3000, 2]
    # the time step comes from the world the recordings were made in, in both the collected and the built meta
    assert built.meta["dt"] == load(a / "dataset").meta["dt"] == get_profile("reference").dt
    # terminals mark every episode end, timeouts only the time limit (the reference's convention)
    assert np.array_equal(arrays["terminals"], arrays["outcome"] != 0)
    assert np.array_equal(arrays["timeouts"], arrays["outcome"] == 3)


def test_a_dataset_builds_from_a_recording_its_recorder_never_closed(two_collections: tuple[Path, Path, dict[str, object]],
                                                                      tmp_path: Path) -> None:
    """Issue 15, point 6: ``splc dataset build`` reads a killed recorder's file up to its torn tail (it used to
    fail, and the file opened only through ``splc recover``), and says so in one line."""
    a, _b, _stats = two_collections
    (full,) = sorted((a / "recordings").glob("*.mcap"))
    data = full.read_bytes()
    cut = tmp_path / "killed.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])  # what a kill -9 leaves: complete chunks, a torn one, no summary
    res = subprocess.run([sys.executable, "-m", "services.cli.main", "dataset", "build", str(cut), "-o", str(tmp_path / "d"),
                          "--json"], capture_output=True, text=True, cwd=tmp_path, timeout=300,
                         env={**__import__("os").environ, "PYTHONPATH": str(REPO)})
    assert res.returncode == 0, res.stderr
    (warning,) = res.stderr.strip().splitlines()
    assert "killed.mcap: not closed" in warning
    built = load(tmp_path / "d")
    n = built.arrays["observations"].shape[0]
    print(f"{n} of 3000 transitions from the first 60% of the file; {warning}")
    assert 0 < n < 3000 and built.meta["recorded_transitions"] == n
