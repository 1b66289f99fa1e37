"""``splc up PROFILE``."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import InputError, default_run_dir, parse_sets


def add_up_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("profile", help="profile name in deploy/profiles (or a .toml path)")
    p.add_argument("--set", action="append", metavar="SERVICE.KEY=VALUE", help="override one service setting")
    p.add_argument("--run-dir", type=Path, help="where configs and logs go (default runs/up/<profile>__<time>)")
    p.add_argument("--record", type=Path, metavar="DIR",
                   help="also record splc/** into MCAP files in DIR (a recorder started first and stopped last)")


def run_up(args: argparse.Namespace) -> int:
    from services.launcher.launcher import Launcher
    from services.launcher.profile import load_profile, with_recorder

    profile = load_profile(args.profile, args.bus_config)  # a ProfileError is the CLI's to report
    if args.record:
        profile = with_recorder(profile, args.record.resolve())
    run_dir = args.run_dir or default_run_dir("up", profile.name)
    sets = parse_sets(args.set)
    unknown = sorted(set(sets) - {s.name for s in profile.services})
    if unknown:  # a typo would otherwise be ignored and the service run with its old setting
        raise InputError(f"--set {unknown[0]}.KEY: profile {profile.name} has no service {unknown[0]!r} "
                         f"(it has {', '.join(s.name for s in profile.services)})")
    launcher = Launcher(profile, run_dir, sets)
    launcher.say(f"profile {profile.name}: {profile.description or profile.path}; run dir {run_dir}")
    return launcher.run()
