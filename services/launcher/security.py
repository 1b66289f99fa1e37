"""Secured deployments: TLS, a password per service and an ACL, generated for a profile.

A profile's ``[security]`` table names the router endpoint and, per service, the
keys it may publish, subscribe to and query. Before starting anything the
launcher creates (or reuses) the PKI, the password file and one Zenoh config
per process in ``dir``; the router gets the ACL, every other process becomes a
TLS client with its own credentials: a client certificate of the deployment's CA
(mutual TLS: a client with no certificate, or one of another CA, fails the
handshake) and a password. A process with no or wrong credentials cannot open its
session and exits with the bus error code, which the launcher reports; a key
outside a service's grant is delivered to nobody. Every file holding a secret
(keys, the password file, the client configs, which hold a password) is mode 0600.
"""
from __future__ import annotations

import json
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from adapters import zenoh_security as zs
from contracts import keys

LAUNCHER_USER = "launcher"


@dataclass(frozen=True)
class SecuritySpec:
    dir: Path
    router: str
    endpoint: str
    grants: dict[str, dict[str, list[str]]] = field(default_factory=dict)

    @staticmethod
    def from_table(table: dict[str, Any], where: str) -> "SecuritySpec":
        known = {"dir", "router", "endpoint", "grants"}
        for k in table:
            if k not in known:
                raise ValueError(f"{where}.security.{k}: unknown key (known: {', '.join(sorted(known))})")
        endpoint = table.get("endpoint", "tls/127.0.0.1:7448")
        if not str(endpoint).startswith("tls/"):
            raise ValueError(f"{where}.security.endpoint: {endpoint!r} must be a tls/ endpoint")
        grants = table.get("grants", {})
        for name, g in grants.items():
            for cap in g:
                if cap not in ("publish", "subscribe", "query"):
                    raise ValueError(f"{where}.security.grants.{name}.{cap}: use publish, subscribe or query")
        return SecuritySpec(Path(table.get("dir", "runs/secure")), table.get("router", "router"), endpoint, grants)


def _passwords(path: Path, users: list[str]) -> dict[str, str]:
    """Keep existing passwords (so restarts work), create the missing ones."""
    known: dict[str, str] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            if ":" in line:
                user, pw = line.split(":", 1)
                known[user] = pw
    for user in users:
        known.setdefault(user, secrets.token_urlsafe(18))
    return known


def prepare(spec: SecuritySpec, services: list[str]) -> dict[str, dict[str, Any]]:
    """Write PKI, credentials and configs; returns bus overrides per process (and 'launcher')."""
    d = spec.dir
    d.mkdir(parents=True, exist_ok=True, mode=0o700)  # a new directory of secrets is the owner's only
    clients = [s for s in services if s != spec.router] + [LAUNCHER_USER]
    pki = zs.generate_pki(d / "pki", clients=clients)
    passwords = _passwords(d / "credentials.txt", clients)
    cred_file = zs.write_credentials(d / "credentials.txt", {u: passwords[u] for u in clients})
    grants = {
        name: zs.splc_service_grant(name, publish=g.get("publish", ()), subscribe=g.get("subscribe", ()),
                                    query=g.get("query", ()))
        for name, g in spec.grants.items() if name in clients
    }
    for name in clients:
        grants.setdefault(name, zs.splc_service_grant(name))
    # the launcher stops a robot whose path froze (Launcher._end_if_frozen): it may publish on every stop key
    grants[LAUNCHER_USER] = zs.splc_service_grant(LAUNCHER_USER, publish=(keys.STOP_ALL,), subscribe=(keys.EVERYTHING,),
                                                  query=(keys.EVERYTHING,), watch_health=True, serves=False)
    router_cfg = zs.secure_router_config([spec.endpoint], pki, cred_file, zs.acl_config(grants), mtls=True)
    out: dict[str, dict[str, Any]] = {}
    path = d / "router.json5"
    zs.write_private(path, json.dumps(router_cfg, indent=2).encode())  # the ACL: who may do what
    out[spec.router] = {"mode": "router", "config_file": str(path), "connect": [], "listen": [], "require_peers_s": 0.0}
    for name in clients:
        cfg = zs.secure_client_config([spec.endpoint], pki, name, passwords[name], client_cert=pki.client(name),
                                      connect_timeout_ms=10_000)
        path = d / f"{name}.json5"
        zs.write_private(path, json.dumps(cfg, indent=2).encode())
        out[name] = {"mode": "client", "config_file": str(path), "connect": [], "listen": [], "require_peers_s": 10.0}
    return out


def acl_violations(spec: SecuritySpec, service: str, published: list[str]) -> list[str]:
    """Keys ``service`` publishes on that its grant does not cover (the router drops those samples)."""
    import zenoh

    allowed = list(spec.grants.get(service, {}).get("publish", []))
    out = []
    for key in published:
        if key.startswith(keys.service_queries(service)[:-3]) or key.startswith(keys.health(service)):
            continue  # its own queryables and token are always granted
        if not any(zenoh.KeyExpr(a).includes(zenoh.KeyExpr(key)) for a in allowed):
            out.append(key)
    return out


def recorder_keys(wanted: list[str], spec: SecuritySpec) -> list[str]:
    """The key expressions a recorder that wants ``wanted`` declares under the profile's ACL.

    Zenoh's ACL covers a subscriber's declaration only by a rule whose key expression includes the declared one,
    and a publisher the router tells of no subscriber sends nothing: a recorder on ``splc/**`` is heard of by no
    publisher granted ``splc/x/**``, and records nothing. Granting publishers declarations on ``splc/**`` would
    show every publisher every subscriber. So the recorder subscribes to each publish grant its keys include,
    and to each of its keys that a grant includes; ``wanted`` itself when no grant meets it."""
    import zenoh

    out: list[str] = []
    for want in wanted:
        w = zenoh.KeyExpr(want)
        for grant in spec.grants.values():
            for g in grant.get("publish", []):
                ke = zenoh.KeyExpr(g)
                pick = g if w.includes(ke) else want if ke.includes(w) else None
                if pick is not None and pick not in out:
                    out.append(pick)
    return out or list(wanted)
