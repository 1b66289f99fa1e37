"""``splc pipeline [--size quick|paper] [--out DIR]``: the users' main job."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import DEFAULT_WORLD, WORLDS, add_json_flag, add_old_spelling, print_json
from services.cli.executor_flags import add_executor_arguments, make_executor


def add_pipeline_arguments(p: argparse.ArgumentParser) -> None:
    from services.jobs.sizes import METHOD_LABELS, PIPELINE_PERCEPTION, SIZES
    from services.trainer.service import ALGOS, PERCEPTIONS

    paper = SIZES["paper"]
    size = p.add_argument("--size", choices=tuple(SIZES), default="quick",
                          help=f"quick: fits 20 min on 2 cores; paper: {paper.transitions:,} transitions, {paper.queries:,} "
                               f"queries, {paper.reward_steps:,} reward and {paper.rl_steps:,} RL steps")
    add_old_spelling(p, "--profile", size)  # deprecated: PROFILE names deploy profiles (splc up)
    p.add_argument("--out", type=Path, help="run directory (default runs/pipeline/<size>__<time>)")
    p.add_argument("--world", choices=WORLDS, default=DEFAULT_WORLD, help="world profile")
    p.add_argument("--algo", choices=ALGOS, default="iql", help="offline RL algorithm")
    # every reward but human, whose labels (splc label-ui) only splc compare --human-labels takes
    p.add_argument("--method", choices=("splc", "hr", *(m for m in METHOD_LABELS if m not in ("splc", "human"))),
                   default="splc", help="reward")
    p.add_argument("--seed", type=int, default=0, help="seed of labels, reward and policy")
    p.add_argument("--device", default="cpu", help="torch device of the reward model and the policy (cpu, cuda)")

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
