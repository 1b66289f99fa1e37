"""A service that does one job and reports it: the shape of reward training, relabelling, training.

Subclasses implement ``work() -> (outputs, metrics)``; the base publishes the
outputs as artifacts (content hash, fetchable over the bus), then JobFinished,
and exits (or stays up serving the artifacts with ``serve_after``).
"""
from __future__ import annotations

import dataclasses
import time
import traceback
from pathlib import Path
from typing import ClassVar

from adapters.artifacts import ArtifactServer
from contracts import JobFinished, keys
from services.runtime import Service, ServiceConfig, opt


@dataclasses.dataclass(frozen=True)
class JobConfig(ServiceConfig):
    out_dir: str = "runs/job"
    """Directory of the job's outputs."""
    serve_after: bool = False
    """Stay up after the job and serve its artifacts (otherwise exit)."""
    announce_timeout_s: float = opt(5.0, ge=0)
    """How long to wait for a listener of JobFinished before announcing anyway."""


class JobService(Service[JobConfig]):  # type: ignore[type-var]
    artifact_kind: ClassVar[str] = "file"

    def work(self) -> tuple[dict[str, str], dict[str, float]]:
        raise NotImplementedError

    def setup(self) -> None:
        self.done_pub = self.bus.publisher(JobFinished, keys.stream(self.config.robot, JobFinished.STREAM))
        self.artifacts = ArtifactServer(self.bus, self.name)
        Path(self.config.out_dir).mkdir(parents=True, exist_ok=True)

    def run(self) -> None:
        t0 = time.perf_counter()
        try:
            outputs, metrics = self.work()
            ok, message = True, f"done in {time.perf_counter() - t0:.1f} s"
        except Exception as exc:  # report the failure on the bus, then fail the process
            if self.stopping.is_set():  # asked to stop (SIGTERM): the job gave up on purpose
                self.log.info("stopped before the job finished: %s", exc)
                return
            self.log.error("job failed: %s\n%s", exc, traceback.format_exc())
            outputs, metrics, ok, message = {}, {}, False, f"{type(exc).__name__}: {exc}"
        if self.stopping.is_set():
            return
        for name, path in outputs.items():
            if Path(path).is_file():
                self.artifacts.offer(path, self.artifact_kind, {"job": self.name, "output": name})
        self.done_pub.wait_for_subscribers(self.config.announce_timeout_s)
        self.done_pub.publish(JobFinished(job=self.name, kind=self.artifact_kind, ok=ok, outputs=outputs,
                                          metrics=metrics, message=message))
        self.message = message
        self.log.info("%s", message)
        if not ok:
            raise SystemExit(1)
        if self.config.serve_after:
            self.stopping.wait()
