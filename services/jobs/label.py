"""``splc label``: the labeller and a recorder as processes; the recording becomes the preference dataset."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from adapters.bus import Bus, BusConfig
from contracts import LabelSetFinished, PreferenceQuery, keys
from services.jobs.runner import recorder_report, run_job


def label(dataset: Path, method: str, queries: int, out: Path, robot: str = "sim0", *, bus_config: BusConfig,
          **options: Any) -> dict[str, Any]:
    overrides = {
        "labeller": {"dataset": str(dataset.resolve()), "method": method, "queries": queries, "robot": robot, **options},
        "recorder": {"out_dir": str(out / "recordings"), "keys": [keys.streams_under(robot, "preferences")]},
    }

    def expected(msg: LabelSetFinished, _bus: Bus) -> dict[str, int]:
        return {keys.stream(robot, PreferenceQuery.STREAM): msg.queries, keys.stream(robot, LabelSetFinished.STREAM): 1}

    t0 = time.perf_counter()
    done = run_job("label", overrides, out, LabelSetFinished, keys.stream(robot, LabelSetFinished.STREAM), expected,
                   bus_config=bus_config)
    from adapters import preference_store

    arrays, meta = preference_store.queries_from_recordings([out / "recordings"])
    report = recorder_report(out / "recordings")
    meta.update(lost_messages=report["lost"], label_wall_s=time.perf_counter() - t0)
    preference_store.save(out, arrays, meta)
    return {**meta, "out": str(out), "queries_recorded": int(arrays["y"].shape[0]), "finished_queries": done.queries}
