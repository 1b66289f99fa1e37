"""``splc compare``: Table III over methods, algorithms and seeds, next to the paper's numbers."""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Callable

from services.cli.common import WORLDS, InputError, add_json_flag, print_json
from services.cli.config_flags import with_flag
from services.cli.executor_flags import add_executor_arguments, make_executor


def _names(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


def _assignments(text: str, parse_value: Callable[[str], object], form: str) -> dict[str, object]:
    """``a=1,b=2`` -> {"a": parse_value("1"), ...}; a bad value or a name given twice is refused, naming ``form``."""
    values: dict[str, object] = {}
    for item in _names(text):
        name, _, value = item.partition("=")
        name = name.strip()
        try:
            parsed = parse_value(value.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"{item!r}: give {form}") from None
        if name in values:
            raise argparse.ArgumentTypeError(f"{name!r} given twice")
        values[name] = parsed
    return values


def _positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise ValueError(text)
    return int(text)


def _seed_list(text: str) -> tuple[int, ...]:
    parts = [p.strip() for p in text.split("/")]
    if not all(p.isdigit() for p in parts):
        raise ValueError(text)
    return tuple(int(p) for p in parts)


def _algo_steps(text: str) -> dict[str, int]:
    """``cql=25000,td3bc=50000`` -> {"cql": 25000, "td3bc": 50000}."""
    return _assignments(text, _positive_int, "ALGO=STEPS, STEPS a positive whole number")  # type: ignore[return-value]


def _method_seeds(text: str) -> dict[str, tuple[int, ...]]:
    """``hpr=0,rpr=0/1`` -> {"hpr": (0,), "rpr": (0, 1)}."""
    return _assignments(text, _seed_list, "METHOD=SEED[/SEED...], seeds whole numbers")  # type: ignore[return-value]


_SIZE_FLAGS = {"transitions": "transitions", "queries": "queries", "reward_steps": "reward_steps", "rl_steps": "rl_steps",
               "algo_rl_steps": "algo_rl_steps", "encoder": "encoder", "eval_episodes": "episodes", "eval_every": "eval_every",
               "resume_every": "resume_every"}
"""The sizes' fields this command overrides: PipelineSizes' field -> the flag's dest."""
_SPEC_FLAGS = ("methods", "algos", "seeds", "method_seeds", "world", "workers", "threads", "device")
"""CompareSpec's fields that are flags of the same name (and human_labels, given as a path)."""


def _flag_of(field: str) -> str | None:
    """The flag that sets a spec's or the sizes' field (None: a size's own setting, no flag here)."""
    dest = _SIZE_FLAGS.get(field) or (field if field in (*_SPEC_FLAGS, "human_labels") else None)
    return None if dest is None else "--" + dest.replace("_", "-")


def add_compare_arguments(p: argparse.ArgumentParser) -> None:
    from services.jobs.compare import CompareSpec  # its defaults, said in the help (zenoh is loaded for the parser already)
    from services.jobs.sizes import SIZES

    default = CompareSpec()
    p.add_argument("--methods", type=_names, help=f"comma-separated rewards: hr,hpr,rpr,splc (and human, with --human-labels; default {','.join(default.methods)})")
    p.add_argument("--human-labels", type=Path,
                   help="method human: people's labels of this run's dataset (a splc label-ui --out directory or its human_labels.jsonl)")
    p.add_argument("--algos", type=_names, help=f"comma-separated algorithms: iql,cql,td3bc (default {','.join(default.algos)})")
    p.add_argument("--seeds", type=lambda t: tuple(int(x) for x in _names(t)), help=f"comma-separated RL seeds (default {','.join(map(str, default.seeds))})")
    p.add_argument("--method-seeds", type=_method_seeds, metavar="METHOD=SEED[/SEED...],...",
                   help="seeds of some methods instead of --seeds (e.g. hpr=0,rpr=0: one seed each)")
    p.add_argument("--size", choices=tuple(SIZES), default="quick", help="base sizes (see splc pipeline)")
    p.add_argument("--transitions", type=int, help="override: dataset transitions")
    p.add_argument("--queries", type=int, help="override: preference queries per label set")
    p.add_argument("--reward-steps", type=int, help="override: reward-model gradient steps")
    p.add_argument("--rl-steps", type=int, help="override: offline RL gradient steps per cell")
    p.add_argument("--algo-rl-steps", type=_algo_steps, metavar="ALGO=STEPS,...",
                   help="override: RL steps of some algorithms (e.g. cql=20000, as deploy/table_iii.sh: CQL runs about 8x slower per step)")
    p.add_argument("--encoder", choices=("attention", "deepsets", "mlp"), help="override: policy encoder")
    p.add_argument("--episodes", type=int, help="override: test episodes per cell (the paper: 500)")
    p.add_argument("--eval-every", type=int,
                   help="override: periodic evaluation (validation seeds) every N RL steps; with keep-best sizes the best is kept (0: none, the last state)")
    p.add_argument("--resume-every", type=int, help="override: RL steps between a trainer's resume points")
    p.add_argument("--world", choices=WORLDS, help=f"world profile (default {default.world})")
    p.add_argument("--device", help="torch device of the reward models and the policies (cpu, cuda)")
    p.add_argument("--workers", type=int, help=f"cells trained at once (each its own processes on the bus; default {default.workers})")
    p.add_argument("--threads", type=int, help="torch threads per trainer (0: 1 with several workers)")
    p.add_argument("--out", type=Path, help="run directory (default runs/compare/<size>__<time>)")
    p.add_argument("--resume", action="store_true", help="reuse the finished steps and cells of an earlier run in --out")
    add_executor_arguments(p)
    add_json_flag(p)


def run_compare(args: argparse.Namespace) -> int:
    from adapters.cluster import CellError
    from services.cli.common import default_run_dir
    from services.jobs.compare import CompareSpec, compare
    from services.jobs.runner import JobError
    from services.jobs.compare import CompareSpec  # its defaults, said in the help (zenoh is loaded for the parser already)
    from services.jobs.sizes import SIZES

    default = CompareSpec()
    overrides = {field: getattr(args, dest) for field, dest in _SIZE_FLAGS.items() if getattr(args, dest) is not None}
    try:
        given = {k: getattr(args, k) for k in _SPEC_FLAGS if getattr(args, k) is not None}  # the rest: CompareSpec's defaults, declared there only
        spec = CompareSpec(**given, human_labels=str(args.human_labels.resolve()) if args.human_labels else "",
                           sizes=dataclasses.replace(SIZES[args.size], **overrides))
    except ValueError as exc:
        raise InputError(with_flag(str(exc), _flag_of)) from None
    out = args.out or default_run_dir("compare", args.size)
    say = lambda s: print(f"compare | {s}", flush=True)  # noqa: E731
    executor = make_executor(args, say)  # a bad --executor setting: InputError, one line from main
    try:
        results = compare(spec, out, args.resume, say=say, bus_config=args.bus_config, executor=executor)
    except (JobError, CellError) as exc:  # a step failed: its logs are in the run directory (any other error is the CLI's to report)
        print(f"splc compare: {exc} (run directory {out})")
        return 1
    finally:
        executor.close()
    if args.json:
        print_json(results)
    else:
        print((out / "compare.md").read_text())
        print(f"run directory: {out}")
    return 1 if results["failed"] else 0
