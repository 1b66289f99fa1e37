"""Helpers shared by the subcommands."""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from contracts.errors import SplcError
from splc_domain.crowd.config import DEFAULT_PROFILE, PROFILES


MCAP_MAGIC = b"\x89MCAP0\r\n"

WORLDS = tuple(PROFILES)
"""The world profiles a command's ``--world`` takes."""
DEFAULT_WORLD = DEFAULT_PROFILE
"""``--world``'s default."""


class InputError(SplcError, ValueError):
    """A file or directory named on the command line cannot be used; the message names it."""


def parse_sets(items: list[str] | None) -> dict[str, dict[str, Any]]:
    """``--set recorder.out_dir=/tmp/x`` -> {"recorder": {"out_dir": "/tmp/x"}}."""
    out: dict[str, dict[str, Any]] = {}
    for item in items or []:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise InputError(f"--set {item!r}: expected SERVICE.KEY=VALUE")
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
    """``obj`` as one line of strict JSON (no NaN: see ``plain``)."""
    from services.report.tables import plain

    print(json.dumps(plain(obj), indent=None, sort_keys=True, allow_nan=False))


def print_job_result(outputs: Mapping[str, str], metrics: Mapping[str, float], as_json: bool) -> None:
    """A job command's result (its JobFinished): one JSON object, or a line per output and per figure."""
    if as_json:
        print_json({"outputs": dict(outputs), "metrics": dict(metrics)})
        return
    for k, v in outputs.items():
        print(f"{k}: {v}")
    for k, v in sorted(metrics.items()):
        print(f"  {k:<34} {v:g}")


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


def mcap_inputs(paths: list[Path]) -> list[Path]:
    """The MCAP files that ``paths`` name (files, or directories of ``*.mcap``), each checked to be MCAP."""
    files: list[Path] = []
    for p in paths:
        if p.is_dir():
            found = sorted(p.glob("*.mcap"))
            if not found:
                raise InputError(f"{p}: a directory with no .mcap file")
            files += found
        elif not p.exists():
            raise InputError(f"{p}: no such file")
        else:
            files.append(p)
    for f in files:
        with open(f, "rb") as fh:
            if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise InputError(f"{f}: not an MCAP file")
    return files


def damaged_recordings(files: list[Path]) -> list[Path]:
    """The files among ``files`` whose end the mcap reader cannot find (cut, or left by a killed recorder)."""
    from mcap.reader import make_reader

    bad = []
    for f in files:
        try:
            with open(f, "rb") as fh:
                if make_reader(fh).get_summary() is None:
                    bad.append(f)
        except Exception:  # the mcap package raises several kinds for a torn file
            bad.append(f)
    return bad


def fresh_output(out: Path, inputs: list[Path]) -> Path:
    """``out`` if it can be written without touching anything the user has: it must not exist, nor be an input."""
    resolved = {p.resolve() for p in inputs}
    if out.resolve() in resolved:
        raise InputError(f"-o {out}: is one of the inputs")
    if out.exists() or out.is_symlink():
        raise InputError(f"-o {out}: exists; name a new path (nothing is overwritten)")
    return out
