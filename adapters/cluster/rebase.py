"""Paths in a cell's arguments and results, moved from one machine's directories to another's.

A cell is described on the driver with the driver's paths (its run directory, a label file named on
the command line); on a node the same files sit under the cell's working directory. ``rebase``
rewrites every path-like value under a mapped prefix, inside dicts, lists, tuples and config
dataclasses, and leaves everything else alone.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


def _move(text: str, mapping: Mapping[str, str]) -> str:
    # The longest prefix wins (a run directory and a folder inside it may both be mapped), and only on a
    # path boundary: /runs/a never rewrites /runs/ab.
    for old in sorted(mapping, key=len, reverse=True):
        if text == old:
            return mapping[old]
        if text.startswith(old.rstrip("/") + "/"):
            return mapping[old] + text[len(old.rstrip("/")):]
    return text


def rebase(value: T, mapping: Mapping[str, str]) -> T:
    """``value`` with every path (``str`` or ``Path``) under a key of ``mapping`` moved under its value."""
    if not mapping:
        return value
    if isinstance(value, str):
        return _move(value, mapping)  # type: ignore[return-value]
    if isinstance(value, Path):
        return type(value)(_move(str(value), mapping))  # type: ignore[return-value]
    if isinstance(value, dict):
        return {k: rebase(v, mapping) for k, v in value.items()}  # type: ignore[return-value]
    if isinstance(value, list):
        return [rebase(v, mapping) for v in value]  # type: ignore[return-value]
    if isinstance(value, tuple):
        return tuple(rebase(v, mapping) for v in value)  # type: ignore[return-value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        changes = {}
        for f in dataclasses.fields(value):
            if not f.init:
                continue
            old = getattr(value, f.name)
            new = rebase(old, mapping)
            if new is not old and new != old:
                changes[f.name] = new
        return dataclasses.replace(value, **changes) if changes else value  # type: ignore[return-value]
    return value
