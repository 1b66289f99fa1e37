"""``splc collect``: simulator, behaviour policy and recorder as separate processes, then the dataset.

The ``collect`` deploy profile runs as a job (services/jobs.py): when the
simulator announces RunFinished and the recorder holds every TransitionBatch
it sent (one per tick), the services stop and the dataset is built from the
recordings.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from adapters.bus import Bus, BusConfig
from contracts import EpisodeEvent, RunFinished, TransitionBatch, keys
from services.jobs.runner import JobError, recorder_report, run_job, service_status
from splc_domain.crowd.behaviour import BEHAVIOUR_PRESETS

CollectError = JobError



def collect(world_profile: str, transitions: int, out: Path, worlds: int | None = None, robot: str = "sim0",
            behaviour: dict[str, Any] | None = None, progress: bool = True, deploy_profile: str = "collect", *,
            bus_config: BusConfig) -> dict[str, Any]:
    knobs = {**BEHAVIOUR_PRESETS.get(world_profile, {}), **(behaviour or {})}
    overrides = {
        "sim": {"profile": world_profile, "transitions": transitions, "require_recorder": True, "robot": robot,
                **({} if worlds is None else {"worlds": worlds})},  # None: the simulator's own default (SimConfig.worlds)
        "behaviour": {"profile": world_profile, "robot": robot, **knobs},
        "recorder": {"out_dir": str(out / "recordings"), "keys": [keys.stream(robot, c.STREAM) for c in (TransitionBatch, EpisodeEvent, RunFinished)]},
    }
    bar = _bar(transitions) if progress else None

    def tick(bus: Bus) -> None:
        st = service_status(bus, "sim")
        if st is not None and bar is not None:
            bar.n = min(int(st.detail.get("transitions", 0)), transitions)
            bar.set_postfix(episodes=int(st.detail.get("episodes", 0)), refresh=False)
            bar.refresh()

    def expected(_msg: RunFinished, bus: Bus) -> dict[str, int]:
        sim = service_status(bus, "sim")
        return {keys.stream(robot, TransitionBatch.STREAM): int(sim.detail.get("tick", 0)) if sim else 0}

    t0 = time.perf_counter()
    try:
        done = run_job(deploy_profile, overrides, out, RunFinished, keys.stream(robot, RunFinished.STREAM), expected, tick,
                       bus_config=bus_config)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    report = recorder_report(out / "recordings")
    from adapters.dataset_store import build
    from splc_domain.crowd import get_profile

    # The data's time step is the world profile's: no world option of the simulator changes dt.
    meta = {"profile": world_profile, "dt": get_profile(world_profile).dt, "collect_wall_s": wall, "lost_messages": report["lost"],
            "episodes_run": done.episodes, "sources": report["files"], "behaviour": knobs}
    info = build([out / "recordings"], out / "dataset", transitions, meta)
    return {**info, "collect_wall_s": wall, "collect_lost": report["lost"], "out": str(out), "dataset": str(out / "dataset")}


def _bar(total: int) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="tr", desc="collect", smoothing=0.1)
