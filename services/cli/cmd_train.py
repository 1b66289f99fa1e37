"""``splc train --algo {iql,cql,td3bc} --reward {env,hr,hpr,rpr,splc} --dataset D``: the trainer's settings as flags."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import add_json_flag, print_json
from services.cli.config_flags import ConfigFlags, field_choices
from services.trainer.service import TrainerConfig

TRAIN_FLAGS = ConfigFlags(TrainerConfig, required=("dataset",), excluded={
    "kinematics": "follows --world (the action space of its robot)",
    "eval_profile": "follows --world",
    "eval_robot": "the job gives each run's evaluation simulator its own namespace",
})


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    TRAIN_FLAGS.add(p)
    p.add_argument("--world", choices=field_choices(TrainerConfig, "eval_profile"), default=TrainerConfig.eval_profile,
                   help="world profile: the robot's action space and the worlds of the periodic evaluations")
    p.add_argument("--out", type=Path, help="output directory (default runs/train/<reward>-<algo>__<time>)")
    add_json_flag(p)


def run_train(args: argparse.Namespace) -> int:
    from services.cli.cmd_dataset import with_dataset_resolved
    from services.cli.common import default_run_dir
    from services.jobs.learning import train_policy, trainer_world
    from services.jobs.runner import JobError

    cfg = TRAIN_FLAGS.build({**with_dataset_resolved(TRAIN_FLAGS.given(args)), **trainer_world(args.world)})  # ConfigError: one line
    out = args.out or default_run_dir("train", f"{cfg.reward}-{cfg.algo}")
    try:
        msg = train_policy(cfg, out, args.bus_config)
    except JobError as exc:
        print(f"splc train: {exc}")
        return 1
    result = {"outputs": dict(msg.outputs), "metrics": dict(msg.metrics)}
    if args.json:
        print_json(result)
    else:
        print(f"policy: {result['outputs'].get('policy')}")
        print(f"  {result['metrics'].get('steps_per_s', 0):.1f} steps/s, {result['metrics'].get('train_s', 0):.0f} s")
    return 0
