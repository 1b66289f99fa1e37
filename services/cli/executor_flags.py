"""``--executor local|ray`` and its settings, shared by ``splc compare`` and ``splc pipeline``."""
from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from services.cli.common import InputError


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("where the cells run")
    g.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="local: this machine's processes (--workers at once); ray: a Ray cluster's nodes (docs/cluster.md)")
    g.add_argument("--ray-address", metavar="HOST:PORT",
                   help="the Ray cluster to join (default: the instance 'ray start' made on this machine, else a new local one)")
    g.add_argument("--cpus-per-cell", type=int, default=1, help="with --executor ray: CPUs each cell asks Ray for (and its torch threads)")


def make_executor(args: argparse.Namespace, say: Callable[[str], None]) -> Any:
    """The executor the flags ask for; ``InputError`` (one line, exit 2) for a combination that cannot run."""
    from adapters.cluster import LocalExecutor

    workers = getattr(args, "workers", None)  # None: not given (or a command without the flag)
    if args.executor == "local":
        if args.ray_address:
            raise InputError("--ray-address: only with --executor ray")
        return LocalExecutor(args.bus_config, workers) if workers is not None else LocalExecutor(args.bus_config)
    if workers not in (None, 1):
        raise InputError("--workers: the local executor's; with --executor ray the cluster's CPUs decide (see --cpus-per-cell)")
    from adapters.bus import Bus
    from adapters.cluster import CellError
    from adapters.cluster.board import CellBoard

    try:
        from adapters.cluster.ray_executor import RayExecutor

        bus = Bus.open(args.bus_config)  # the cells under way answer splc status here
        return RayExecutor(args.ray_address, say, cpus_per_cell=args.cpus_per_cell, board=CellBoard(bus))
    except CellError as exc:
        raise InputError(str(exc)) from None
    except (ConnectionError, RuntimeError) as exc:  # Ray's way of saying it found no cluster there
        raise InputError(f"--ray-address {args.ray_address or '(local)'}: {str(exc).splitlines()[0]}") from None
