"""``splc progress DIR``: what a run directory (``splc pipeline`` / ``splc compare --out``) has finished and how far
its unfinished trainings are, read from the directory alone (the run may be stopped or under way)."""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from services.cli.common import add_json_flag, print_json


def add_progress_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", type=Path, help="a run directory (splc pipeline --out, splc compare --out)")
    add_json_flag(p)


def run_progress(args: argparse.Namespace) -> int:
    from services.jobs.progress import progress_markdown, run_progress as read

    progress = read(args.run_dir)
    if args.json:  # a figure that is not a number (a step without its time, a rate before step 1) is null
        print_json({**progress, "under_way": [dataclasses.asdict(u) | {"steps_per_s": u.steps_per_s, "remaining_s": u.remaining_s}
                                              for u in progress["under_way"]],
                    "started": [dataclasses.asdict(t) for t in progress["started"]]})
    else:
        print(progress_markdown(progress), end="")
    return 0
