"""``splc bench bus|sim|tracker|watchdog|latency|reward|train|faults``."""
from __future__ import annotations

import argparse

from services.cli.common import add_json_flag, print_json

TARGETS = ("bus", "sim", "tracker", "watchdog", "latency", "reward", "train", "faults")


def add_bench_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("target", choices=TARGETS, help="what to measure")
    p.add_argument("--quick", action="store_true", help="smaller counts (CI smoke)")
    p.add_argument("--batch-size", type=int, default=256, help="sim: worlds per batch")
    p.add_argument("--collect", type=int, default=0, metavar="N", help="sim: also time collecting N transitions through bus and recorder")
    p.add_argument("--duration", type=float, default=60.0, metavar="S",
                   help="latency: seconds of scans per mapping (--quick: 8)")
    p.add_argument("--view", action="store_true", help="latency: also with splc view and a Foxglove client attached")
    add_json_flag(p)


def run_bench(args: argparse.Namespace) -> int:
    if args.target == "bus":
        from services.bench.bus_bench import run

        result = run(quick=args.quick)
    elif args.target == "watchdog":
        from services.bench.watchdog_bench import run as run_watchdog

        result = run_watchdog(trials=10 if args.quick else 100, quick=args.quick)
    elif args.target == "latency":
        from services.bench.latency_bench import run as run_latency

        result = run_latency(duration_s=args.duration, quick=args.quick, view=args.view)
    elif args.target == "reward":
        from services.bench.reward_bench import run as run_reward

        result = run_reward(quick=args.quick)
    elif args.target == "train":
        from services.bench.train_bench import run as run_train

        result = run_train(args.bus_config, quick=args.quick)
    elif args.target == "tracker":
        from services.bench.tracker_bench import run as run_tracker

        result = run_tracker(quick=args.quick)
    elif args.target == "faults":
        from services.bench.faults_bench import run as run_faults

        result = run_faults(quick=args.quick)
    elif args.target == "sim":
        from services.bench.sim_bench import run as run_sim

        result = run_sim(args.bus_config, quick=args.quick, batch_size=args.batch_size, collect=args.collect)
    if args.json:
        print_json(result)
    else:
        print_figures(result)
    return 0


def print_figures(result: dict[str, object], prefix: str = "") -> None:
    """One figure a line; nested entries (``roofline``) as ``roofline.gflop_per_step``, text and lists as they are."""
    for k, v in result.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            print_figures(v, f"{name}.")
        elif isinstance(v, float):
            print(f"{name:<32} {v:,.2f}")
        else:
            print(f"{name:<32} {v}")
