"""``splc label DATASET --method {splc,hpr} --queries N --out DIR``."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import InputError, add_json_flag, print_json
from services.cli.config_flags import ConfigFlags
from services.labeller.service import LabellerConfig

LABEL_FLAGS = ConfigFlags(LabellerConfig, excluded={
    "dataset": "DATASET, the positional argument (a dataset or a collect --out directory)",
    "human_labels": "--human-labels, read and checked against the dataset before any process starts",
    "require_recorder": "the job's recorder is always there first",
    "start_timeout_s": "the job's deploy profile sets it",
    "exit_when_done": "the job ends after its last query",
})
"""``splc label``'s flags: one per labeller setting, its default and help text the config's."""


def add_label_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", type=Path, help="dataset directory (or a collect --out directory)")
    LABEL_FLAGS.add(p)
    p.add_argument("--out", type=Path, help="output directory (default runs/label/<method>__<time>)")
    p.add_argument("--human-labels", type=Path, help="JSON lines {start0, start1, label} for --method human, or a splc label-ui --out directory")
    add_json_flag(p)


def run_label(args: argparse.Namespace) -> int:
    from adapters.dataset_store import dataset_root, is_dataset
    from services.cli.common import default_run_dir
    from services.jobs.runner import JobError
    from services.jobs.label import label

    dataset = dataset_root(args.dataset)
    if not is_dataset(dataset):
        raise InputError(f"{args.dataset} is not a dataset")
    given = LABEL_FLAGS.given(args)
    human = {"human_labels": str(args.human_labels.resolve())} if args.human_labels else {}
    cfg = LABEL_FLAGS.build({**given, **human, "dataset": str(dataset)})  # a bad value: ConfigError, one line naming the flag
    out = args.out or default_run_dir("label", cfg.method)
    opts = {k: getattr(cfg, k) for k in given if k not in ("method", "queries")}  # typed, as the config read them
    if args.human_labels:
        from adapters.dataset_store import load
        from services.labeller.service import read_human_labels

        data = load(dataset)  # a file of another dataset's labels is refused here, in one line, before any process starts
        read_human_labels(args.human_labels, data.id, data.transitions, cfg.length)
        opts.update(human)
    try:
        info = label(dataset, cfg.method, cfg.queries, out, bus_config=args.bus_config, **opts)
    except JobError as exc:
        print(f"splc label: {exc} (logs in {out / 'run' / 'logs'})")
        return 1
    if args.json:
        print_json(info)
    else:
        print(f"{info['queries_recorded']} {cfg.method} queries in {out}; statistics:")
        for k, v in sorted(info["stats"].items()):
            print(f"  {k:<22} {v:g}")
    return 0
