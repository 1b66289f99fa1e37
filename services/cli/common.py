"""Helpers shared by the subcommands."""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any


def parse_sets(items: list[str] | None) -> dict[str, dict[str, Any]]:
    """``--set recorder.out_dir=/tmp/x`` -> {"recorder": {"out_dir": "/tmp/x"}}."""
    out: dict[str, dict[str, Any]] = {}
    for item in items or []:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise SystemExit(f"--set {item!r}: expected SERVICE.KEY=VALUE")
        lhs, value = item.split("=", 1)
        service, key = lhs.split(".", 1)
        try:
            parsed: Any = json.loads(value)
        except json.JSONDecodeError:
            parsed = value
        out.setdefault(service, {})[key] = parsed
    return out


def default_run_dir(kind: str, name: str) -> Path:
    return Path("runs") / kind / f"{name}__{time.strftime('%Y%m%d-%H%M%S')}"


def print_json(obj: Any) -> None:
    print(json.dumps(obj, indent=None, sort_keys=True))


def add_json_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object")
