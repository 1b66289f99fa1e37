"""``splc pipeline [--size quick|paper] [--out DIR]``: the users' main job."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import DEFAULT_WORLD, WORLDS, add_json_flag, add_old_spelling, print_json
from services.cli.executor_flags import add_executor_arguments, make_executor


def add_pipeline_arguments(p: argparse.ArgumentParser) -> None:
    size = p.add_argument("--size", choices=("quick", "paper"), default="quick",
                          help="quick: fits 20 min on 2 cores; paper: 500k transitions, 2,000 queries, 10k reward and 100k RL steps")
    add_old_spelling(p, "--profile", size)  # deprecated: PROFILE names deploy profiles (splc up)
    p.add_argument("--out", type=Path, help="run directory (default runs/pipeline/<size>__<time>)")
    p.add_argument("--world", choices=WORLDS, default=DEFAULT_WORLD, help="world profile")
    p.add_argument("--algo", choices=("iql", "cql", "td3bc"), default="iql", help="offline RL algorithm")
    p.add_argument("--method", choices=("splc", "hr", "hpr", "rpr"), default="splc", help="reward")
    p.add_argument("--seed", type=int, default=0, help="seed of labels, reward and policy")
    p.add_argument("--device", default="cpu", help="torch device of the reward model and the policy (cpu, cuda)")
    from services.jobs.sizes import PIPELINE_PERCEPTION
    from services.trainer.service import PERCEPTIONS

    defaults = ", ".join(f"{v} in the {k} world" for k, v in PIPELINE_PERCEPTION.items())

    p.add_argument("--perception", choices=PERCEPTIONS, default="",
                   help="what the policy learns on: the recorded observations (truth), an augmentation of them as the "
                        "robot's leg tracker sees (tracker), or the leg tracker's tracks of the replayed episodes "
                        "(tracker-replay, a perceive step); but truth, tested on both (results show tracker_success); "
                        f"default {defaults}, tracker elsewhere")
    p.add_argument("--resume", action="store_true", help="reuse the finished steps of an earlier run in --out")
    add_executor_arguments(p)
    add_json_flag(p)


def run_pipeline(args: argparse.Namespace) -> int:
    from adapters.cluster import CellError
    from services.cli.common import default_run_dir
    from services.jobs.runner import JobError
    from services.jobs.pipeline import pipeline

    out = args.out or default_run_dir("pipeline", args.size)
    say = lambda s: print(f"pipeline | {s}", flush=True)  # noqa: E731
    executor = make_executor(args, say)  # a bad --executor setting: InputError, one line from main
    try:
        results = pipeline(args.size, out, args.world, args.algo, args.method, args.seed, args.resume, say=say,
                           device=args.device, perception=args.perception, bus_config=args.bus_config, executor=executor)
    except (JobError, CellError) as exc:  # a step failed: its logs are in the run directory (any other error is the CLI's to report)
        print(f"splc pipeline: {exc} (run directory {out})")
        return 1
    finally:
        executor.close()
    if args.json:
        print_json(results)
    else:
        print((out / "results.md").read_text())
        print(f"run directory: {out}")
    return 0
