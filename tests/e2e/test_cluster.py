"""``splc compare --executor ray`` on a real two-node Ray cluster on this machine (issue 16).

The cluster is two ``ray start`` nodes, one CPU each, their own temp directories and cell caches, joined
over this machine's address with a fresh auth token. Every run here (local and ray) runs its processes at
one torch thread (``OMP_NUM_THREADS=1``, what Ray gives a 1-CPU task), so the numbers can be compared
exactly: with torch's default two threads, float sums round differently and the continuous metrics differ
in the seventh digit.
"""
from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from adapters.bus import free_hub_port
from tests.conftest import REPO, free_port

pytestmark = [pytest.mark.e2e, pytest.mark.cluster]

RAY = str(Path(sys.executable).with_name("ray"))
# 400 RL steps with a resume point every 100: the node is killed after the victim's first point (step 100) and a
# splc status call (2-4 s beside another test worker), so 300 steps (8 s at the MLP's 37 steps/s) must remain; with
# 300 steps in all the cell once finished before the kill landed.
SETTINGS = ["--methods", "hr,splc", "--algos", "iql", "--seeds", "0,1", "--transitions", "4000", "--queries", "16",
            "--reward-steps", "20", "--rl-steps", "400", "--resume-every", "100", "--encoder", "mlp", "--episodes", "6",
            "--eval-every", "0"]
TIMINGS = re.compile(r"(wall_s|per_s|^relabel_s|^train_s)$")
"""Keys that measure how long something took, not what it gave."""


@dataclass
class Cluster:
    address: str
    env: dict[str, str]
    nodes: dict[str, subprocess.Popen[bytes]]
    tmp: Path

    def kill(self, name: str) -> None:
        """SIGKILL to the node's whole process group: its raylet, object store and workers, at once."""
        os.killpg(self.nodes[name].pid, signal.SIGKILL)
        self.nodes[name].wait(timeout=30)


def _alive(address: str, env: dict[str, str]) -> list[str]:
    probe = ("import ray; ray.init(address=%r, log_to_driver=False, configure_logging=False); "
             "print(sorted(n['NodeName'] for n in ray.nodes() if n['Alive']))" % address)
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=120)
    return json.loads(p.stdout.strip().splitlines()[-1].replace("'", '"')) if p.returncode == 0 and p.stdout.strip() else []


@pytest.fixture(scope="module")
def cluster() -> Iterator[Cluster]:
    tmp = Path(tempfile.mkdtemp(prefix="splc-ray-"))  # short: Ray's sockets live under it
    token = tmp / "token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    port = free_port()
    env = {**os.environ, "PYTHONPATH": str(REPO), "RAY_AUTH_TOKEN_PATH": str(token), "RAY_USAGE_STATS_ENABLED": "0"}
    common = ["--num-cpus=1", "--disable-usage-stats", "--block"]
    nodes: dict[str, subprocess.Popen[bytes]] = {}
    try:
        nodes["head"] = subprocess.Popen(
            [RAY, "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}", "--node-name=head",
             "--include-dashboard=false", f"--temp-dir={tmp / 'head'}", *common],
            env={**env, "SPLC_CELL_CACHE": str(tmp / "cache-head")}, stdout=open(tmp / "head.log", "wb"),
            stderr=subprocess.STDOUT, start_new_session=True)
        address = f"127.0.0.1:{port}"
        deadline = time.monotonic() + 120
        while "head" not in _alive(address, env):
            assert nodes["head"].poll() is None and time.monotonic() < deadline, (tmp / "head.log").read_text()[-2000:]
        nodes["second"] = subprocess.Popen(
            [RAY, "start", f"--address={address}", "--node-name=second", f"--temp-dir={tmp / 'second'}", *common],
            env={**env, "SPLC_CELL_CACHE": str(tmp / "cache-second")}, stdout=open(tmp / "second.log", "wb"),
            stderr=subprocess.STDOUT, start_new_session=True)
        while _alive(address, env) != ["head", "second"]:
            assert nodes["second"].poll() is None and time.monotonic() < deadline, (tmp / "second.log").read_text()[-2000:]
            time.sleep(1)
        yield Cluster(address, env, nodes, tmp)
    finally:  # each node is a process group of its own (raylet, object store, workers): nothing of it outlives the tests
        for proc in nodes.values():
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=30)
        shutil.rmtree(tmp, ignore_errors=True)


def _compare(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "services.cli.main", "compare", *SETTINGS, *extra, "--out", str(out), "--json"]


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cluster") / "local"
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    p = subprocess.run(_compare(out, "--workers", "2"), capture_output=True, text=True, env=env, timeout=900)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return out


def _results(out: Path) -> Any:
    """compare.json without timings, its paths relative to the run directory, its spec without the executor's workers."""
    def clean(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items() if not TIMINGS.search(k) and k != "workers"}
        if isinstance(v, list):
            return [clean(x) for x in v]
        return v.replace(str(out), "<run>") if isinstance(v, str) else v

    return clean(json.loads((out / "compare.json").read_text()))


def _files(out: Path) -> set[str]:
    """The run directory's files, the recorders' time-stamped names made generic (the launchers' run/ folders say
    where each service ran, so they are left out)."""
    names = set()
    for p in out.rglob("*"):
        rel = str(p.relative_to(out))
        if p.is_file() and "/run/" not in f"/{rel}":
            names.add(re.sub(r"splc_\d{8}-\d{6}_", "splc_<time>_", rel))
    return names


@pytest.mark.timeout(900)  # beside another test worker on 2 cores the run took over 300 s
def test_ray_compare_equals_local_on_both_nodes_and_a_killed_nodes_cell_resumes(cluster: Cluster, local_run: Path,
                                                                               tmp_path: Path) -> None:
    """The cells spread over both nodes; once a training on the second node has sent a resume point, that node is
    killed (SIGKILL to its whole process group). The training goes on from the point on the head node, and the
    run directory and its compare.json are the local run's, to the last digit."""
    out = tmp_path / "ray"
    hub = f"tcp/127.0.0.1:{free_hub_port()}"
    env = {**cluster.env, "SPLC_HUB": hub}
    proc = subprocess.Popen(_compare(out, "--executor", "ray", "--ray-address", cluster.address),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    lines: list[str] = []
    victim = ""
    assert proc.stdout is not None
    try:
        for line in proc.stdout:
            lines.append(line)
            m = re.search(r"(train-\S+): resume point from node second/", line)
            if m and not victim:
                victim = m.group(1)
                # splc status on the driver's bus lists the cells under way, with their node
                status = subprocess.run([sys.executable, "-m", "services.cli.main", "status", "--json"],
                                        capture_output=True, text=True, env=env, timeout=60)
                rows = json.loads(status.stdout.strip().splitlines()[-1])["services"]
                cells = {r["service"]: r for r in rows if r.get("kind") == "cell"}
                assert f"cell-{victim}" in cells and "node second/" in cells[f"cell-{victim}"]["message"], rows
                cluster.kill("second")
        proc.wait(timeout=900)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = "".join(lines)
    assert proc.returncode == 0 and victim, text[-4000:]
    assert re.search(rf"{victim}: lost node second/\w+ \(\w+\); again from its resume point", text), text[-4000:]
    assert re.search(rf"{victim}: on node head/\w+ \(attempt 2\)", text), text[-4000:]
    assert re.search(r"train-\S+ \| node (head|second)/\w+: step \d+/400, \d+ steps/s, ETA", text), text[-4000:]
    steps = json.loads((out / "steps.json").read_text())
    assert steps[victim]["metrics"]["resumed_from_step"] >= 100

    assert _results(out) == _results(local_run)
    assert _files(out) == _files(local_run) | {"cluster.json"}
    placed = json.loads((out / "cluster.json").read_text())
    nodes = {a["node_name"].split("/")[0] for rec in placed.values() for a in rec["attempts"]}
    assert nodes == {"head", "second"}, placed
    assert [a["node_name"].split("/")[0] for a in placed[victim]["attempts"]] == ["second", "head"]
    assert len([k for k in placed if k.startswith("train-")]) == 4
    # content moved by hash: every blob reached each node at most once, not once per cell
    fetched = sum(a.get("fetched_bytes", 0) for rec in placed.values() for a in rec["attempts"])
    put = sum(a.get("put_bytes", 0) for rec in placed.values() for a in rec["attempts"])
    assert 0 < fetched <= 2 * put


def test_a_cell_with_a_bad_config_fails_the_run_at_once_with_its_error(cluster: Cluster, tmp_path: Path) -> None:
    """A dataset too short for the queries asked (what only the labeller, with the dataset, can see: a bad size is
    refused before any step runs): the labeller refuses its config; the run stops there with that message, not
    after three tries, and no later step starts."""
    out = tmp_path / "bad"
    cmd = _compare(out, "--executor", "ray", "--ray-address", cluster.address)
    cmd[cmd.index("--transitions") + 1] = "30"
    p = subprocess.run(cmd, capture_output=True, text=True, env=cluster.env, timeout=900)
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    last = p.stdout.strip().splitlines()[-1]
    # exit code 2 before or after the launcher saw it ready (the labeller refuses as soon as it has read the dataset)
    assert re.match(r"splc compare: labeller (exited with|failed with exit code) 2", last), p.stdout[-3000:]
    assert "queries: the dataset gives only 0 pairs" in last, p.stdout[-3000:]
    assert "attempt 2" not in p.stdout and "reward-splc ..." not in p.stdout and "Traceback" not in p.stdout + p.stderr
    assert set(json.loads((out / "steps.json").read_text())) == {"collect"}
