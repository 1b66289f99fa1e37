"""``splc trial PROFILE --policy P --episodes N --json``: closed-loop episodes on the emulated robot."""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from services.cli.common import InputError, add_json_flag, default_run_dir, parse_sets, print_json
from splc_domain.crowd.seeds import TEST_SEED_OFFSET

REPORT = "trial.json"


def add_trial_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("profile", help="deploy profile with an emulator and a policy service (turtlebot-emulated)")
    p.add_argument("--policy", default="goal", help="goal (the built-in heuristic), a checkpoint (.pt) or artifact:<sha256>")
    p.add_argument("--episodes", type=int, default=10, help="episodes, one after the other, in real time")
    p.add_argument("--seed-start", type=int, default=TEST_SEED_OFFSET, help="episode k's crowd comes from seed SEED_START + k")
    p.add_argument("--set", action="append", metavar="SERVICE.KEY=VALUE",
                   help="override one service setting, as splc up (e.g. emulator.ros_mapping=bridge)")
    p.add_argument("--out", type=Path, help=f"directory for {REPORT}, logs and configs (default runs/trial/<profile>__<time>)")
    p.add_argument("--overwrite", action="store_true", help=f"replace an existing {REPORT} in --out")
    add_json_flag(p)


def policy_spec(policy: str) -> str:
    """The policy as the policy service takes it: a checkpoint path made absolute (the services run elsewhere)."""
    from services.policy.policies import parse_spec

    try:
        kind, value = parse_spec(policy)
    except ValueError as exc:
        raise InputError(f"--policy {policy}: {exc}") from None
    if kind != "path":
        return policy
    path = Path(value)
    if not path.is_file():
        raise InputError(f"--policy {policy}: no such file")
    return str(path.resolve())


def run_trial(args: argparse.Namespace) -> int:
    from services.jobs.runner import JobError
    from services.jobs.trial import TrialSpec, run_trial as trial

    policy = policy_spec(args.policy)
    out = args.out or default_run_dir("trial", Path(args.profile).stem)
    if (out / REPORT).exists() and not args.overwrite:
        raise InputError(f"--out {out}: holds a {REPORT} already (--overwrite replaces it)")
    spec = TrialSpec(args.profile, policy, args.episodes, args.seed_start, parse_sets(args.set))
    try:
        result = trial(spec, out, bus_config=args.bus_config)
    except JobError as exc:
        print(f"splc trial: {exc} (logs in {out / 'run' / 'logs'})")
        return 1
    (out / REPORT).write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    if args.json:
        print_json(result)
    else:
        print(summary(result, out / REPORT))
    return 0


def _num(v: Any, fmt: str = ".1f", unit: str = "") -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:{fmt}}{unit}"


def summary(r: dict[str, Any], where: Path) -> str:
    """A few lines for people; the figures as trial.json has them."""
    return "\n".join([
        f"{r['profile']}, policy {r['policy']}, {r['ros_mapping']} mapping: {r['episodes']} episodes from seed {r['seed_start']}",
        f"success {r['success_rate']:.1%}  collision {r['collision_rate']:.1%}  timeout {r['timeout_rate']:.1%}",
        f"time to goal {_num(r['mean_time_to_goal_s'], '.2f', ' s')} (successes); min separation "
        f"{_num(r['min_separation_m'], '.2f', ' m')} (mean of episodes)",
        f"scan -> /cmd_vel {_num(r['scan_to_cmd_ms_p50'])} / {_num(r['scan_to_cmd_ms_p99'])} ms (p50 / p99, "
        f"{r['scans_traced']} of {r['scans']} scans traced)",
        f"commands over the base's limits: {r['commands_over_limits']} of {r['commands']} "
        f"(and {r['commands_stepped_to_zero']} safety stops straight to zero, which the base brakes from at its limit)",
        f"report: {where}",
    ])
