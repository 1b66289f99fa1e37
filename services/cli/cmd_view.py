"""``splc view [--robot NAME] [--port 8765]``: a live Foxglove view of the bus (the view service, in this process)."""
from __future__ import annotations

import argparse

_FORWARDED = ("robot", "port", "host", "robot_radius")
"""Flags passed on to the view service as given; a flag left out keeps ViewConfig's default, declared there only."""


def add_view_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", help="robot namespace to show (splc/<robot>/...; default sim0)")
    p.add_argument("--port", type=int, help="Foxglove WebSocket port (default 8765, Foxglove's; 0: any free one)")
    p.add_argument("--host", help="address to listen on (default loopback; another needs --allow-remote)")
    p.add_argument("--allow-remote", action="store_true", help="allow a --host beyond loopback (the view has no authentication)")
    p.add_argument("--robot-radius", type=float, help="footprint radius drawn for the robot, m (default: the simulator's robot)")


def run_view(args: argparse.Namespace) -> int:
    from services.runtime import service_main
    from services.view.service import ViewService

    # the bus: service_main reads SPLC_HUB as every service does
    argv = [item for name in _FORWARDED if getattr(args, name) is not None
            for item in ("--" + name.replace("_", "-"), str(getattr(args, name)))]
    return service_main(ViewService, [*argv, *(["--allow-remote", "true"] if args.allow_remote else [])])
