"""The flags of the job commands (``splc train``, ``splc reward train``, ``splc reward relabel``), generated
from the config of the service each one runs: a setting has one default and one help text, its field's."""
from __future__ import annotations

import argparse
import dataclasses
import re
from collections.abc import Callable, Mapping
from typing import Any, Generic, TypeVar

from services.runtime.config import ConfigError, ServiceConfig, add_config_arguments, build_config, flag_values

C = TypeVar("C", bound=ServiceConfig)

JOB_SET: Mapping[str, str] = {
    "name": "the launcher names each process after its deploy profile entry",
    "robot": "the job picks the bus namespace (its own one per concurrent run)",
    "log_level": "the deploy profile's: the services' logs go to OUT/run/logs",
    "out_dir": "--out, whose default names the run (runs/<kind>/<what>__<time>)",
    "serve_after": "a command's job ends once its result is announced",
    "announce_timeout_s": "the command listens for the result before the service starts",
}
"""Fields every job command sets itself (JobConfig's and ServiceConfig's), with the reason."""


@dataclasses.dataclass(frozen=True)
class ConfigFlags(Generic[C]):
    """One flag per field of ``config`` but those the command sets (``JOB_SET`` and ``excluded``: field -> why),
    spelled ``--field-name`` unless ``renamed`` keeps an older spelling; bool fields are switches."""

    config: type[C]
    excluded: Mapping[str, str] = dataclasses.field(default_factory=dict)
    renamed: Mapping[str, str] = dataclasses.field(default_factory=dict)
    required: tuple[str, ...] = ()

    @property
    def skipped(self) -> dict[str, str]:
        fields = {f.name for f in dataclasses.fields(self.config)}  # JOB_SET's that this config has (a ServiceConfig lacks some)
        return {**{k: why for k, why in JOB_SET.items() if k in fields}, **self.excluded}

    def flag(self, name: str) -> str:
        return self.renamed.get(name, "--" + name.replace("_", "-"))

    def add(self, parser: argparse.ArgumentParser) -> None:
        add_config_arguments(parser, self.config, skip=self.skipped, flags=self.renamed, required=self.required,
                             switches=True, config_file=False)

    def given(self, args: argparse.Namespace) -> dict[str, Any]:
        """The settings given on the command line, by field name (the others keep the config's defaults)."""
        return flag_values(self.config, args)

    def build(self, values: Mapping[str, Any]) -> C:
        """The validated config; a bad value's message names the field and its flag."""
        fields = {f.name for f in dataclasses.fields(self.config)}
        try:
            return build_config(self.config, dict(values))
        except ConfigError as exc:
            named = with_flag(str(exc), lambda name: self.flag(name) if name in fields and name not in self.skipped else None)
            raise ConfigError(named) from None


def with_flag(message: str, flag_of: Callable[[str], str | None]) -> str:
    """A settings error "field: why" (or "field[item]: why") with the flag that sets the field, "field (--flag):
    why" ("field[item] (--flag item): why"), so that the user sees what they typed; other messages, and fields
    that ``flag_of`` gives no flag (None), as they are."""
    m = re.match(r"([a-z_]+)(?:\[(\w+)\])?: ", message)
    flag = flag_of(m.group(1)) if m else None
    if m is None or flag is None:
        return message
    item = f" {m.group(2)}" if m.group(2) else ""
    return f"{message[:m.end() - 2]} ({flag}{item}): {message[m.end():]}"


def field_choices(cls: type[ServiceConfig], name: str) -> tuple[Any, ...]:
    """The choices a field declares (``opt(..., choices=...)``), for a command's own flag that sets it."""
    return tuple(next(f for f in dataclasses.fields(cls) if f.name == name).metadata["choices"])
