"""Typed service configs: a dataclass with a docstring per field.

Values come from the dataclass defaults, then a profile file (``--config``,
TOML or JSON), then command-line flags. Everything is validated at start and a
bad value fails fast with a message naming the field.
"""
from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import textwrap
import tomllib
import types
import typing
from functools import cache
from pathlib import Path
from typing import Any, TypeVar, get_args, get_origin, get_type_hints

from splc_errors import SplcError

C = TypeVar("C", bound="ServiceConfig")


class ConfigError(SplcError, ValueError):
    """A configuration value is invalid; the message starts with the field's name."""


def opt(default: Any, *, ge: float | None = None, gt: float | None = None, le: float | None = None,
        lt: float | None = None, choices: tuple[Any, ...] | None = None) -> Any:
    """A config field with bounds checked at start."""
    meta = {k: v for k, v in dict(ge=ge, gt=gt, le=le, lt=lt, choices=choices).items() if v is not None}
    if isinstance(default, (list, dict, set)):
        raise TypeError("use tuples for sequence defaults so configs stay immutable")
    return dataclasses.field(default=default, metadata=meta)


@dataclasses.dataclass(frozen=True)
class ServiceConfig:
    """Settings every service has."""

    name: str = ""
    """Instance name on the bus (health token, status queries); defaults to the service kind."""
    robot: str = "sim0"
    """Robot or world group whose streams this service uses (the <robot> chunk of keys)."""
    log_level: str = opt("info", choices=("debug", "info", "warning", "error"))
    """Log verbosity."""

    def validate(self) -> None:
        """Cross-field checks; subclasses extend and raise ConfigError naming the field."""


@cache
def field_docs(cls: type) -> dict[str, str]:
    """Docstrings written under each field (read from the source, like tyro does)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError, SyntaxError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, nxt in zip(body, body[1:]):
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                    docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def _coerce(cls: type, name: str, hint: Any, value: Any) -> Any:
    origin, args = get_origin(hint), get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        if value is None or value == "":
            return None
        return _coerce(cls, name, inner[0], value)
    try:
        if hint is bool:
            if isinstance(value, bool):
                return value
            if isinstance(value, str) and value.lower() in ("1", "true", "yes", "on"):
                return True
            if isinstance(value, str) and value.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError(f"expected true/false, got {value!r}")
        if hint is int:
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise ValueError(f"expected an integer, got {value!r}")
            return int(value)
        if hint is float:
            if isinstance(value, bool):
                raise ValueError(f"expected a number, got {value!r}")
            return float(value)
        if hint is str:
            if not isinstance(value, str):
                raise ValueError(f"expected a string, got {value!r}")
            return value
        if origin is tuple:
            item = args[0]
            if isinstance(value, str):
                value = [v for v in value.split(",") if v]
            if not isinstance(value, (list, tuple)):
                raise ValueError(f"expected a list, got {value!r}")
            return tuple(_coerce(cls, name, item, v) for v in value)
    except ValueError as exc:
        raise ConfigError(f"{name}: {exc}") from None
    raise ConfigError(f"{name}: unsupported config type {hint!r}")


def _check_bounds(f: dataclasses.Field[Any], value: Any) -> None:
    m = f.metadata
    if value is None:
        return
    if "choices" in m and value not in m["choices"]:
        raise ConfigError(f"{f.name}: {value!r} is not one of {list(m['choices'])}")
    for key, ok, word in (("ge", lambda v, b: v >= b, ">="), ("gt", lambda v, b: v > b, ">"),
                          ("le", lambda v, b: v <= b, "<="), ("lt", lambda v, b: v < b, "<")):
        if key in m and not ok(value, m[key]):
            raise ConfigError(f"{f.name}: must be {word} {m[key]}, got {value!r}")


def build_config(cls: type[C], values: dict[str, Any]) -> C:
    """Coerce, construct and validate; unknown keys are errors naming the key."""
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in values:
        if k not in fields:
            close = [n for n in fields if n.replace("_", "") == k.replace("_", "").replace("-", "")]
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise ConfigError(f"{k}: unknown setting for {cls.__name__}{hint}")
    kwargs = {k: _coerce(cls, k, hints[k], v) for k, v in values.items()}
    cfg = cls(**kwargs)
    for f in dataclasses.fields(cls):
        _check_bounds(f, getattr(cfg, f.name))
    cfg.validate()
    return cfg


def load_file(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"config: file {str(p)!r} does not exist")
    try:
        if p.suffix == ".json":
            data = json.loads(p.read_text())
        else:
            data = tomllib.loads(p.read_text())
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"config: cannot parse {p}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config: {p} must hold a table of settings")
    return data


def add_config_arguments(parser: argparse.ArgumentParser, cls: type[ServiceConfig]) -> None:
    """One ``--field-name`` flag per field, documented by the field's docstring."""
    docs = field_docs(cls)
    g = parser.add_argument_group(f"{cls.__name__} (also settable in the --config file)")
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else None
        extra = f" [default: {default!r}]"
        if "choices" in f.metadata:
            extra += f" one of {list(f.metadata['choices'])}"
        g.add_argument(flag, dest=f"cfg__{f.name}", default=None, metavar="VALUE", help=(docs.get(f.name, "") + extra).replace("%", "%%"))  # argparse formats help with %
    parser.add_argument("--config", metavar="FILE", help="profile file (TOML or JSON) with settings for this service")


def config_from_args(cls: type[C], args: argparse.Namespace) -> C:
    values: dict[str, Any] = dict(load_file(args.config)) if getattr(args, "config", None) else {}
    values.pop("bus", None)  # the bus table is read by the bus adapter
    for f in dataclasses.fields(cls):
        v = getattr(args, f"cfg__{f.name}", None)
        if v is not None:
            values[f.name] = v
    return build_config(cls, values)


def config_to_dict(cfg: ServiceConfig) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(cfg).items()}
