"""Service configs: docstrings per field, coercion, fail-fast validation naming the field."""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import pytest

from services.runtime.config import (ConfigError, ServiceConfig, add_config_arguments, build_config, check_settings,
                                     config_from_args, field_docs, opt)

pytestmark = pytest.mark.unit


@dataclasses.dataclass(frozen=True)
class DemoConfig(ServiceConfig):
    rate_hz: float = opt(10.0, gt=0, le=100)
    """Publishing rate."""
    worlds: int = opt(4, ge=1)
    """How many worlds."""
    keys: tuple[str, ...] = ("a", "b")
    """Keys to use."""
    verbose: bool = False
    """Say more."""

    def validate(self) -> None:
        if self.worlds > 2 and not self.keys:
            raise ConfigError("keys: needed when worlds > 2")


def test_field_docs_come_from_the_source() -> None:
    docs = field_docs(DemoConfig)
    assert docs["rate_hz"] == "Publishing rate."
    assert docs["robot"].startswith("Robot or world group")


def test_coercion_from_strings() -> None:
    cfg = build_config(DemoConfig, {"rate_hz": "20", "worlds": "3", "keys": "x,y", "verbose": "true"})
    assert (cfg.rate_hz, cfg.worlds, cfg.keys, cfg.verbose) == (20.0, 3, ("x", "y"), True)


@pytest.mark.parametrize("values, field", [
    ({"rate_hz": 0}, "rate_hz"), ({"rate_hz": "fast"}, "rate_hz"), ({"worlds": 0}, "worlds"),
    ({"worlds": 2.5}, "worlds"), ({"verbose": "maybe"}, "verbose"), ({"log_level": "loud"}, "log_level"),
    ({"rate_hzz": 1}, "rate_hzz"), ({"keys": []}, "keys"),
])
def test_bad_values_fail_naming_the_field(values: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError) as info:
        build_config(DemoConfig, values)
    assert str(info.value).startswith(f"{field}:")


def test_file_then_cli_precedence(tmp_path: Path) -> None:
    f = tmp_path / "p.json"
    f.write_text(json.dumps({"rate_hz": 5, "worlds": 7, "bus": {"mode": "peer"}}))
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, DemoConfig)
    cfg = config_from_args(DemoConfig, parser.parse_args(["--config", str(f), "--worlds", "9"]))
    assert cfg.rate_hz == 5 and cfg.worlds == 9


def test_toml_profile_and_missing_file(tmp_path: Path) -> None:
    f = tmp_path / "p.toml"
    f.write_text('rate_hz = 2.5\nkeys = ["k"]\n')
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, DemoConfig)
    assert config_from_args(DemoConfig, parser.parse_args(["--config", str(f)])).keys == ("k",)
    with pytest.raises(ConfigError, match="does not exist"):
        config_from_args(DemoConfig, parser.parse_args(["--config", str(tmp_path / "nope.toml")]))


def test_a_commands_flags_skip_rename_require_and_switch() -> None:
    from services.runtime.config import flag_values

    parser = argparse.ArgumentParser()
    add_config_arguments(parser, DemoConfig, skip=("name", "robot", "log_level"), flags={"rate_hz": "--rate"},
                         required=("worlds",), switches=True, config_file=False)
    options = {s for a in parser._actions for s in a.option_strings}
    assert options == {"-h", "--help", "--rate", "--worlds", "--keys", "--verbose"}
    assert flag_values(DemoConfig, parser.parse_args(["--worlds", "3", "--verbose"])) == {"worlds": "3", "verbose": True}
    assert flag_values(DemoConfig, parser.parse_args(["--worlds", "3", "--rate", "2"])) == {"worlds": "3", "rate_hz": "2"}
    with pytest.raises(SystemExit):
        parser.parse_args([])  # --worlds is required
    with pytest.raises(TypeError, match="no fields"):
        add_config_arguments(argparse.ArgumentParser(), DemoConfig, skip=("rate",))


def test_a_switch_needs_a_false_default() -> None:
    @dataclasses.dataclass(frozen=True)
    class OnConfig(ServiceConfig):
        on: bool = True
        """On by default."""

    with pytest.raises(TypeError, match="switch"):
        add_config_arguments(argparse.ArgumentParser(), OnConfig, switches=True)
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, OnConfig)  # a service's flag takes true/false
    assert config_from_args(OnConfig, parser.parse_args(["--on", "false"])).on is False


def test_the_robot_path_services_start_with_the_fixed_mmap_threshold() -> None:
    from services.runtime.memory import MMAP_THRESHOLD_BYTES, service_environment

    assert service_environment("actuation", {})["MALLOC_MMAP_THRESHOLD_"] == str(MMAP_THRESHOLD_BYTES)
    assert service_environment("leg_tracker", {})["MALLOC_ARENA_MAX"] == "2"
    assert "MALLOC_MMAP_THRESHOLD_" not in service_environment("sim", {})  # steps allocate large arrays: default
    assert "MALLOC_MMAP_THRESHOLD_" not in service_environment("trainer", {})
    assert service_environment("recorder", {"MALLOC_MMAP_THRESHOLD_": "65536"})["MALLOC_MMAP_THRESHOLD_"] == "65536"


def test_check_settings_checks_some_fields_without_building_the_config() -> None:
    check_settings(DemoConfig, {"worlds": "3"})  # coerced, in bounds; the other fields are not needed
    with pytest.raises(ConfigError, match="^worlds: must be"):
        check_settings(DemoConfig, {"worlds": 0})
