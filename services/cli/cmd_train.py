"""``splc train --algo {iql,cql,td3bc} --reward {env,hr,hpr,rpr,splc} --dataset D``."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import add_json_flag, print_json
from splc_domain.control.action_frame import ACTION_FRAMES


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", type=Path, required=True, help="dataset directory (relabelled for learned rewards)")
    p.add_argument("--algo", choices=("iql", "cql", "td3bc"), default="iql")
    p.add_argument("--reward", choices=("env", "hr", "hpr", "rpr", "splc"), default="splc", help="reward column")
    p.add_argument("--steps", type=int, default=100_000, help="gradient steps (the reference: 100,000)")
    p.add_argument("--encoder", choices=("attention", "deepsets", "mlp"), default="attention",
                   help="attention: the reference's; deepsets: per-pedestrian MLP, mean pooled (fast on a CPU); mlp: plain")
    p.add_argument("--action-frame", choices=ACTION_FRAMES, default="goal",
                   help="learn holonomic actions in the observation's goal frame (default) or the world frame (the reference)")
    p.add_argument("--reward-scale", type=float, default=1.0,
                   help="multiplies the reward inside each update (the pipeline uses 0.1 on z-scored learned rewards)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--world", choices=("reference", "paper"), default="reference", help="world profile (action space)")
    p.add_argument("--eval-every", type=int, default=0, help="periodic evaluation episodes through the simulator")
    p.add_argument("--eval-episodes", type=int, default=20, help="episodes per periodic evaluation (seeds 22000+, not the test cases)")
    p.add_argument("--keep-best", action="store_true",
                   help="keep the checkpoint of the best periodic evaluation as policy.pt (the last: policy_last.pt); needs --eval-every")
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    p.add_argument("--resume-every", type=int, default=5000,
                   help="steps between resume points in OUT/resume.pt (0: none); the same command again continues from the last one")
    p.add_argument("--out", type=Path, help="output directory (default runs/train/<reward>-<algo>__<time>)")
    add_json_flag(p)


def run_train(args: argparse.Namespace) -> int:
    from services.cli.cmd_dataset import resolve_dataset
    from services.cli.common import default_run_dir
    from services.jobs.runner import JobError
    from services.jobs.learning import train_policy

    out = args.out or default_run_dir("train", f"{args.reward}-{args.algo}")
    try:
        msg = train_policy(resolve_dataset(args.dataset), out, args.algo, args.reward, args.steps, args.eval_every,
                           args.world, encoder=args.encoder, seed=args.seed, device=args.device,
                           action_frame=args.action_frame, reward_scale=args.reward_scale,
                           eval_episodes=args.eval_episodes, keep_best=args.keep_best, threads=args.threads,
                           resume_every=args.resume_every, bus_config=args.bus_config)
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
