"""``splc view [--robot NAME] [--port 8765]``: a live Foxglove view of the bus (the view service, in this process)."""
from __future__ import annotations

import argparse


def add_view_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default="sim0", help="robot namespace to show (splc/<robot>/...)")
    p.add_argument("--port", type=int, default=8765, help="Foxglove WebSocket port (0: any free one)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (loopback unless --allow-remote)")
    p.add_argument("--allow-remote", action="store_true", help="allow a --host beyond loopback (the view has no authentication)")
    p.add_argument("--robot-radius", type=float, default=0.3, help="footprint radius drawn for the robot, m")


def run_view(args: argparse.Namespace) -> int:
    from services.runtime import service_main
    from services.view.service import ViewService

    # the bus: service_main reads SPLC_HUB as every service does
    argv = ["--robot", args.robot, "--port", str(args.port), "--host", args.host, "--robot-radius", str(args.robot_radius),
            "--allow-remote", "true" if args.allow_remote else "false"]
    return service_main(ViewService, argv)
