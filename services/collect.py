"""``splc collect``: simulator, behaviour policy and recorder as separate processes, then the dataset.

The launcher runs the ``collect`` deploy profile; this module only watches:
it waits for the simulator's RunFinished, then until the recorder holds every
TransitionBatch the simulator published, stops the services (the recorder
closes its files) and builds the dataset from the recordings.
"""
from __future__ import annotations

import json
import queue
import time
from pathlib import Path
from typing import Any, TextIO

from adapters.bus import Bus
from contracts import ContractError, EpisodeEvent, RunFinished, ServiceStatus, TransitionBatch, keys
from services.launcher.launcher import Launcher
from services.launcher.profile import load_profile


class CollectError(RuntimeError):
    pass


# Behaviour knobs per world profile, tuned so the dataset is of the paper's medium quality
# (Table I: 76.2% success, 23.6% collision, 0.2% timeout, 11.7 s). The reference profile uses
# the reference code's own values; the unicycle robot of the paper profile needs a wider
# safety space to get there (measured sweep in the collect notes).
BEHAVIOUR_PRESETS: dict[str, dict[str, float]] = {
    "reference": {"noise_std": 0.1, "safety_space": 0.05},
    "paper": {"noise_std": 0.1, "safety_space": 0.2},
}


def _status(bus: Bus, name: str) -> ServiceStatus | None:
    for _k, payload in bus.query(keys.service_query(name, "status"), timeout_s=2.0):
        try:
            return ServiceStatus.decode(payload)
        except ContractError:
            return None
    return None


def collect(world_profile: str, transitions: int, out: Path, worlds: int = 64, robot: str = "sim0",
            behaviour: dict[str, Any] | None = None, progress: bool = True, log: TextIO | None = None,
            deploy_profile: str = "collect") -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    profile = load_profile(deploy_profile)
    overrides = {
        "sim": {"profile": world_profile, "transitions": transitions, "worlds": worlds, "require_recorder": True, "robot": robot},
        "behaviour": {"profile": world_profile, "robot": robot, **BEHAVIOUR_PRESETS.get(world_profile, {}), **(behaviour or {})},
        "recorder": {"out_dir": str(out / "recordings"), "keys": [keys.stream(robot, c.STREAM) for c in (TransitionBatch, EpisodeEvent, RunFinished)]},
    }
    logfile = log or open(out / "collect.log", "w")
    launcher = Launcher(profile, out / "run", overrides, out=logfile)
    t0 = time.perf_counter()
    finished: queue.SimpleQueue[RunFinished] = queue.SimpleQueue()
    try:
        launcher.start()
        assert launcher.bus is not None
        bus = launcher.bus
        bus.subscribe(RunFinished, keys.stream(robot, RunFinished.STREAM), lambda r: finished.put(r.msg))
        if not launcher.wait_ready():
            raise CollectError(launcher.failure)
        done = _watch(launcher, bus, transitions, finished, progress)
        _wait_recorded(launcher, bus, robot)
    finally:
        launcher.stop_all()
        if log is None:
            logfile.close()
    wall = time.perf_counter() - t0
    report = _recorder_report(out / "recordings")
    from adapters.dataset_store import build

    meta = {"profile": world_profile, "dt": 0.25, "collect_wall_s": wall, "lost_messages": report["lost"],
            "episodes_run": done.episodes, "sources": report["files"],
            "behaviour": {**BEHAVIOUR_PRESETS.get(world_profile, {}), **(behaviour or {})}}
    info = build([out / "recordings"], out / "dataset", transitions, meta)
    return {**info, "collect_wall_s": wall, "collect_lost": report["lost"], "dataset": str(out / "dataset")}


def _watch(launcher: Launcher, bus: Bus, target: int, finished: "queue.SimpleQueue[RunFinished]", progress: bool) -> RunFinished:
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=target, unit="tr", desc="collect", smoothing=0.1)
    try:
        while True:
            try:
                return finished.get(timeout=0.5)
            except queue.Empty:
                pass
            failed = launcher.check_children()
            if failed is not None:
                raise CollectError(launcher.failure or "a service stopped before the collection finished")
            st = _status(bus, "sim")
            if st is not None and bar is not None:
                bar.n = min(int(st.detail.get("transitions", 0)), target)
                bar.set_postfix(episodes=int(st.detail.get("episodes", 0)), refresh=False)
                bar.refresh()
    finally:
        if bar is not None:
            bar.n = bar.total
            bar.close()


def _wait_recorded(launcher: Launcher, bus: Bus, robot: str, timeout_s: float = 120.0) -> None:
    """Until the recorder has every TransitionBatch the simulator sent (one per tick)."""
    key = keys.stream(robot, TransitionBatch.STREAM)
    sim = _status(bus, "sim")
    ticks = int(sim.detail.get("tick", 0)) if sim else 0
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rec = _status(bus, "recorder")
        if rec is not None and rec.detail.get(f"count/{key}", 0) >= ticks and rec.detail.get("pending", 1) == 0:
            return
        time.sleep(0.1)
    raise CollectError(f"the recorder did not receive all {ticks} transition messages within {timeout_s:.0f} s")


def _recorder_report(directory: Path) -> dict[str, Any]:
    reports = sorted(directory.glob("*.report.json"))
    if not reports:
        raise CollectError(f"no recorder report in {directory}")
    return json.loads(reports[-1].read_text())
