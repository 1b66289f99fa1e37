"""Secured Zenoh deployment: PKI, credentials, access control and session configs.

Topology: one Zenoh *router* listens on TLS only, holds the user/password dictionary and
the access-control list (ACL); every service is a *client* that connects to it over TLS
with its own username/password. The ACL denies by default and allows each username only
the key expressions listed in its :class:`ServiceGrant`.

Every config built here is a plain JSON-able ``dict``; the bus adapter turns it into a
session with ``zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))``.

Facts checked against eclipse-zenoh 1.10.2 (Python) and relied on below:

* A wrong or missing password (or an untrusted certificate) is never reported as such.
  In *client* mode ``zenoh.open`` raises a generic ``ZError("Unable to connect to any
  of [...]")``; in *peer* mode it succeeds with no router at all. :func:`open_checked`
  and :func:`check_connected` turn both into a loud :class:`ZenohNotConnectedError`
  (a :class:`PermissionError`).
* ACL rules are evaluated by the router on every hop: a ``put`` is checked on *ingress*
  against the publisher's username and on *egress* against each subscriber's username.
  :func:`acl_config` grants exactly the (message, flow) pairs listed in
  :data:`ACL_FLOWS`, found necessary by experiment (see that constant).
* An ACL rule covers a message only if the rule's key expression *includes* the
  message's key expression: a subscriber on ``splc/**`` is not covered by a rule on
  ``splc/r1/**``.
"""

from __future__ import annotations

from contracts import keys
from contracts.errors import SplcError
import datetime as _dt
import ipaddress
import json
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal, Protocol

JsonDict = dict[str, Any]
Flow = Literal["ingress", "egress"]

__all__ = [
    "ACL_FLOWS",
    "AclGrantError",
    "ClientCert",
    "Pki",
    "ServiceGrant",
    "ZenohNotConnectedError",
    "acl_config",
    "check_connected",
    "generate_pki",
    "open_checked",
    "pki_layout",
    "secure_client_config",
    "secure_router_config",
    "splc_service_grant",
    "write_credentials",
    "write_private",
]

# --------------------------------------------------------------------------------------
# PKI
# --------------------------------------------------------------------------------------

_CA_CERT: Final = "ca.pem"
_CA_KEY: Final = "ca.key"
_ROUTER_CERT: Final = "router.pem"
_ROUTER_KEY: Final = "router.key"


@dataclass(frozen=True)
class ClientCert:
    """A client certificate (for mutual TLS); its common name is ``name``."""

    name: str
    cert: Path
    key: Path


@dataclass(frozen=True)
class Pki:
    """Paths of the PEM files of a deployment's private PKI."""

    directory: Path
    ca_cert: Path
    ca_key: Path
    router_cert: Path
    router_key: Path
    clients: tuple[ClientCert, ...] = ()

    def client(self, name: str) -> ClientCert:
        """Return the client certificate whose common name is ``name``."""
        for cert in self.clients:
            if cert.name == name:
                return cert
        raise KeyError(f"no client certificate named {name!r} in {self.directory}")


def pki_layout(directory: str | os.PathLike[str], clients: Sequence[str] = ()) -> Pki:
    """The :class:`Pki` paths :func:`generate_pki` uses under ``directory`` (no I/O).

    ``ca.pem``/``ca.key``, ``router.pem``/``router.key`` and, per client name,
    ``client-<name>.pem``/``client-<name>.key``. Use it to build configs for a PKI
    provisioned elsewhere.
    """
    root = Path(directory)
    return Pki(
        directory=root,
        ca_cert=root / _CA_CERT,
        ca_key=root / _CA_KEY,
        router_cert=root / _ROUTER_CERT,
        router_key=root / _ROUTER_KEY,
        clients=tuple(
            ClientCert(name, root / f"client-{name}.pem", root / f"client-{name}.key")
            for name in clients
        ),
    )


def generate_pki(
    directory: str | os.PathLike[str],
    hosts: Sequence[str] = ("localhost", "127.0.0.1"),
    clients: Sequence[str] = (),
    valid_days: int = 825,
) -> Pki:
    """Create (or reuse) a self-signed CA, a router certificate and client certificates.

    The router certificate (common name ``splc-router``) carries a subjectAltName for
    every entry of ``hosts`` (DNS names and IP addresses), so that
    ``verify_name_on_connect`` succeeds for ``tls/<host>:<port>`` endpoints. Client
    certificates (common name = client name) are only needed for mutual TLS. File names
    are those of :func:`pki_layout`; keys are EC P-256, PKCS#8, mode 0600.

    Idempotent: existing files are reused (their SANs are not re-checked). A leaf whose
    files are missing, or whose CA had to be regenerated, is (re)issued. Requires the
    ``cryptography`` package.
    """
    if not hosts:
        raise ValueError("generate_pki needs at least one host for the router certificate")
    for name in clients:
        if not name or "/" in name or name.startswith("."):
            raise ValueError(f"invalid client certificate name {name!r}")
    pki = pki_layout(directory, clients)
    pki.directory.mkdir(parents=True, exist_ok=True)
    fresh_ca = not (pki.ca_cert.is_file() and pki.ca_key.is_file())
    if fresh_ca:
        _write_ca(pki.ca_cert, pki.ca_key, valid_days)
    _ensure_leaf(pki, pki.router_cert, pki.router_key, "splc-router", hosts, True,
                 valid_days, force=fresh_ca)
    for client in pki.clients:
        _ensure_leaf(pki, client.cert, client.key, client.name, (), False, valid_days,
                     force=fresh_ca)
    return pki


def _new_key() -> Any:
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _write_pem_key(path: Path, key: Any) -> None:
    from cryptography.hazmat.primitives import serialization

    data = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    write_private(path, data)


def write_private(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` readable by the owner only (keys, passwords, configs holding a password).

    The file is created mode 0600, so the secret is never readable by others, not even between the write and a
    chmod; an existing file is narrowed to 0600 too."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as handle:
        handle.write(data)
    os.chmod(path, 0o600)


def _validity(valid_days: int) -> tuple[_dt.datetime, _dt.datetime]:
    now = _dt.datetime.now(_dt.timezone.utc)
    return now - _dt.timedelta(hours=1), now + _dt.timedelta(days=valid_days)


def _write_ca(cert_path: Path, key_path: Path, valid_days: int) -> None:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.x509.oid import NameOID

    key = _new_key()
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "splc-zenoh-ca")])
    start, end = _validity(valid_days * 4)
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_key_usage(ca=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), False)
        .sign(key, hashes.SHA256())
    )
    _write_pem_key(key_path, key)
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def _key_usage(ca: bool) -> Any:
    from cryptography import x509

    return x509.KeyUsage(
        digital_signature=True,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=not ca,
        key_cert_sign=ca,
        crl_sign=ca,
        encipher_only=False,
        decipher_only=False,
    )


def _san(hosts: Iterable[str]) -> Any:
    from cryptography import x509

    names: list[x509.GeneralName] = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return x509.SubjectAlternativeName(names)


def _ensure_leaf(
    pki: Pki,
    cert_path: Path,
    key_path: Path,
    common_name: str,
    hosts: Sequence[str],
    server: bool,
    valid_days: int,
    force: bool,
) -> None:
    """Issue a leaf certificate signed by the CA unless a usable one already exists."""
    if not force and cert_path.is_file() and key_path.is_file():
        return
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    ca_cert = x509.load_pem_x509_certificate(pki.ca_cert.read_bytes())
    ca_key = serialization.load_pem_private_key(pki.ca_key.read_bytes(), password=None)
    key = _new_key()
    start, end = _validity(valid_days)
    usage = [ExtendedKeyUsageOID.SERVER_AUTH] if server else [ExtendedKeyUsageOID.CLIENT_AUTH]
    builder = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_key_usage(ca=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage(usage), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_cert.public_key()),  # type: ignore[arg-type]
            critical=False,
        )
    )
    if hosts:
        builder = builder.add_extension(_san(hosts), critical=False)
    cert = builder.sign(ca_key, hashes.SHA256())  # type: ignore[arg-type]
    _write_pem_key(key_path, key)
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))


# --------------------------------------------------------------------------------------
# Credentials
# --------------------------------------------------------------------------------------


def write_credentials(path: str | os.PathLike[str], users: Mapping[str, str]) -> Path:
    """Write the router's usrpwd dictionary file (one ``user:password`` line per user).

    Zenoh splits each line at the first ``:``, so a username may not contain ``:``;
    neither field may be empty or contain a line break. The file is written mode 0600.
    """
    lines = []
    for user, password in users.items():
        if not user or not password:
            raise ValueError("usernames and passwords must be non-empty")
        if ":" in user or any(c in user + password for c in "\r\n"):
            raise ValueError(f"invalid character in credentials of user {user!r}")
        lines.append(f"{user}:{password}\n")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    write_private(target, "".join(lines).encode())
    return target


# --------------------------------------------------------------------------------------
# Access control
# --------------------------------------------------------------------------------------


class AclGrantError(SplcError, ValueError):
    """A grant that cannot be expressed as a valid Zenoh ACL."""


@dataclass(frozen=True)
class ServiceGrant:
    """What one username may do; each field is a tuple of key expressions.

    ``publish``: put/delete. ``subscribe``: receive samples. ``tokens``: declare
    liveliness tokens. ``watch``: liveliness subscribers and liveliness queries.
    ``serve``: declare queryables and send replies. ``query``: ``get`` and receive
    replies. A key expression grants a message only if it *includes* the message's key.
    """

    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    tokens: tuple[str, ...] = ()
    watch: tuple[str, ...] = ()
    serve: tuple[str, ...] = ()
    query: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("publish", "subscribe", "tokens", "watch", "serve", "query"):
            value = getattr(self, name)
            if isinstance(value, str) or not isinstance(value, tuple):
                raise AclGrantError(f"ServiceGrant.{name} must be a tuple of key expressions")


#: The (message, flow) pairs granted on the router for each :class:`ServiceGrant`
#: capability. ``ingress`` = from that client into the router, ``egress`` = from the
#: router to that client. Found by ablation on zenoh 1.10.2 (TLS router + 2 clients; all
#: 18 pairs allowed for both users, then each pair removed in turn; declared and
#: undeclared publishers/queriers; exact-key and ``x/**`` rules). Every pair below broke
#: some flow in at least one run, and exactly these pairs were enough for all flows:
#:
#: * publish: ``put``/``delete`` ingress, and ``declare_subscriber`` egress: without the
#:   router telling the publisher about the subscriber, ``Publisher.put`` (and, once a
#:   publisher is declared on the key, ``Session.put``) sends nothing and
#:   ``matching_status`` stays False.
#: * subscribe: ``declare_subscriber`` ingress, ``put``/``delete`` egress.
#: * tokens: ``liveliness_token`` ingress.
#: * watch: ``declare_liveliness_subscriber`` ingress + ``liveliness_token`` egress (PUT,
#:   DELETE, ``history=True``); ``liveliness_query`` ingress for ``liveliness().get()``,
#:   whose replies travel as ``liveliness_token`` egress.
#: * serve: ``declare_queryable`` ingress, ``query`` egress, ``reply`` ingress.
#: * query: ``query`` ingress, ``reply`` egress, and ``declare_queryable`` egress: without
#:   it a ``Querier`` never matches and gets no reply, and neither does ``Session.get`` on
#:   that key once a querier is declared there (a plain ``get`` alone still worked).
#:
#: Pairs not listed (e.g. ``put`` egress towards the publisher) never changed anything.
ACL_FLOWS: Final[Mapping[str, tuple[tuple[str, Flow], ...]]] = {
    "publish": (("put", "ingress"), ("delete", "ingress"), ("declare_subscriber", "egress")),
    "subscribe": (("declare_subscriber", "ingress"), ("put", "egress"), ("delete", "egress")),
    "tokens": (("liveliness_token", "ingress"),),
    "watch": (
        ("declare_liveliness_subscriber", "ingress"),
        ("liveliness_token", "egress"),
        ("liveliness_query", "ingress"),
    ),
    "serve": (("declare_queryable", "ingress"), ("query", "egress"), ("reply", "ingress")),
    "query": (("query", "ingress"), ("reply", "egress"), ("declare_queryable", "egress")),
}


def splc_service_grant(
    service: str,
    publish: Sequence[str] = (),
    subscribe: Sequence[str] = (),
    query: Sequence[str] = (),
    watch_health: bool = False,
    serves: bool = True,
) -> ServiceGrant:
    """Build the usual SPLC grant for ``service``.

    Adds the service's own liveliness token ``splc/health/<service>`` and (if
    ``serves``) its queryables ``splc/svc/<service>/**`` to the explicit ``publish``
    (e.g. ``splc/<robot>/<stream>``), ``subscribe`` and ``query`` key expressions.
    ``watch_health`` lets it watch ``splc/health/**``.
    """
    return ServiceGrant(
        publish=tuple(publish),
        subscribe=tuple(subscribe),
        tokens=(keys.health(service),),
        watch=(keys.HEALTH_ALL,) if watch_health else (),
        serve=(keys.service_queries(service),) if serves else (),
        query=tuple(query),
    )


def acl_config(grants: Mapping[str, ServiceGrant]) -> JsonDict:
    """Return the router's ``access_control`` section for ``{username: grant}``.

    Default deny; one subject per username; per username and capability one allow rule
    holding the (message, flow) pairs of :data:`ACL_FLOWS`. Usernames and key
    expressions are validated (a bad key expression would otherwise only fail at
    ``zenoh.open``).
    """
    rules: list[JsonDict] = []
    subjects: list[JsonDict] = []
    policies: list[JsonDict] = []
    for user, grant in grants.items():
        if not user or ":" in user:
            raise AclGrantError(f"invalid username {user!r}")
        subject_id = f"user:{user}"
        subjects.append({"id": subject_id, "usernames": [user]})
        user_rules: list[JsonDict] = []
        for capability, pairs in ACL_FLOWS.items():
            keys = _checked_keys(user, capability, getattr(grant, capability))
            if keys:
                user_rules.extend(_rules_for(f"{user}:{capability}", pairs, keys))
        if user_rules:
            rules.extend(user_rules)
            policies.append({
                "id": f"policy:{user}",
                "rules": [rule["id"] for rule in user_rules],
                "subjects": [subject_id],
            })
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _rules_for(
    prefix: str, pairs: Sequence[tuple[str, Flow]], keys: list[str]
) -> list[JsonDict]:
    """One allow rule per flow (a rule's messages apply to all of its flows)."""
    by_flow: dict[Flow, list[str]] = {}
    for message, flow in pairs:
        by_flow.setdefault(flow, []).append(message)
    return [
        {
            "id": f"{prefix}/{flow}",
            "permission": "allow",
            "flows": [flow],
            "messages": messages,
            "key_exprs": list(keys),
        }
        for flow, messages in by_flow.items()
    ]


def _checked_keys(user: str, capability: str, keys: Iterable[str]) -> list[str]:
    import zenoh

    checked = []
    for key in keys:
        try:
            zenoh.KeyExpr(key)
        except zenoh.ZError as exc:
            raise AclGrantError(
                f"{user}.{capability}: invalid key expression {key!r}: {exc}"
            ) from exc
        if key not in checked:
            checked.append(key)
    return checked


# --------------------------------------------------------------------------------------
# Session configs
# --------------------------------------------------------------------------------------


def _no_scouting() -> JsonDict:
    return {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def secure_router_config(
    listen_endpoints: Sequence[str],
    pki: Pki,
    credentials_file: str | os.PathLike[str],
    acl: Mapping[str, Any],
    mtls: bool = False,
) -> JsonDict:
    """Config of the router: TLS-only listener, usrpwd dictionary, ACL.

    ``listen_endpoints`` must all be ``tls/...``; ``transport/link/protocols`` is set to
    ``["tls"]`` so no other link type is accepted. ``acl`` is the result of
    :func:`acl_config`. ``mtls=True`` additionally requires a client certificate signed
    by the CA.
    """
    _require_tls(listen_endpoints)
    return {
        "mode": "router",
        "listen": {"endpoints": list(listen_endpoints)},
        "connect": {"endpoints": []},
        "scouting": _no_scouting(),
        "transport": {
            "link": {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": str(pki.ca_cert),
                    "listen_certificate": str(pki.router_cert),
                    "listen_private_key": str(pki.router_key),
                    "enable_mtls": mtls,
                },
            },
            "auth": {"usrpwd": {"dictionary_file": str(credentials_file)}},
        },
        "access_control": dict(acl),
    }


def secure_client_config(
    connect_endpoints: Sequence[str],
    pki: Pki,
    user: str | None,
    password: str | None,
    client_cert: ClientCert | None = None,
    connect_timeout_ms: int | None = None,
) -> JsonDict:
    """Config of a service: client mode, TLS to the router, verifying its name.

    ``user``/``password`` may be ``None`` only to build negative tests (a client with no
    credentials). ``client_cert`` is needed when the router runs with mTLS.

    In client mode zenoh 1.10 makes ``zenoh.open`` raise ``ZError("Unable to connect to
    any of [...]")`` when no session with the router can be established (router down,
    wrong password, missing credentials, untrusted certificate). By default it tries
    once; ``connect_timeout_ms`` makes it retry (every 0.1-1 s) for that long, e.g. so a
    service may start before its router. Once connected, a client reconnects by itself
    after a router restart.
    """
    _require_tls(connect_endpoints)
    tls: JsonDict = {"root_ca_certificate": str(pki.ca_cert), "verify_name_on_connect": True}
    if client_cert is not None:
        tls["enable_mtls"] = True  # zenoh only sends its certificate when this is set
        tls["connect_certificate"] = str(client_cert.cert)
        tls["connect_private_key"] = str(client_cert.key)
    connect: JsonDict = {"endpoints": list(connect_endpoints)}
    if connect_timeout_ms is not None:
        connect["timeout_ms"] = connect_timeout_ms
        connect["retry"] = {"period_init_ms": 100, "period_max_ms": 1000,
                            "period_increase_factor": 2}
    cfg: JsonDict = {
        "mode": "client",
        "connect": connect,
        "listen": {"endpoints": []},
        "scouting": _no_scouting(),
        "transport": {"link": {"protocols": ["tls"], "tls": tls}},
    }
    if user is not None or password is not None:
        cfg["transport"]["auth"] = {"usrpwd": {"user": user, "password": password}}
    return cfg


def _require_tls(endpoints: Sequence[str]) -> None:
    if not endpoints:
        raise ValueError("at least one endpoint is required")
    plain = [e for e in endpoints if not e.startswith("tls/")]
    if plain:
        raise ValueError(f"secured deployment accepts only tls/ endpoints, got {plain}")


# --------------------------------------------------------------------------------------
# Connectivity check
# --------------------------------------------------------------------------------------

_CONNECT_FAILURE: Final = "Unable to connect"


class ZenohNotConnectedError(SplcError, PermissionError):
    """The session reached no router or peer: bad credentials, certificate or endpoint."""


class _SessionInfo(Protocol):
    def routers_zid(self) -> Any: ...

    def peers_zid(self) -> Any: ...


class _Session(Protocol):
    @property
    def info(self) -> _SessionInfo: ...


def check_connected(session: _Session, timeout_s: float = 2.0, poll_s: float = 0.02) -> None:
    """Return once ``session`` sees a router or peer; raise if none within ``timeout_s``.

    A *peer*-mode session opens even when the router rejects its credentials or
    certificate (it just has no router), and any session loses its router when the
    router goes away: call this after ``zenoh.open`` (see :func:`open_checked`) to fail
    loudly instead of publishing into the void.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        info = session.info
        if list(info.routers_zid()) or list(info.peers_zid()):
            return
        if time.monotonic() >= deadline:
            raise ZenohNotConnectedError(
                f"zenoh session reached no router or peer within {timeout_s:.1f} s: "
                "check the username/password, the TLS CA/certificates and the endpoints"
            )
        time.sleep(poll_s)


def open_checked(config: Mapping[str, Any], timeout_s: float = 2.0) -> Any:
    """Open a session from a JSON-able ``config`` and :func:`check_connected` it.

    Raises :class:`ZenohNotConnectedError` both when ``zenoh.open`` itself fails to reach
    any endpoint (client mode) and when the session opens with no router or peer (peer
    mode); the session is closed before raising. Other ``zenoh.ZError`` (invalid config,
    port in use, invalid ACL) propagate unchanged.
    """
    import zenoh

    try:
        session = zenoh.open(zenoh.Config.from_json5(json.dumps(config)))
    except zenoh.ZError as exc:
        if _CONNECT_FAILURE in str(exc):
            raise ZenohNotConnectedError(
                f"zenoh could not connect ({exc}): check the username/password, the TLS "
                "CA/certificates and the endpoints"
            ) from exc
        raise
    try:
        check_connected(session, timeout_s)
    except ZenohNotConnectedError:
        session.close()
        raise
    return session
