"""Bad files and flags on the command line (issue 15, point 10): one line, exit code 2, nothing overwritten.

Every case was a traceback (or worse: a silent success, an overwritten file) in an adversarial test of
the command line; each is kept here as it was found.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from adapters import dataset_store
from tests.conftest import REPO, free_port

pytestmark = pytest.mark.reliability


def splc(*args: str, cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "services.cli.main", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=120, env={**os.environ, "PYTHONPATH": str(REPO), **(env or {})})


def one_line_exit_2(res: subprocess.CompletedProcess[str]) -> str:
    lines = (res.stdout + res.stderr).strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, (res.returncode, res.stdout, res.stderr)
    return lines[0]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A complete recording (one made by the project's recorder writer), and broken ones made from it."""
    from adapters.recording import McapFile
    from contracts import Odometry

    tmp = tmp_path_factory.mktemp("badfiles")
    good = tmp / "good.mcap"
    mcap = McapFile(good, chunk_size=4096)
    for i in range(2000):
        payload = Odometry(stamp_ns=i, frame_id="odom", x=float(i), y=0.0, yaw=0.0, vx=0.0, vy=0.0, wz=0.0).encode()
        mcap.write(mcap.channel("splc/sim0/odom", "test", payload), i, i, i, payload)
    mcap.close()
    data = good.read_bytes()
    (tmp / "cut.mcap").write_bytes(data[: len(data) // 2])  # as a killed recorder leaves it: complete chunks, a torn one
    (tmp / "short.mcap").write_bytes(data[:300])  # killed before its first chunk was complete
    (tmp / "empty.mcap").write_bytes(b"")
    (tmp / "random.mcap").write_bytes(np.random.default_rng(0).bytes(5000))
    (tmp / "precious.txt").write_text("keep me")
    return {p.stem: p for p in tmp.iterdir()}


@pytest.mark.parametrize("name", ["missing", "empty", "random", "short"])
def test_dataset_build_and_replay_refuse_a_bad_recording(files: dict[str, Path], name: str, tmp_path: Path) -> None:
    path = files.get(name, tmp_path / "missing.mcap")
    line = one_line_exit_2(splc("dataset", "build", str(path), "-o", str(tmp_path / "ds"), cwd=tmp_path))
    assert str(path.name) in line and not (tmp_path / "ds").exists()
    hub = {"SPLC_HUB": f"tcp/127.0.0.1:{free_port()}"}
    assert str(path.name) in one_line_exit_2(splc("replay", str(path), "--speed", "0", cwd=tmp_path, env=hub))


def test_a_cut_recording_is_read_up_to_its_torn_tail(files: dict[str, Path], tmp_path: Path) -> None:
    """Issue 15, point 6: a file its recorder never closed is read by a scan of its complete chunks, and named
    in one warning line (it used to open only through splc recover)."""
    hub = {"SPLC_HUB": f"tcp/127.0.0.1:{free_port()}"}
    res = splc("replay", str(files["cut"]), "--speed", "0", "--wait-subscribers", "0", cwd=tmp_path, env=hub)
    assert res.returncode == 0, res.stderr
    (warning,) = res.stderr.strip().splitlines()
    assert "cut.mcap: not closed" in warning and "splc recover" in warning
    replayed = int(res.stdout.split()[1])
    assert 0 < replayed < 2000


def test_dataset_build_writes_over_nothing(files: dict[str, Path], tmp_path: Path) -> None:
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "mine.txt").write_text("mine")
    one_line_exit_2(splc("dataset", "build", str(files["good"]), "-o", str(tmp_path / "ds"), cwd=tmp_path))
    assert (tmp_path / "ds" / "mine.txt").read_text() == "mine"
    one_line_exit_2(splc("dataset", "build", str(files["good"]), "-o", str(tmp_path / "d2"), "--transitions", "-5", cwd=tmp_path))


def test_recover_refuses_and_overwrites_nothing(files: dict[str, Path], tmp_path: Path) -> None:
    precious = files["precious"]
    assert "not an MCAP" in one_line_exit_2(splc("recover", str(files["random"]), "-o", str(precious), cwd=tmp_path))
    assert precious.read_text() == "keep me"
    assert "exists" in one_line_exit_2(splc("recover", str(files["cut"]), "-o", str(precious), cwd=tmp_path))
    assert precious.read_text() == "keep me"
    assert "one of the inputs" in one_line_exit_2(splc("recover", str(files["cut"]), "-o", str(files["cut"]), cwd=tmp_path))
    assert "directory" in one_line_exit_2(splc("recover", str(tmp_path), cwd=tmp_path))
    assert "not an MCAP" in one_line_exit_2(splc("recover", str(files["random"]), cwd=tmp_path))
    assert not files["random"].with_name("random.recovered.mcap").exists()
    # and the cut file, which it is for, is salvaged
    res = splc("recover", str(files["cut"]), "-o", str(tmp_path / "salvaged.mcap"), "--json", cwd=tmp_path)
    assert res.returncode == 0 and (tmp_path / "salvaged.mcap").exists()


def test_dataset_stats_of_a_missing_or_cut_dataset(tmp_path: Path) -> None:
    assert "not a dataset" in one_line_exit_2(splc("dataset", "stats", str(tmp_path / "nothing"), cwd=tmp_path))
    n = 50
    arrays = {"episode": np.zeros(n, np.int64), "step": np.arange(n, dtype=np.int32), "outcome": np.zeros(n, np.int8)}
    ds = dataset_store.save(tmp_path / "ds", arrays, {"dt": 0.25})
    data = (ds / "step.npy").read_bytes()
    (ds / "step.npy").write_bytes(data[: len(data) - 40])  # a copy that stopped early
    assert "step.npy" in one_line_exit_2(splc("dataset", "stats", str(ds), cwd=tmp_path))


def test_flags_that_cannot_be_meant(tmp_path: Path) -> None:
    assert "transitions" in one_line_exit_2(splc("collect", "--transitions", "-5", "--out", str(tmp_path / "c"), cwd=tmp_path))
    assert "nosuchservice" in one_line_exit_2(splc("up", "local", "--set", "nosuchservice.x=1", cwd=tmp_path))
    assert "SERVICE.KEY=VALUE" in one_line_exit_2(splc("up", "local", "--set", "nonsense", cwd=tmp_path))
    assert "SPLC_HUB" in one_line_exit_2(splc("status", cwd=tmp_path, env={"SPLC_HUB": "not-an-endpoint"}))
    assert not (tmp_path / "c").exists() and not (tmp_path / "runs").exists()



@pytest.mark.parametrize("policy", ["missing.pt", "artifact:xyz"])
def test_trial_refuses_a_policy_it_cannot_load_before_starting_anything(tmp_path: Path, policy: str) -> None:
    line = one_line_exit_2(splc("trial", "turtlebot-emulated", "--policy", policy, "--episodes", "1", "--out",
                                str(tmp_path / "t"), cwd=tmp_path))
    assert policy in line and not (tmp_path / "t").exists()


@pytest.mark.parametrize("name", ["empty", "short"])
def test_the_reader_refuses_a_file_killed_before_its_first_chunk_in_one_line(files: dict[str, Path], name: str) -> None:
    """A recorder killed before its first flush leaves an empty file (found by splc bench faults under load: the
    empty file raised mcap's bare EndOfFile, not the project's error)."""
    from adapters.recording import iter_records
    from adapters.recording.reader import RecordingUnfinished

    with pytest.raises(RecordingUnfinished, match="not one chunk of it is complete"):
        list(iter_records([files[name]]))
