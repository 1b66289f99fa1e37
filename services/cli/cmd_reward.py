"""``splc reward train ...`` and ``splc reward relabel ...``."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import add_json_flag, print_job_result
from services.cli.config_flags import ConfigFlags
from services.relabel.service import RelabelConfig
from services.reward_learner.service import RewardLearnerConfig
from services.runtime import ConfigError

REWARD_FLAGS = ConfigFlags(RewardLearnerConfig, required=("labels",))
RELABEL_FLAGS = ConfigFlags(RelabelConfig, renamed={"reward_model": "--model"}, required=("dataset",))


def add_reward_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION")
    sub.required = True
    t = sub.add_parser("train", help="learn a reward model from a preference dataset (a reward_learner process)")
    REWARD_FLAGS.add(t)
    t.add_argument("--out", type=Path, help="output directory (default runs/reward/<method>__<time>)")
    add_json_flag(t)
    r = sub.add_parser("relabel", help="give every transition a reward column (a relabel process)")
    RELABEL_FLAGS.add(r)
    r.add_argument("--out", type=Path, required=True, help="relabelled dataset directory (shares the arrays by hard links)")
    add_json_flag(r)


def run_reward(args: argparse.Namespace) -> int:
    from services.cli.cmd_dataset import with_dataset_resolved
    from services.cli.common import default_run_dir
    from services.jobs.runner import JobError
    from services.jobs.learning import relabel, train_reward

    flags: ConfigFlags[RewardLearnerConfig] | ConfigFlags[RelabelConfig] = REWARD_FLAGS if args.action == "train" else RELABEL_FLAGS
    try:
        cfg = flags.build(with_dataset_resolved(flags.given(args)))
    except ConfigError as exc:
        print(f"splc reward {args.action}: {exc}")
        return 2
    try:
        if isinstance(cfg, RewardLearnerConfig):
            msg = train_reward(cfg, args.out or default_run_dir("reward", cfg.method), args.bus_config)
        else:
            msg = relabel(cfg, args.out, args.bus_config)
    except JobError as exc:
        print(f"splc reward {args.action}: {exc}")
        return 1
    print_job_result(msg.outputs, msg.metrics, args.json)
    return 0

