"""``splc replay FILE``: republish recorded messages with their original keys and QoS."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from adapters.bus.config import add_bus_arguments


def add_replay_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", type=Path, nargs="+", help="MCAP files or directories")
    p.add_argument("--speed", type=float, default=1.0, help="time scale: 1 real time, 10 ten times faster, 0 as fast as possible")
    p.add_argument("--keys", action="append", help="only these keys (repeatable)")
    p.add_argument("--wait-subscribers", type=float, default=2.0, help="seconds to wait for a subscriber per key")
    add_bus_arguments(p)


def run_replay(args: argparse.Namespace) -> int:
    from adapters.bus import Bus, bus_config_from_args
    from services.jobs.replay import replay

    from mcap.exceptions import McapError

    from services.cli.common import InputError, damaged_recordings, mcap_inputs

    if args.speed < 0:
        print("splc replay: --speed must be >= 0", file=sys.stderr)
        return 2
    files = mcap_inputs(args.files)
    try:
        with Bus.open(bus_config_from_args(args, args.bus_config)) as bus:
            n = replay(bus, files, args.speed, args.keys, args.wait_subscribers)
    except McapError as exc:
        bad = damaged_recordings(files) or files
        raise InputError(f"{bad[0]}: damaged ({type(exc).__name__}); salvage it with splc recover {bad[0]}") from None
    print(f"replayed {n} messages")
    return 0
