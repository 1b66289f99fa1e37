"""``splc bench bus``."""
from __future__ import annotations

import argparse

from services.cli.common import add_json_flag, print_json

TARGETS = ("bus",)


def add_bench_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("target", choices=TARGETS, help="what to measure")
    p.add_argument("--quick", action="store_true", help="a fifth of the message counts (CI smoke)")
    add_json_flag(p)


def run_bench(args: argparse.Namespace) -> int:
    if args.target == "bus":
        from services.bench.bus_bench import run

        result = run(quick=args.quick)
    if args.json:
        print_json(result)
    else:
        for k, v in result.items():
            print(f"{k:<22} {v:,.1f}")
    return 0
