"""Bus (Zenoh session) configuration shared by every service and CLI command.

The embedded default is peer mode on loopback with multicast scouting off: the
first process to start claims the hub endpoint ``tcp/127.0.0.1:7447``; later ones
listen on an ephemeral loopback port and connect to the hub, and Zenoh's gossip
completes the mesh. Nothing listens on any other address unless configured.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
from collections.abc import Mapping
from typing import Any

from contracts import MAX_BYTES
from contracts.errors import SplcError

DEFAULT_HUB = "tcp/127.0.0.1:7447"
RX_MAX_MESSAGE_BYTES = MAX_BYTES + 64 * 1024
"""Zenoh's reassembly limit per message: the contracts' largest payload plus room for the key and attachment."""


class BusConfigError(SplcError, ValueError):
    """A bus setting is invalid; the message names the setting."""


@dataclasses.dataclass(frozen=True)
class BusConfig:
    mode: str = "peer"
    """Zenoh mode: peer (default, loopback mesh), client (through a router) or router."""
    listen: tuple[str, ...] = ()
    """Endpoints to listen on; empty means the embedded default (claim the hub, else an ephemeral loopback port)."""
    connect: tuple[str, ...] = ()
    """Endpoints to connect to; empty means the hub endpoint in peer mode."""
    hub: str = DEFAULT_HUB
    """Hub endpoint of the embedded loopback mesh (the entry points take ``SPLC_HUB`` when set; two
    independent runs on one machine, e.g. a pipeline and the test suite, never meet when their hubs differ)."""
    multicast: bool = False
    """Multicast scouting; off by default so nothing leaves loopback."""
    config_file: str = ""
    """A Zenoh JSON5 config file; its settings come first, the fields above override endpoints and mode only when set."""
    overrides: tuple[str, ...] = ()
    """Extra Zenoh settings as KEY:JSON5VALUE, applied last."""
    require_peers_s: float = 0.0
    """If > 0, fail when no peer or router is connected after this many seconds (catches bad credentials)."""

    def __post_init__(self) -> None:
        if self.mode not in ("peer", "client", "router"):
            raise BusConfigError(f"bus.mode: {self.mode!r} is not one of peer, client, router")
        for name in ("listen", "connect"):
            for ep in getattr(self, name):
                if "/" not in ep:
                    raise BusConfigError(f"bus.{name}: {ep!r} is not a Zenoh endpoint like tcp/127.0.0.1:7447")
        if "/" not in self.hub:
            raise BusConfigError(f"bus.hub: {self.hub!r} is not a Zenoh endpoint like tcp/127.0.0.1:7447")
        for item in self.overrides:
            if ":" not in item:
                raise BusConfigError(f"bus.overrides: {item!r} must be KEY:VALUE")
        if self.require_peers_s < 0:
            raise BusConfigError("bus.require_peers_s: must be >= 0")
        if self.config_file and not os.path.exists(self.config_file):
            raise BusConfigError(f"bus.config_file: {self.config_file!r} does not exist")

    @property
    def embedded(self) -> bool:
        """True when the embedded loopback mesh applies (peer mode, no explicit endpoints or file)."""
        return self.mode == "peer" and not self.listen and not self.connect and not self.config_file

    def zenoh_settings(self, claim_hub: bool) -> list[tuple[str, str]]:
        """(key, JSON5 value) pairs applied to a Zenoh config, in order."""
        out: list[tuple[str, str]] = [("mode", json.dumps(self.mode))]
        if not self.config_file or self.multicast is False:
            out.append(("scouting/multicast/enabled", json.dumps(self.multicast)))
        listen, connect = list(self.listen), list(self.connect)
        if self.embedded:
            listen = [self.hub] if claim_hub else ["tcp/127.0.0.1:0"]
            connect = [] if claim_hub else [self.hub]
        if listen or not self.config_file:
            out.append(("listen/endpoints", json.dumps(listen)))
        if connect or not self.config_file:
            out.append(("connect/endpoints", json.dumps(connect)))
        # No message of ours is larger than the contracts' limit: Zenoh drops a bigger one while reassembling it,
        # instead of buffering up to its default 1 GiB per message (a 50 MB flood cost a subscriber 755 MB).
        out.append(("transport/link/rx/max_message_size", str(RX_MAX_MESSAGE_BYTES)))
        # Shared memory off: with it on (Zenoh 1.x's default), every new local peer that sent a few messages of
        # 100 KB or more left about 19 MB in each subscriber, never returned (11 peers: +215 MB; off: +3.7 MB).
        # Our payloads are at most 16 MiB and are copied over loopback TCP either way.
        out.append(("transport/shared_memory/enabled", "false"))
        for item in self.overrides:
            key, value = item.split(":", 1)
            out.append((key, value))
        return out

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def free_hub_port(host: str = "127.0.0.1") -> int:
    """A free port for a hub of the embedded mesh, below the kernel's ephemeral range.

    Every other peer of a mesh listens on port 0, so it gets an ephemeral port; a hub port from that range can
    be taken by a peer of another mesh while its own hub is down between jobs, and the next job's peers would
    then join that other mesh. Below the range nothing takes a port by chance."""
    import random
    import socket

    low = 32768
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            low = int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        pass
    rng = random.SystemRandom()
    for _ in range(200):
        port = rng.randrange(max(1024, low - 12000), low)
        with socket.socket() as s:
            try:
                s.bind((host, port))
            except OSError:
                continue
            return port
    raise BusConfigError(f"no free port below {low} on {host} for a hub")


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """The transport flags every program shares (as in the zenoh-python examples)."""
    g = parser.add_argument_group("bus (Zenoh)")
    g.add_argument("--mode", choices=("peer", "client", "router"), help="Zenoh mode (default peer)")
    g.add_argument("-e", "--connect", action="append", metavar="ENDPOINT", help="endpoint to connect to")
    g.add_argument("-l", "--listen", action="append", metavar="ENDPOINT", help="endpoint to listen on")
    g.add_argument("--zenoh-config", metavar="FILE", help="Zenoh JSON5 config file")
    g.add_argument("--cfg", action="append", metavar="KEY:VALUE", help="extra Zenoh setting (JSON5 value)")
    g.add_argument("--hub", metavar="ENDPOINT", help=f"hub of the embedded loopback mesh (default {DEFAULT_HUB})")


def bus_config_from_args(args: argparse.Namespace, base: BusConfig) -> BusConfig:
    """``base`` with the bus flags given on the command line."""
    changes: dict[str, Any] = {}
    if getattr(args, "mode", None):
        changes["mode"] = args.mode
    if getattr(args, "connect", None):
        changes["connect"] = tuple(args.connect)
    if getattr(args, "listen", None):
        changes["listen"] = tuple(args.listen)
    if getattr(args, "zenoh_config", None):
        changes["config_file"] = args.zenoh_config
    if getattr(args, "cfg", None):
        changes["overrides"] = base.overrides + tuple(args.cfg)
    if getattr(args, "hub", None):
        changes["hub"] = args.hub
    return dataclasses.replace(base, **changes)


def bus_config_from_mapping(data: Mapping[str, Any], base: BusConfig) -> BusConfig:
    """``base`` with a ``[bus]`` table's settings (a profile's, a config file's); unknown keys are an error naming the key."""
    known = {f.name for f in dataclasses.fields(BusConfig)}
    for k in data:
        if k not in known:
            raise BusConfigError(f"bus.{k}: unknown setting (known: {', '.join(sorted(known))})")
    fixed = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return dataclasses.replace(base, **fixed)


def bus_config_from_environ(environ: Mapping[str, str]) -> BusConfig:
    """The bus an entry point starts from: the defaults, with ``SPLC_HUB`` moving the embedded hub. Only entry
    points call this (with ``os.environ``); everything below them gets the resulting value."""
    hub = environ.get("SPLC_HUB")
    if not hub:
        return BusConfig()
    try:
        return BusConfig(hub=hub)
    except BusConfigError as exc:
        raise BusConfigError(f"SPLC_HUB: {exc}") from None

