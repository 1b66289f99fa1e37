"""``splc evaluate POLICY --episodes N --json``."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import DEFAULT_WORLD, WORLDS, InputError, add_json_flag, add_old_spelling, print_json
from splc_domain.crowd.seeds import TEST_SEED_OFFSET, TEST_SIZE


def add_evaluate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("policy", help="policy checkpoint (.pt), or behaviour (the dataset's noisy ORCA) or orca")
    p.add_argument("--episodes", type=int, default=TEST_SIZE, help=f"test episodes, seeds {TEST_SEED_OFFSET}+k (the paper: 500)")
    world = p.add_argument("--world", choices=WORLDS, default=DEFAULT_WORLD, help="world profile")
    add_old_spelling(p, "--profile", world)  # deprecated: PROFILE names deploy profiles (splc up)
    p.add_argument("--worlds", type=int, default=TEST_SIZE, help="worlds stepped in parallel")
    p.add_argument("--label", default="", help="method name in the results")
    p.add_argument("--out", type=Path, help="results directory (default runs/eval/<label>__<time>)")
    p.add_argument("--device", default="cpu", help="torch device of a learned policy")
    from services.evaluator.service import PERCEPTIONS

    p.add_argument("--perception", choices=PERCEPTIONS, default="truth",
                   help="what the policy sees: truth (the simulator's pedestrians), tracker (leg-tracker tracks from simulated "
                        "LiDAR scans, as on the robot; needs a checkpoint policy), or that path's controls: true-tracks "
                        "(every true pedestrian as a track) and visible-tracks (the true pedestrians the scan sees)")
    p.add_argument("--lidar-noise", type=float, metavar="M", help="LiDAR range noise std, m (the simulator's default: 0.01)")
    p.add_argument("--lidar-dropout", type=float, metavar="P", help="share of LiDAR beams that return nothing (default 0)")
    add_json_flag(p)


def run_evaluate(args: argparse.Namespace) -> int:
    from services.cli.common import default_run_dir
    from services.jobs.evaluate import evaluate
    from services.report import results_markdown
    from services.jobs.runner import JobError

    if args.perception != "truth" and args.policy in ("behaviour", "orca"):
        raise InputError(f"--perception {args.perception} needs a checkpoint policy ({args.policy} reads the full state)")
    out = args.out or default_run_dir("eval", args.label or Path(args.policy).stem)
    try:
        result = evaluate(args.policy, out, args.episodes, args.world, args.worlds, args.label, device=args.device,
                          perception=args.perception, lidar=_lidar(args), bus_config=args.bus_config)
    except JobError as exc:
        print(f"splc evaluate: {exc} (logs in {out / 'run' / 'logs'})")
        return 1
    if args.json:
        print_json({k: v for k, v in result.items() if k != "out"})  # results.json as written: --out names the directory
    else:
        print(results_markdown([result]), end="")
    return 0


def _lidar(args: argparse.Namespace) -> dict[str, float]:
    """The simulator's sensor settings the flags give (the simulator's own defaults for the others)."""
    given = {"lidar_noise_m": args.lidar_noise, "lidar_dropout": args.lidar_dropout}
    return {k: v for k, v in given.items() if v is not None}
