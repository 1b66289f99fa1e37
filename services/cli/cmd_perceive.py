"""``splc perceive --dataset D --out O``: the leg tracker's view of every transition (a perceive process)."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import add_json_flag, print_job_result
from services.cli.config_flags import ConfigFlags
from services.perceive.service import PerceiveConfig

PERCEIVE_FLAGS = ConfigFlags(PerceiveConfig, required=("dataset",))


def add_perceive_arguments(p: argparse.ArgumentParser) -> None:
    PERCEIVE_FLAGS.add(p)
    p.add_argument("--out", type=Path, required=True,
                   help="dataset directory with the tracker's view (shares the arrays by hard links; may be --dataset)")
    add_json_flag(p)


def run_perceive(args: argparse.Namespace) -> int:
    from services.cli.cmd_dataset import with_dataset_resolved
    from services.jobs.learning import perceive
    from services.jobs.runner import JobError

    cfg = PERCEIVE_FLAGS.build(with_dataset_resolved(PERCEIVE_FLAGS.given(args)))  # ConfigError: one line from main
    try:
        msg = perceive(cfg, args.out, args.bus_config)
    except JobError as exc:
        print(f"splc perceive: {exc}")
        return 1
    print_job_result(msg.outputs, msg.metrics, args.json)
    return 0
