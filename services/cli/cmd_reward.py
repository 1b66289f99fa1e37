"""``splc reward train ...`` and ``splc reward relabel ...``."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import add_json_flag, print_json


def add_reward_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION")
    sub.required = True
    t = sub.add_parser("train", help="learn a reward model from a preference dataset (a reward_learner process)")
    t.add_argument("--labels", type=Path, required=True, help="preference dataset (splc label --out)")
    t.add_argument("--method", choices=("splc", "hpr", "rpr"), default="splc",
                   help="splc: Preference Transformer; hpr: MLP ensemble; rpr: MLP with mixup (MCP)")
    t.add_argument("--dataset", type=Path, help="the offline dataset the labels index: for the collision-vs-goal AUC "
                   "and for goal-frame actions")
    t.add_argument("--steps", type=int, default=10_000, help="gradient steps (Table II: 10,000)")
    t.add_argument("--ensemble", type=int, default=1, help="ensemble members")
    t.add_argument("--batch-size", type=int, default=256, help="query pairs per gradient step (Table II: 256; the reference code: 64)")
    t.add_argument("--validation-fraction", type=float, default=0.0,
                   help="share of the training queries that picks the best logged state (0: keep the last)")
    t.add_argument("--patience", type=int, default=0,
                   help="with --validation-fraction: stop after this many log steps (100 steps each) without a better "
                        "validation score; --steps stays the cap (0: train all steps)")
    t.add_argument("--permute-peds", action="store_true", help="augment: shuffle each segment's pedestrian rows")
    t.add_argument("--action-frame", choices=("world", "goal"), default="world",
                   help="actions the model reads: as stored (world) or in the observation's goal frame (goal, needs "
                        "--dataset). Relabelling converts the same way")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--device", default="cpu")
    t.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    t.add_argument("--out", type=Path, help="output directory (default runs/reward/<method>__<time>)")
    add_json_flag(t)
    r = sub.add_parser("relabel", help="give every transition a reward column (a relabel process)")
    r.add_argument("--dataset", type=Path, required=True, help="dataset directory")
    r.add_argument("--model", type=Path, help="reward_model.pt (omit with --column hr)")
    r.add_argument("--column", default="splc", help="column name: splc, hpr, rpr, or hr for the handcrafted reward")
    r.add_argument("--window", choices=("sliding", "episode"), default="sliding",
                   help="sliding: L-step window ending at t (Preference Transformer); episode: whole episodes (reference code)")
    r.add_argument("--normalise", choices=("none", "minmax", "zscore", "traj_range"), default="none")
    r.add_argument("--out", type=Path, required=True, help="relabelled dataset directory (shares the arrays by hard links)")
    add_json_flag(r)


def run_reward(args: argparse.Namespace) -> int:
    from services.cli.cmd_dataset import resolve_dataset
    from services.cli.common import default_run_dir
    from services.jobs.runner import JobError
    from services.jobs.learning import relabel, train_reward

    try:
        if args.action == "train":
            out = args.out or default_run_dir("reward", args.method)
            dataset = resolve_dataset(args.dataset) if args.dataset else None
            msg = train_reward(args.labels, out, args.method, dataset, steps=args.steps, ensemble=args.ensemble,
                               batch_size=args.batch_size, seed=args.seed, device=args.device, threads=args.threads,
                               validation_fraction=args.validation_fraction, permute_peds=args.permute_peds,
                               action_frame=args.action_frame, patience=args.patience, bus_config=args.bus_config)
        else:
            if args.column != "hr" and args.model is None:
                print("splc reward relabel: --model is needed unless --column hr")
                return 2
            msg = relabel(resolve_dataset(args.dataset), args.out, args.column, args.model, window=args.window,
                          normalise=args.normalise, bus_config=args.bus_config)
    except JobError as exc:
        print(f"splc reward {args.action}: {exc}")
        return 1
    result = {"outputs": dict(msg.outputs), "metrics": dict(msg.metrics)}
    if args.json:
        print_json(result)
    else:
        for k, v in result["outputs"].items():
            print(f"{k}: {v}")
        for k, v in sorted(result["metrics"].items()):
            print(f"  {k:<32} {v:g}")
    return 0
