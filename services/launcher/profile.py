"""Deploy profiles: which services run, with which configs, on which bus.

A profile is a TOML file in ``deploy/profiles``::

    description = "..."
    [bus]                      # BusConfig fields handed to every service
    [launcher]                 # LauncherPolicy fields
    [[service]]                # one table per process
    module = "recorder"        # runs python -m services.recorder
    name = "recorder"          # instance name (default: module)
    restart = "on-failure"     # never | on-failure | always
    exit = "ignore"            # what its clean exit means: ignore | stop-all
    [service.config]           # the service's own settings
    [service.bus]              # per-service bus overrides (credentials, mode)

``extends = "other"`` starts from another profile; services with the same
name are replaced, new ones appended.
"""
from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any

from adapters.bus.config import BusConfig, BusConfigError, bus_config_from_mapping
from contracts import keys
from contracts.errors import SplcError


class ProfileError(SplcError, ValueError):
    """A profile is invalid; the message names the file and the field."""


@dataclasses.dataclass(frozen=True)
class LauncherPolicy:
    ready_timeout_s: float = 60.0
    """How long every service has to declare its health token."""
    stop_timeout_s: float = 15.0
    """Grace period after SIGTERM before SIGKILL."""
    max_restarts: int = 3
    """Restarts per service before the launcher gives up and stops everything."""
    restart_backoff_s: float = 0.5
    """Delay before a restart, doubled each time."""


@dataclasses.dataclass(frozen=True)
class ServiceSpec:
    module: str
    name: str
    restart: str = "never"
    exit: str = "ignore"
    config: dict[str, Any] = dataclasses.field(default_factory=dict)
    bus: dict[str, Any] = dataclasses.field(default_factory=dict)
    args: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class Profile:
    name: str
    path: Path
    description: str
    bus: BusConfig
    policy: LauncherPolicy
    services: tuple[ServiceSpec, ...]
    launcher_bus: dict[str, Any] = dataclasses.field(default_factory=dict)
    security: dict[str, Any] = dataclasses.field(default_factory=dict)

    def bus_for(self, spec: ServiceSpec) -> BusConfig:
        return self.bus_with(spec.bus, f"service {spec.name}.bus")

    def bus_with(self, overrides: dict[str, Any], where: str = "launcher_bus") -> BusConfig:
        if not overrides:
            return self.bus
        try:
            return dataclasses.replace(self.bus, **{k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()})
        except (TypeError, BusConfigError) as exc:
            raise ProfileError(f"{self.path}: {where}: {exc}") from None


DEPLOY_DIR = Path(__file__).resolve().parents[2] / "deploy"
"""The repository's deploy folder: profiles by name are ``DEPLOY_DIR/profiles/<name>.toml`` (others by path)."""


def profile_path(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.exists():
        return p
    candidate = DEPLOY_DIR / "profiles" / f"{name_or_path}.toml"
    if not candidate.exists():
        known = sorted(x.stem for x in (DEPLOY_DIR / "profiles").glob("*.toml"))
        raise ProfileError(f"profile {name_or_path!r} not found (known: {', '.join(known)})")
    return candidate


def _raw(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    if path in seen:
        raise ProfileError(f"{path}: extends loops back to itself")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"{path}: {exc}") from None
    parent = data.pop("extends", None)
    if parent is None:
        return data
    base = _raw(profile_path(parent), seen + (path,))
    merged = {**base, **{k: v for k, v in data.items() if k not in ("service", "bus", "launcher", "launcher_bus", "security")}}
    merged["bus"] = {**base.get("bus", {}), **data.get("bus", {})}
    merged["launcher"] = {**base.get("launcher", {}), **data.get("launcher", {})}
    merged["launcher_bus"] = {**base.get("launcher_bus", {}), **data.get("launcher_bus", {})}
    merged["security"] = {**base.get("security", {}), **data.get("security", {})}
    grants = {**base.get("security", {}).get("grants", {}), **data.get("security", {}).get("grants", {})}
    if grants:  # per service: a profile that grants its own service keeps the grants of the one it extends
        merged["security"]["grants"] = grants
    services = {s.get("name", s.get("module")): s for s in base.get("service", [])}
    for s in data.get("service", []):
        services[s.get("name", s.get("module"))] = s
    merged["service"] = list(services.values())
    return merged


def with_recorder(profile: Profile, out_dir: Path, key_expressions: tuple[str, ...] = (keys.EVERYTHING,)) -> Profile:
    """``profile`` plus a recorder of ``key_expressions`` into ``out_dir`` (``splc up PROFILE --record DIR``). It
    comes first: started before the others, so their first messages are recorded, and stopped after them (the
    launcher stops in reverse order), so their last ones are too."""
    taken = {s.name for s in profile.services}
    name = next(n for n in ("recorder", "record", *(f"record{i}" for i in range(2, 100))) if n not in taken)
    spec = ServiceSpec(module="recorder", name=name, restart="on-failure",
                       config={"keys": list(key_expressions), "out_dir": str(out_dir)})
    return dataclasses.replace(profile, services=(spec, *profile.services))


def load_profile(name_or_path: str, bus_config: BusConfig = BusConfig()) -> Profile:
    """The profile; its ``[bus]`` table applies over ``bus_config`` (the entry point's: SPLC_HUB's hub, say)."""
    path = profile_path(name_or_path)
    data = _raw(path)
    allowed = {"description", "bus", "launcher", "launcher_bus", "service", "security"}
    for k in data:
        if k not in allowed:
            raise ProfileError(f"{path}: unknown top-level key {k!r}")
    try:
        bus = bus_config_from_mapping(data.get("bus", {}), bus_config)
    except (BusConfigError, TypeError) as exc:
        raise ProfileError(f"{path}: {exc}") from None
    try:
        policy = LauncherPolicy(**data.get("launcher", {}))
    except TypeError as exc:
        raise ProfileError(f"{path}: launcher: {exc}") from None
    specs = tuple(_spec(path, i, s) for i, s in enumerate(data.get("service", [])))
    names = [s.name for s in specs]
    dupes = {n for n in names if names.count(n) > 1}
    if dupes:
        raise ProfileError(f"{path}: service names must be unique, repeated: {sorted(dupes)}")
    security = dict(data.get("security", {}))
    if security:
        from services.launcher.security import SecuritySpec

        try:
            SecuritySpec.from_table(security, str(path))
        except ValueError as exc:
            raise ProfileError(str(exc)) from None
    profile = Profile(path.stem, path, data.get("description", ""), bus, policy, specs,
                      dict(data.get("launcher_bus", {})), security)
    profile.bus_with(profile.launcher_bus)  # validate now, not at start
    for spec in specs:
        profile.bus_for(spec)
    return profile


def _spec(path: Path, index: int, raw: dict[str, Any]) -> ServiceSpec:
    where = f"{path}: service[{index}]"
    known = {f.name for f in dataclasses.fields(ServiceSpec)}
    for k in raw:
        if k not in known:
            raise ProfileError(f"{where}.{k}: unknown key (known: {', '.join(sorted(known))})")
    module = raw.get("module")
    if not isinstance(module, str) or not module.replace("_", "").isalnum():
        raise ProfileError(f"{where}.module: must name a package under services/, got {module!r}")
    spec = ServiceSpec(
        module=module, name=raw.get("name", module), restart=raw.get("restart", "never"), exit=raw.get("exit", "ignore"),
        config=dict(raw.get("config", {})), bus=dict(raw.get("bus", {})), args=tuple(raw.get("args", ())),
    )
    if spec.restart not in ("never", "on-failure", "always"):
        raise ProfileError(f"{where}.restart: {spec.restart!r} is not one of never, on-failure, always")
    if spec.exit not in ("ignore", "stop-all"):
        raise ProfileError(f"{where}.exit: {spec.exit!r} is not one of ignore, stop-all")
    return spec
