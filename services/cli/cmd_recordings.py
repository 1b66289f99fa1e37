"""``splc recover FILE``."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import add_json_flag, print_json


def add_recover_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=Path, help="MCAP file left behind by a killed recorder")
    p.add_argument("-o", "--output", type=Path, help="output file (default FILE.recovered.mcap)")
    add_json_flag(p)


def run_recover(args: argparse.Namespace) -> int:
    from adapters.recording import recover

    if not args.file.exists():
        print(f"splc recover: {args.file} does not exist")
        return 2
    report = recover(args.file, args.output)
    if args.json:
        print_json(report.as_dict())
    else:
        state = "file was complete" if report.complete else f"stopped at damage: {report.error}"
        print(f"recovered {report.messages} messages on {report.channels} channels into {report.output} ({state})")
    return 0
