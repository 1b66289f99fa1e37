"""``splc render DATASET --episode K -o FILE.png|FILE.gif``: draw an episode, or animate it."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from services.cli.common import add_json_flag, print_json

SUFFIXES = (".png", ".gif")


def add_render_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", type=Path, help="dataset directory, or a collect --out directory holding dataset/")
    p.add_argument("--episode", type=int, required=True, help="episode id to draw")
    p.add_argument("-o", "--out", type=Path, required=True, help="FILE.png (still, Fig. 4 style) or FILE.gif (animation)")
    p.add_argument("--title", help="title prefix (default 'episode K'); the outcome is appended")
    p.add_argument("--disc-every", type=float, default=1.0, help="PNG: seconds between drawn discs")
    p.add_argument("--mark-every", type=float, default=2.0, help="PNG: seconds between time marks")
    p.add_argument("--fps", type=float, help="GIF: frames per second (default 1/dt, real time)")
    p.add_argument("--trail", type=float, help="GIF: trail length in seconds (default the whole history)")
    add_json_flag(p)


def _fail(message: str) -> int:
    print(f"splc render: {message}", file=sys.stderr)
    return 2


def run_render(args: argparse.Namespace) -> int:
    suffix = args.out.suffix.lower()
    if suffix not in SUFFIXES:
        return _fail(f"-o {args.out}: unknown suffix {suffix or '(none)'!r}, expected .png or .gif")
    for name in ("disc_every", "mark_every", "fps", "trail"):
        value = getattr(args, name)
        if value is not None and value <= 0:
            return _fail(f"--{name.replace('_', '-')} must be > 0, got {value}")

    from adapters.dataset_store import dataset_root
    from services.report.figures import describe, load_track, render_episode_gif, render_episode_png

    dataset = dataset_root(args.dataset)
    try:
        track = load_track(dataset, args.episode)  # validates the episode before any drawing
        if suffix == ".png":
            render_episode_png(dataset, args.episode, args.out, title=args.title,
                               disc_every_s=args.disc_every, mark_every_s=args.mark_every)
        else:
            render_episode_gif(dataset, args.episode, args.out, args.fps, trail_s=args.trail, title=args.title)
    except (ValueError, FileNotFoundError) as exc:
        return _fail(str(exc))
    info = {**describe(track), "out": str(args.out), "dataset": str(dataset)}
    if args.json:
        print_json(info)
    else:
        print(f"wrote {args.out}: episode {track.episode}, {track.outcome_text()}, {track.steps} steps")
    return 0
