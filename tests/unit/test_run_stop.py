"""A run that ends early (Ctrl-C, SIGTERM) stops its jobs: those in ``splc compare``'s worker threads too, whose
services run in their own sessions and which no signal reaches; and the queued cells never start."""
from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from adapters.bus import BusConfig
from contracts import RunFinished, keys
from services.cli import main as cli_main
from services.jobs import compare as compare_job
from services.jobs import runner
from services.jobs.compare import CompareSpec
from services.jobs.sizes import SIZES
from tests.unit.test_pipeline_sizes import fake_relabelled

pytestmark = pytest.mark.unit


class FakeLauncher:
    """A job's launcher whose services do not finish: a stop ends the job, or after 10 s a service "fails" (so
    that a regression fails the test rather than hanging the suite)."""

    started: list[FakeLauncher] = []

    def __init__(self, *_a: Any, **_kw: Any) -> None:
        self.stopped = threading.Event()
        self.bus = type("FakeBus", (), {"subscribe": lambda *a, **kw: None})()
        self.failure = "gave up"
        self.t0 = time.monotonic()

    def start(self) -> None:
        FakeLauncher.started.append(self)

    def wait_ready(self) -> bool:
        return True

    def check_children(self) -> int | None:
        return 1 if time.monotonic() - self.t0 > 10 else None

    def stop_all(self) -> None:
        self.stopped.set()


@pytest.fixture
def fake_jobs(monkeypatch: pytest.MonkeyPatch) -> list[FakeLauncher]:
    FakeLauncher.started = []
    monkeypatch.setattr(runner, "Launcher", FakeLauncher)
    monkeypatch.setattr(runner, "load_profile", lambda profile, bus: object())
    monkeypatch.setattr(runner, "instanced", lambda spec, overrides, instance: (spec, overrides))
    return FakeLauncher.started


def endless_job(out: Path) -> RunFinished:
    return runner.run_job("train", {}, out, RunFinished, keys.stream("sim0", RunFinished.STREAM), lambda m, b: {},
                          bus_config=BusConfig())


def test_stop_jobs_ends_a_job_in_another_thread_and_its_services(tmp_path: Path, fake_jobs: list[FakeLauncher]) -> None:
    errors: list[BaseException] = []

    def job() -> None:
        try:
            endless_job(tmp_path)
        except runner.JobError as exc:
            errors.append(exc)

    t = threading.Thread(target=job)
    t.start()
    while not fake_jobs:
        time.sleep(0.01)
    runner.stop_jobs()
    try:
        t.join(timeout=5)
        assert not t.is_alive() and "stopped: the run is ending" in str(errors[0])
        assert fake_jobs[0].stopped.is_set()
        with pytest.raises(runner.JobError, match="not started"):  # none starts while the run ends
            endless_job(tmp_path)
    finally:
        runner.allow_jobs()
    assert len(fake_jobs) == 1


def test_ctrl_c_in_compare_stops_the_cell_under_way_and_starts_no_other(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                        fake_jobs: list[FakeLauncher]) -> None:
    data = tmp_path / "data"
    fake_relabelled(data)
    monkeypatch.setattr(compare_job, "shared_data", lambda *a, **kw: {"data": str(data), "columns": {"hr": {"metrics": {}}}})
    cells: list[int] = []

    def train_and_evaluate(run: Any, sizes: Any, trainer: Any, **kw: Any) -> dict[str, Any]:
        cells.append(trainer.seed)
        if len(cells) == 1:  # SIGTERM while the first cell's job runs: the signal reaches the main thread only
            threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGTERM)).start()
        endless_job(tmp_path / f"cell{trainer.seed}")
        raise AssertionError("the job was not stopped")

    monkeypatch.setattr(compare_job, "train_and_evaluate", train_and_evaluate)
    spec = CompareSpec(methods=("hr",), algos=("iql",), seeds=(0, 1, 2), sizes=SIZES["quick"])
    # the CLI's SIGTERM handler (Ctrl-C's way out); SIGINT itself may be ignored here (a background job's, xdist's)
    before = signal.signal(signal.SIGTERM, cli_main._interrupt)
    t0 = time.monotonic()
    try:
        with pytest.raises(KeyboardInterrupt):
            compare_job.compare(spec, tmp_path / "run", say=lambda _: None, bus_config=BusConfig())
    finally:
        signal.signal(signal.SIGTERM, before)
    assert time.monotonic() - t0 < 10  # not when the cells would have ended (10 s each, here)
    assert cells == [0] and len(fake_jobs) == 1 and fake_jobs[0].stopped.is_set()
    assert not runner._stopping.is_set()  # the next run of this process may start jobs again
