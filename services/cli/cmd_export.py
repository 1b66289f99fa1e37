"""``splc export foxglove IN.mcap... -o OUT.mcap`` and ``splc export rosbag2 IN.mcap... -o DIR``."""
from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from services.cli.common import add_json_flag, fresh_output, mcap_inputs, print_json


def add_export_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="format", metavar="FORMAT")
    sub.required = True
    f = sub.add_parser("foxglove", help="an MCAP in Foxglove's schemas (the channels of splc view), for Foxglove's app")
    f.add_argument("inputs", type=Path, nargs="+", help="recordings: MCAP files or directories")
    f.add_argument("-o", "--out", type=Path, required=True, help="output MCAP file (must not exist)")
    f.add_argument("--episode", type=int, action="append", help="lockstep recordings: only this episode (repeatable)")
    f.add_argument("--robot-radius", type=float, help="footprint radius drawn for the robot, m (default: the simulator's robot)")
    add_json_flag(f)
    r = sub.add_parser("rosbag2", help="a rosbag2 bag (MCAP storage, CDR) of the robot path, for ros2 bag info/play")
    r.add_argument("inputs", type=Path, nargs="+", help="recordings: MCAP files or directories")
    r.add_argument("-o", "--out", type=Path, required=True, help="output bag directory (must not exist)")
    r.add_argument("--distro", choices=("jazzy", "humble"), default="jazzy", help="ROS 2 message definitions")
    add_json_flag(r)


def run_export(args: argparse.Namespace) -> int:
    inputs = mcap_inputs(args.inputs)
    out = fresh_output(args.out, inputs)
    try:
        if args.format == "foxglove":
            from adapters.foxglove.export import export_foxglove

            radius = {"robot_radius": args.robot_radius} if args.robot_radius is not None else {}
            info = export_foxglove(inputs, out, set(args.episode) if args.episode else None, **radius)
        else:
            from adapters.turtlebot.rosbag2 import export_rosbag2

            info = export_rosbag2(inputs, out, args.distro)
    except BaseException:  # a damaged input, Ctrl-C: leave no half-written output behind (it did not exist before)
        shutil.rmtree(out) if out.is_dir() else out.unlink(missing_ok=True)
        raise
    if args.json:
        print_json(info)
    else:
        total = sum(info["messages"].values())
        print(f"{total} messages to {out}: " + ", ".join(f"{k} {v}" for k, v in sorted(info["messages"].items())))
        if info["skipped"]:
            print("not exported (no counterpart): " + ", ".join(f"{k} {v}" for k, v in sorted(info["skipped"].items())))
    return 0
