"""``splc label DATASET --method {splc,hpr} --queries N --out DIR``."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import InputError, add_json_flag, print_json


def add_label_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", type=Path, help="dataset directory (or a collect --out directory)")
    p.add_argument("--method", choices=("splc", "hpr", "human"), default="splc",
                   help="splc: social preference criteria; hpr: simulated human-style annotator; human: --human-labels file")
    p.add_argument("--queries", type=int, default=2000, help="labelled queries (the paper: 2000)")
    p.add_argument("--out", type=Path, help="output directory (default runs/label/<method>__<time>)")
    p.add_argument("--sampling", choices=("reference", "uniform"), default="reference", help="pair sampling scheme")
    p.add_argument("--rules", choices=("paper", "reference"), default="paper", help="SPLC rule set")
    p.add_argument("--length", type=int, default=15, help="segment length L")
    p.add_argument("--seed", type=int, default=0, help="pair sampling seed (same seed: same pairs for every method)")
    p.add_argument("--human-labels", type=Path, help="JSON lines {start0, start1, label} for --method human, or a splc label-ui --out directory")
    add_json_flag(p)


def run_label(args: argparse.Namespace) -> int:
    from services.cli.cmd_dataset import resolve_dataset
    from services.cli.common import default_run_dir
    from services.jobs.runner import JobError
    from services.jobs.label import label

    dataset = resolve_dataset(args.dataset)
    if not (dataset / "meta.json").exists():
        raise InputError(f"{args.dataset} is not a dataset")
    out = args.out or default_run_dir("label", args.method)
    opts = {"sampling": args.sampling, "rules": args.rules, "length": args.length, "seed": args.seed}
    if args.human_labels:
        from adapters.dataset_store import load
        from services.labeller.service import read_human_labels

        data = load(dataset)  # a file of another dataset's labels is refused here, in one line, before any process starts
        read_human_labels(args.human_labels, data.id, data.transitions, args.length)
        opts["human_labels"] = str(args.human_labels.resolve())
    try:
        info = label(dataset, args.method, args.queries, out, bus_config=args.bus_config, **opts)
    except JobError as exc:
        print(f"splc label: {exc} (logs in {out / 'run' / 'logs'})")
        return 1
    if args.json:
        print_json(info)
    else:
        print(f"{info['queries_recorded']} {args.method} queries in {out}; statistics:")
        for k, v in sorted(info["stats"].items()):
            print(f"  {k:<22} {v:g}")
    return 0
