"""``splc recover FILE``."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import InputError, add_json_flag, fresh_output, mcap_inputs, print_json


def add_recover_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=Path, help="MCAP file left behind by a killed recorder")
    p.add_argument("-o", "--output", type=Path, help="output file (default FILE.recovered.mcap)")
    add_json_flag(p)


def run_recover(args: argparse.Namespace) -> int:
    from adapters.recording import recover

    if args.file.is_dir():
        raise InputError(f"{args.file}: a directory; name one MCAP file")
    source = mcap_inputs([args.file])[0]  # missing or not MCAP (bad magic): refused before anything is written
    output = fresh_output(args.output or source.with_name(source.stem + ".recovered.mcap"), [source])
    report = recover(source, output)
    if args.json:
        print_json(report.as_dict())
    else:
        state = "file was complete" if report.complete else f"stopped at damage: {report.error}"
        print(f"recovered {report.messages} messages on {report.channels} channels into {report.output} ({state})")
    return 0
