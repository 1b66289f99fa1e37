"""``splc collect --world {paper,reference} --transitions N --out DIR``."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from services.cli.common import DEFAULT_WORLD, WORLDS, InputError, add_json_flag, add_old_spelling, print_json
from splc_domain.crowd.behaviour import BEHAVIOUR_PRESETS


def _presets(key: str) -> str:
    return ", ".join(f"{world} {preset[key]:g}" for world, preset in BEHAVIOUR_PRESETS.items())


def add_collect_arguments(p: argparse.ArgumentParser) -> None:
    world = p.add_argument("--world", choices=WORLDS, default=DEFAULT_WORLD, help="world profile")
    add_old_spelling(p, "--profile", world)  # deprecated: PROFILE names deploy profiles (splc up)
    p.add_argument("--transitions", type=int, default=20_000, help="dataset size (the paper: 500000)")
    p.add_argument("--out", type=Path, help="directory for recordings/ and dataset/ (default runs/collect/<world>__<time>)")
    p.add_argument("--worlds", type=int, help="worlds stepped together (default: the simulator's worlds setting, python -m services.sim --help)")
    p.add_argument("--noise", type=float, help=f"behaviour policy action noise std (default: the world's, {_presets('noise_std')})")
    p.add_argument("--safety-space", type=float, help=f"behaviour policy ORCA safety space, m (default: the world's, {_presets('safety_space')})")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_json_flag(p)


def run_collect(args: argparse.Namespace) -> int:
    from services.cli.common import default_run_dir
    from services.cli.cmd_dataset import dataset_stats
    from services.jobs.collect import CollectError, collect

    if args.transitions < 1:
        raise InputError("--transitions must be >= 1")
    out = args.out or default_run_dir("collect", args.world)
    knobs = {k: v for k, v in (("noise_std", args.noise), ("safety_space", args.safety_space)) if v is not None}
    try:
        info = collect(args.world, args.transitions, out, args.worlds, behaviour=knobs, progress=not args.no_progress,
                       bus_config=args.bus_config)
    except CollectError as exc:
        print(f"splc collect: {exc} (logs in {out / 'run' / 'logs'})")
        return 1
    stats = dataset_stats(out)
    result = {**stats, "collect_wall_s": info["collect_wall_s"], "collect_lost": info["collect_lost"], "out": str(out)}
    if args.json:
        print_json(result)
    else:
        print(json.dumps(result, indent=2))
    return 0
