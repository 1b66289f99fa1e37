"""``splc import rosbag2 DIR -o OUT.mcap``: a bag's /scan and /odom (e.g. from a TurtleBot 4) as a recording."""
from __future__ import annotations

import argparse
from pathlib import Path

from services.cli.common import InputError, add_json_flag, fresh_output, print_json


def add_import_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="format", metavar="FORMAT")
    sub.required = True
    r = sub.add_parser("rosbag2", help="LaserScan and Odometry of a rosbag2 bag as the robot's streams in an MCAP recording")
    r.add_argument("bag", type=Path, help="rosbag2 bag directory (with metadata.yaml)")
    r.add_argument("-o", "--out", type=Path, required=True, help="output MCAP recording (must not exist)")
    r.add_argument("--robot", default="sim0", help="robot namespace of the streams (splc/<robot>/scan, .../odom)")
    r.add_argument("--scan-topic", default="/scan", help="the bag's sensor_msgs/msg/LaserScan topic")
    r.add_argument("--odom-topic", default="/odom", help="the bag's nav_msgs/msg/Odometry topic")
    r.add_argument("--distro", choices=("jazzy", "humble"), default="jazzy", help="ROS 2 message definitions")
    add_json_flag(r)


def run_import(args: argparse.Namespace) -> int:
    if not (args.bag / "metadata.yaml").is_file():
        raise InputError(f"{args.bag}: not a rosbag2 bag (no metadata.yaml)")
    out = fresh_output(args.out, [args.bag])
    from adapters.turtlebot.rosbag2 import import_rosbag2

    try:
        info = import_rosbag2(args.bag, out, args.robot, args.scan_topic, args.odom_topic, args.distro)
    except Exception as exc:  # a bag rosbags cannot read, or without the topics: one line, and no half-written output
        out.unlink(missing_ok=True)
        raise InputError(str(exc)) from None
    if args.json:
        print_json(info)
    else:
        print(f"{sum(info['messages'].values())} messages to {out}: " + ", ".join(f"{k} {v}" for k, v in sorted(info["messages"].items())))
    return 0
