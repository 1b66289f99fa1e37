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
from collections.abc import Collection, Mapping
from functools import cache
from pathlib import Path
from typing import Any, TypeVar, get_args, get_origin, get_type_hints

from contracts.errors import SplcError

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


def check_settings(cls: type[ServiceConfig], values: Mapping[str, Any]) -> None:
    """Each of ``values`` against its field of ``cls`` (type, bounds, choices), without building the config: a
    caller that sets a few fields checks them before it has the rest (``validate`` may need files not yet made)."""
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k, v in values.items():
        _check_bounds(fields[k], _coerce(cls, k, hints[k], v))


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


def add_config_arguments(parser: argparse.ArgumentParser, cls: type[ServiceConfig], *, skip: Collection[str] = (),
                         flags: Mapping[str, str] | None = None, required: Collection[str] = (),
                         switches: bool = False, config_file: bool = True) -> None:
    """One ``--field-name`` flag per field, documented by the field's docstring.

    A command that runs the service as a job generates its flags here too, so that each setting keeps the
    one default and the one help text of its field: ``skip`` names the fields the command sets itself,
    ``flags`` keeps an older spelling (field -> flag), ``required`` flags must be given, and with
    ``switches`` a bool field is a flag without a value that turns it on (``--keep-best``) instead of one
    taking true/false. Unset flags are None, so that they override neither the defaults nor the file.
    """
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted((set(skip) | set(flags or {}) | set(required)) - names)
    if unknown:
        raise TypeError(f"{cls.__name__} has no fields {unknown}")
    docs, hints = field_docs(cls), get_type_hints(cls)
    title = f"{cls.__name__} (also settable in the --config file)" if config_file else f"{cls.__name__} settings"
    g = parser.add_argument_group(title)
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        flag = (flags or {}).get(f.name, "--" + f.name.replace("_", "-"))
        switch = switches and hints[f.name] is bool
        kind = _switch(cls, f) if switch else {"metavar": _metavar(f)}
        g.add_argument(flag, dest=f"cfg__{f.name}", default=None, required=f.name in required,
                       help=_help(f, docs.get(f.name, ""), shows_default=not (switch or f.name in required)), **kind)
    if config_file:
        parser.add_argument("--config", metavar="FILE", help="profile file (TOML or JSON) with settings for this service")


def _switch(cls: type, f: dataclasses.Field[Any]) -> dict[str, Any]:
    if f.default is not False:  # a flag without a value can only turn a setting on
        raise TypeError(f"{cls.__name__}.{f.name}: a switch needs the default False, not {f.default!r}")
    return {"action": "store_const", "const": True}


def _metavar(f: dataclasses.Field[Any]) -> str:
    choices = f.metadata.get("choices")
    return "{" + ",".join(map(str, choices)) + "}" if choices and all(choices) else "VALUE"


def _help(f: dataclasses.Field[Any], doc: str, shows_default: bool) -> str:
    extra = f" [default: {f.default!r}]" if shows_default and f.default is not dataclasses.MISSING else ""
    if "choices" in f.metadata and _metavar(f) == "VALUE":  # otherwise the metavar shows them
        extra += f" one of {list(f.metadata['choices'])}"
    return (doc + extra).replace("%", "%%")  # argparse formats help with %


def flag_values(cls: type[ServiceConfig], args: argparse.Namespace) -> dict[str, Any]:
    """The settings given as flags (see :func:`add_config_arguments`), by field name."""
    given = ((f.name, getattr(args, f"cfg__{f.name}", None)) for f in dataclasses.fields(cls))
    return {name: v for name, v in given if v is not None}


def config_from_args(cls: type[C], args: argparse.Namespace) -> C:
    values: dict[str, Any] = dict(load_file(args.config)) if getattr(args, "config", None) else {}
    values.pop("bus", None)  # the bus table is read by the bus adapter
    return build_config(cls, {**values, **flag_values(cls, args)})


def config_to_dict(cfg: ServiceConfig) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(cfg).items()}
