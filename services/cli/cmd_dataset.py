"""``splc dataset build RECORDINGS -o DATASET`` and ``splc dataset stats DATASET``."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from services.cli.common import DEFAULT_WORLD, WORLDS, InputError, add_json_flag, damaged_recordings, mcap_inputs, print_json


def add_dataset_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION")
    sub.required = True
    b = sub.add_parser("build", help="turn recorded MCAP into an offline dataset")
    b.add_argument("recordings", type=Path, nargs="+", help="MCAP files or directories")
    b.add_argument("-o", "--out", type=Path, required=True, help="dataset directory to write")
    b.add_argument("--transitions", type=int, help="keep the first N transitions in episode order (default: all)")
    b.add_argument("--world", choices=WORLDS, default=DEFAULT_WORLD,
                   help="world profile the recordings were made in (its dt is the dataset's time step)")
    add_json_flag(b)
    s = sub.add_parser("stats", help="Table I figures of a dataset (or of a collection directory)")
    s.add_argument("dataset", type=Path, help="dataset directory, or a collect --out directory holding dataset/")
    add_json_flag(s)


def with_dataset_resolved(settings: dict[str, Any]) -> dict[str, Any]:
    """A job's settings whose ``dataset`` may name a collection (``splc collect --out``): then its dataset/."""
    from adapters.dataset_store import dataset_root

    given = settings.get("dataset")
    return {**settings, "dataset": str(dataset_root(given))} if given else settings


def dataset_stats(path: Path) -> dict[str, object]:
    from adapters.dataset_store import dataset_root, load
    from splc_domain.dataset import table_one

    data = load(dataset_root(path))
    t1 = table_one(data.arrays["outcome"], data.arrays["episode"], data.arrays["step"], data.dt)
    return {**t1.as_dict(), "capacity": t1.transitions, "profile": data.meta.get("profile", ""),
            "lost_messages": data.meta.get("lost_messages", 0)}


def run_dataset(args: argparse.Namespace) -> int:
    if args.action == "stats":
        stats = dataset_stats(args.dataset)
        if args.json:
            print_json(stats)
        else:
            print(f"transitions {stats['transitions']:,}  episodes {stats['episodes']:,} ({stats['finished']:,} finished)")
            print(f"success {stats['success']:.1%}  collision {stats['collision']:.1%}  timeout {stats['timeout']:.1%}  "
                  f"time {stats['nav_time_s']:.2f} s")
        return 0
    from mcap.exceptions import McapError

    from adapters.dataset_store import build
    from splc_domain.crowd import get_profile

    if args.transitions is not None and args.transitions < 1:
        raise InputError(f"--transitions must be at least 1, got {args.transitions}")
    files = mcap_inputs(args.recordings)
    if args.out.exists() and (not args.out.is_dir() or any(args.out.iterdir())):
        raise InputError(f"-o {args.out}: exists and is not empty; name a new directory (nothing is overwritten)")
    meta = {"profile": args.world, "dt": get_profile(args.world).dt, "sources": [str(p) for p in args.recordings]}
    try:
        info = build(files, args.out, args.transitions, meta)
    except McapError as exc:  # a cut or damaged file: say which, and how to salvage it
        bad = damaged_recordings(files) or files
        raise InputError(f"{bad[0]}: damaged ({type(exc).__name__}); salvage it with splc recover {bad[0]}") from None
    if args.json:
        print_json(info)
    else:
        print(f"wrote {args.out}: {args.transitions or info['recorded_transitions']} transitions from {info['messages']} messages")
    return 0
