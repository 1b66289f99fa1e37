"""Run a deploy profile as a job: start it, wait for its finish message, make sure the
recorder holds everything, stop it. ``splc collect``, ``splc label`` and the pipeline
steps are all such jobs, so every step is separate processes over the bus.
"""
from __future__ import annotations

import dataclasses
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO, TypeVar

from adapters.bus import Bus, BusConfig
from contracts import Contract, ContractError, ServiceStatus, keys
from services.launcher.launcher import Launcher
from services.launcher.profile import Profile, load_profile
from contracts.errors import SplcError

F = TypeVar("F", bound=Contract)


class JobError(SplcError, RuntimeError):
    pass


_stopping = threading.Event()
"""Set while a run that this process drives ends early. SIGTERM and Ctrl-C reach the main thread only, and the
services of a job run in their own sessions: a job in a worker thread (``splc compare``'s cells) would train on
to its end, and the pool would start the cells still queued."""


def stop_jobs() -> None:
    """Every job under way in this process stops within half a second (its services with it), and none starts,
    until :func:`allow_jobs`."""
    _stopping.set()


def allow_jobs() -> None:
    _stopping.clear()


def service_status(bus: Bus, name: str, timeout_s: float = 2.0) -> ServiceStatus | None:
    for _k, payload in bus.query(keys.service_query(name, "status"), timeout_s=timeout_s, max_bytes=ServiceStatus.MAX_BYTES):
        try:
            return ServiceStatus.decode(payload)
        except ContractError:
            return None
    return None


def instanced(profile: Profile, overrides: dict[str, dict[str, Any]], instance: str) -> tuple[Profile, dict[str, dict[str, Any]]]:
    """The profile with every service renamed ``<name>-<instance>``, so that several runs of one job
    profile share a bus without mixing their health tokens and status queries (``splc compare``)."""
    if not instance:
        return profile, overrides
    services = tuple(dataclasses.replace(s, name=f"{s.name}-{instance}") for s in profile.services)
    return dataclasses.replace(profile, services=services), {f"{k}-{instance}": v for k, v in overrides.items()}


def run_job(profile: str, overrides: dict[str, dict[str, Any]], out: Path, finished: type[F], finished_key: str,
            expected: Callable[[F, Bus], dict[str, int]], tick: Callable[[Bus], None] | None = None,
            log: TextIO | None = None, timeout_s: float = 24 * 3600, instance: str = "",
            accept: Callable[[F], bool] | None = None, *, bus_config: BusConfig) -> F:
    """Returns the finish message once the recorder holds ``expected(msg, bus)`` messages per key.

    ``bus_config``: the entry point's bus (SPLC_HUB's hub, say), under the profile's own ``[bus]`` table.

    ``instance`` renames the profile's services (see :func:`instanced`); the caller gives the run its
    own robot namespace too, so that its streams do not mix with a concurrent run's. ``accept``
    filters finish messages (another job's on the same key is ignored, not taken for ours).
    """
    if _stopping.is_set():
        raise JobError(f"{profile} not started: the run is ending")
    out.mkdir(parents=True, exist_ok=True)
    logfile = log or open(out / f"{profile}.log", "a")
    spec, overrides = instanced(load_profile(profile, bus_config), overrides, instance)
    launcher = Launcher(spec, out / "run", overrides, out=logfile)
    done: queue.SimpleQueue[F] = queue.SimpleQueue()
    try:
        launcher.start()
        assert launcher.bus is not None
        bus = launcher.bus
        bus.subscribe(finished, finished_key, lambda r: done.put(r.msg) if accept is None or accept(r.msg) else None)
        if not launcher.wait_ready():
            raise JobError(launcher.failure)
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                msg = done.get(timeout=0.5)
                break
            except queue.Empty:
                pass
            if _stopping.is_set():
                raise JobError(f"{profile} stopped: the run is ending")
            if launcher.check_children() is not None:
                raise JobError(launcher.failure or f"a service of {profile} stopped before the job finished")
            if tick is not None:
                tick(bus)
            if time.monotonic() > deadline:
                raise JobError(f"{profile} did not finish within {timeout_s:.0f} s")
        _wait_recorded(bus, expected(msg, bus))
        return msg
    finally:
        launcher.stop_all()
        if log is None:
            logfile.close()


def _wait_recorded(bus: Bus, expected: dict[str, int], timeout_s: float = 120.0) -> None:
    if not expected:  # a job without a recorder
        return
    deadline = time.monotonic() + timeout_s
    rec = None
    while time.monotonic() < deadline:
        rec = service_status(bus, "recorder")
        if rec is not None and rec.detail.get("pending", 1) == 0 and all(
                rec.detail.get(f"count/{k}", 0) >= n for k, n in expected.items()):
            return
        time.sleep(0.1)
    have = {k: rec.detail.get(f"count/{k}", 0) for k in expected} if rec else {}
    raise JobError(f"the recorder did not receive everything within {timeout_s:.0f} s: expected {expected}, has {have}")


def recorder_report(directory: Path) -> dict[str, Any]:
    import json

    reports = sorted(directory.glob("*.report.json"))
    if not reports:
        raise JobError(f"no recorder report in {directory}")
    return json.loads(reports[-1].read_text())
