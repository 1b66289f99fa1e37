"""Helpers shared by the subcommands."""
from __future__ import annotations

import argparse
import json
import sys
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


class _OldSpelling(argparse.Action):
    def __init__(self, option_strings: list[str], dest: str, new: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, **kwargs)
        self.new = new

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        print(f"{parser.prog}: {option_string} is deprecated, use {self.new}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_old_spelling(p: argparse.ArgumentParser, old: str, new: argparse.Action) -> None:
    """Accept ``old`` for one release as the option ``new`` (same values), saying on stderr that it is deprecated.
    Hidden from --help, and with no default of its own, so that it leaves ``new``'s alone."""
    p.add_argument(old, dest=new.dest, choices=new.choices, action=_OldSpelling, new=new.option_strings[0],
                   default=argparse.SUPPRESS, help=argparse.SUPPRESS)
