"""The unit of work a run places somewhere: a cell, and the port that runs cells (an executor).

A cell is one step of a run directory (collect, a label set, a reward model, a relabelling, a policy's
training, an evaluation): a module-level function, its arguments, the files it reads and the
directories it writes. ``LocalExecutor`` calls the function here, on the caller's bus, as the
commands always did; ``RayExecutor`` (``adapters.cluster.ray_executor``) runs it on a node of a Ray
cluster, on that node's own bus, moving the files by content.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol

from adapters.bus import BusConfig
from contracts.errors import SplcError


class CellError(SplcError, RuntimeError):
    """A cell failed for a reason of its own (its config, its job): the message is the cell's error."""


@dataclasses.dataclass(frozen=True)
class Cell:
    """``fn(bus_config=..., **kwargs)`` returns the step's record (plain JSON values).

    ``fn`` must be a module-level function (it is named, not sent, when the cell runs elsewhere). Paths
    in ``kwargs`` are this machine's; ``inputs`` are the files and directories ``fn`` reads, ``outputs``
    the directories it writes (both absolute). What an output directory already holds (a resume point
    from an earlier attempt, the columns a relabelling adds to) goes with the cell as well."""

    name: str
    fn: Callable[..., dict[str, Any]]
    kwargs: Mapping[str, Any]
    inputs: tuple[Path, ...] = ()
    outputs: tuple[Path, ...] = ()
    cpus: float = 1.0
    gpus: float = 0.0

    def __post_init__(self) -> None:
        for p in (*self.inputs, *self.outputs):
            if not p.is_absolute():
                raise ValueError(f"cell {self.name}: {p} is not an absolute path")


class Executor(Protocol):
    """Runs cells; the run directory's step log (``services.jobs.run_dir.Run``) decides which still need to."""

    workers: int
    """Cells of a matrix to run at once."""
    threads: int
    """torch threads a trainer takes (0: torch's default)."""
    fail_fast: bool
    """A failed cell stops the whole run (else it is reported and the others go on)."""

    def instance(self, index: int) -> str:
        """Service-name suffix of concurrent cell ``index`` when cells share one bus ("" when they do not)."""

    def execute(self, cell: Cell) -> dict[str, Any]:
        """The cell's record, its outputs in place under this machine's paths."""

    def cancel(self) -> None:
        """Stop the cells under way (the run is ending early)."""

    def close(self) -> None:
        """Release what the executor holds."""

    def describe(self) -> dict[str, Any]:
        """Where cells run, for the run's manifest."""


class LocalExecutor:
    """Cells as calls in this process, their services on this machine's bus (``--workers N`` at once)."""

    fail_fast = False

    def __init__(self, bus_config: BusConfig, workers: int = 1) -> None:
        self.bus_config = bus_config
        self.workers = workers
        # two 1-thread trainers use two cores better than one 2-thread trainer with small networks
        self.threads = 1 if workers > 1 else 0

    def instance(self, index: int) -> str:
        return f"c{index}" if self.workers > 1 else ""

    def execute(self, cell: Cell) -> dict[str, Any]:
        return cell.fn(bus_config=self.bus_config, **cell.kwargs)

    def cancel(self) -> None:
        pass  # the cells are calls in the caller's threads: the caller stops their jobs (services.jobs.runner.stop_jobs)

    def close(self) -> None:
        pass

    def describe(self) -> dict[str, Any]:
        return {"executor": "local", "workers": self.workers}
