"""Secured deployment over the deployed protocol: TLS router + usrpwd + ACL (test 12).

One Python ``router``-mode session listens on ``tls/127.0.0.1:<free port>`` with the
credentials dictionary and a default-deny ACL; services are ``client`` sessions with
their own username. Denied flows are checked to deliver 0 samples, each time after a
positive control on the same path has arrived, so a 0 is not just "too early".
"""

from __future__ import annotations

import json
import socket
import stat
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import zenoh

from adapters import zenoh_security as zs

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
N = 200
GRACE_S = 0.3

#: The grants rendered into deploy/zenoh/secure-router.json5.
EXAMPLE_GRANTS = {
    "tracker": zs.splc_service_grant(
        "tracker", publish=("splc/tb1/tracks",), subscribe=("splc/tb1/scan",)
    ),
    "policy": zs.splc_service_grant(
        "policy", publish=("splc/tb1/cmd_vel",), subscribe=("splc/tb1/tracks",)
    ),
    "recorder": zs.splc_service_grant(
        "recorder", subscribe=("splc/tb1/**",), query=("splc/svc/**",), watch_health=True
    ),
}

PASSWORDS = {"policy": "pw-policy", "labeller": "pw-labeller", "base": "pw-base"}
GRANTS = {
    "policy": zs.splc_service_grant("policy", publish=("splc/r1/cmd_vel",)),
    "labeller": zs.splc_service_grant("labeller", publish=("splc/r1/labels",)),
    "base": zs.splc_service_grant(
        "base",
        subscribe=("splc/r1/cmd_vel", "splc/r1/labels"),
        query=("splc/svc/**",),
        watch_health=True,
        serves=False,
    ),
}
CMD_VEL, LABELS = "splc/r1/cmd_vel", "splc/r1/labels"


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _open(cfg: dict[str, Any]) -> Any:
    return zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))


def _start_router(cfg_for: Callable[[str], dict[str, Any]]) -> tuple[Any, str]:
    """Open a router on a free TLS port, retrying if the port was taken meanwhile."""
    last: Exception | None = None
    for _ in range(5):
        endpoint = f"tls/127.0.0.1:{_free_port()}"
        try:
            return _open(cfg_for(endpoint)), endpoint
        except zenoh.ZError as exc:
            last = exc
    raise RuntimeError(f"could not start the router: {last}")


def _wait_until(predicate: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


class Inbox:
    """Thread-safe sample collector usable as a zenoh callback."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._items: list[tuple[str, str, bytes]] = []

    def __call__(self, sample: Any) -> None:
        item = (str(sample.key_expr), str(sample.kind), sample.payload.to_bytes())
        with self._lock:
            self._items.append(item)

    def payloads(self, key: str | None = None, tag: bytes = b"") -> list[bytes]:
        with self._lock:
            return [p for k, _, p in self._items if (key is None or k == key) and p.startswith(tag)]

    def kinds(self, key: str) -> list[str]:
        with self._lock:
            return [kind.rsplit(".", 1)[-1] for k, kind, _ in self._items if k == key]


def _msgs(tag: bytes, n: int) -> list[bytes]:
    return [tag + b"%d" % i for i in range(n)]


def _wait_matching(entity: Any, timeout_s: float = 2.0) -> bool:
    return _wait_until(lambda: bool(entity.matching_status.matching), timeout_s)


def _put_all(session: Any, key: str, payloads: list[bytes], matched: bool = False) -> None:
    """Put ``payloads`` through a declared publisher; ``matched``: wait for a subscriber."""
    pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    if matched:
        assert _wait_matching(pub), f"no subscriber matched {key}"
    for payload in payloads:
        pub.put(payload)
    pub.undeclare()


@dataclass(frozen=True)
class Deployment:
    endpoint: str
    pki: zs.Pki
    router: Any

    def client(self, user: str | None, password: str | None = None, **kw: Any) -> dict[str, Any]:
        pw = PASSWORDS.get(user or "") if password is None else password
        return zs.secure_client_config([self.endpoint], self.pki, user, pw, **kw)

    def connect(self, user: str) -> Any:
        return zs.open_checked(self.client(user), timeout_s=2.0)


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> zs.Pki:
    return zs.generate_pki(tmp_path_factory.mktemp("pki"), clients=("policy",))


@pytest.fixture(scope="module")
def deployment(pki: zs.Pki, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Deployment]:
    creds = zs.write_credentials(tmp_path_factory.mktemp("auth") / "credentials.txt", PASSWORDS)
    acl = zs.acl_config(GRANTS)
    router, endpoint = _start_router(lambda ep: zs.secure_router_config([ep], pki, creds, acl))
    yield Deployment(endpoint, pki, router)
    router.close()


@pytest.fixture(scope="module")
def base(deployment: Deployment) -> Iterator[Any]:
    session = deployment.connect("base")
    yield session
    session.close()


@pytest.fixture(scope="module")
def policy(deployment: Deployment) -> Iterator[Any]:
    session = deployment.connect("policy")
    yield session
    session.close()


@pytest.fixture(scope="module")
def labeller(deployment: Deployment) -> Iterator[Any]:
    session = deployment.connect("labeller")
    yield session
    session.close()


@pytest.fixture()
def inbox(base: Any) -> Iterator[Inbox]:
    """The base's subscriptions on both of its allowed keys, for one test."""
    box = Inbox()
    subs = [base.declare_subscriber(key, box) for key in (CMD_VEL, LABELS)]
    yield box
    for sub in subs:
        sub.undeclare()


def _control(policy: Any, inbox: Inbox, tag: bytes) -> None:
    """Positive control: an allowed put on cmd_vel reaches the base."""
    _put_all(policy, CMD_VEL, [tag + b"control"], matched=True)
    assert _wait_until(lambda: inbox.payloads(CMD_VEL, tag + b"control") != [], 3.0)
    time.sleep(GRACE_S)


# --------------------------------------------------------------------------------------
# (a) allowed flows
# --------------------------------------------------------------------------------------


def test_allowed_publisher_reaches_allowed_subscriber(policy: Any, inbox: Inbox) -> None:
    pub = policy.declare_publisher(CMD_VEL, congestion_control=zenoh.CongestionControl.BLOCK)
    # Needs declare_subscriber egress towards the publisher (see ACL_FLOWS).
    assert _wait_matching(pub), "publisher never saw the allowed subscriber"
    sent = _msgs(b"a:", N)
    for payload in sent:
        pub.put(payload)
    pub.delete()
    assert _wait_until(lambda: len(inbox.payloads(CMD_VEL, b"a:")) == N)
    assert inbox.payloads(CMD_VEL, b"a:") == sent
    assert _wait_until(lambda: "DELETE" in inbox.kinds(CMD_VEL), 2.0)
    pub.undeclare()


def test_allowed_queryable_and_liveliness(policy: Any, base: Any) -> None:
    watcher = Inbox()
    # history: a token declared before the router has the subscriber's interest would
    # otherwise be missed (a race CI once lost at 3 s on a loaded machine).
    lsub = base.liveliness().declare_subscriber("splc/health/**", watcher, history=True)
    queryable = policy.declare_queryable(
        "splc/svc/policy/status", lambda q: q.reply(q.key_expr, b"ok")
    )
    token = policy.liveliness().declare_token("splc/health/policy")
    try:
        assert _wait_until(lambda: "PUT" in watcher.kinds("splc/health/policy"), 10.0)
        listed = [str(r.ok.key_expr) for r in base.liveliness().get("splc/health/**", timeout=1.0)
                  if r.ok is not None]
        assert "splc/health/policy" in listed
        querier = base.declare_querier("splc/svc/policy/status", timeout=1.0)
        assert _wait_matching(querier), "querier never saw the allowed queryable"
        replies = [r.ok.payload.to_bytes() for r in querier.get() if r.ok is not None]
        assert replies == [b"ok"]
        querier.undeclare()
        token.undeclare()
        assert _wait_until(lambda: "DELETE" in watcher.kinds("splc/health/policy"), 3.0)
    finally:
        queryable.undeclare()
        lsub.undeclare()


# --------------------------------------------------------------------------------------
# (b, c) wrong password, no credentials, unknown user
# --------------------------------------------------------------------------------------

BAD_CREDENTIALS = {
    "wrong-password": ("policy", "not-the-password"),
    "no-credentials": (None, None),
    "unknown-user": ("mallory", "pw-policy"),
}


@pytest.mark.parametrize("case", sorted(BAD_CREDENTIALS))
def test_bad_credentials_are_loud_and_deliver_nothing(
    case: str, deployment: Deployment, policy: Any, inbox: Inbox
) -> None:
    user, password = BAD_CREDENTIALS[case]
    cfg = deployment.client(user, password)
    # Client mode: zenoh 1.10 refuses to open without a router session ...
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        _open(cfg)
    # ... which open_checked reports as a PermissionError.
    with pytest.raises(zs.ZenohNotConnectedError) as info:
        zs.open_checked(cfg, timeout_s=0.5)
    assert isinstance(info.value, PermissionError)
    # Peer mode: the session opens silently with no router; check_connected is loud.
    rogue = _open(dict(cfg, mode="peer"))
    try:
        with pytest.raises(zs.ZenohNotConnectedError):
            zs.check_connected(rogue, timeout_s=0.3)
        tag = f"{case}:".encode()
        _put_all(rogue, CMD_VEL, _msgs(tag, N))
        _control(policy, inbox, tag)
        assert inbox.payloads(CMD_VEL, tag) == [tag + b"control"]
    finally:
        rogue.close()


# --------------------------------------------------------------------------------------
# (d) authenticated client outside its ACL
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("order", ["deny-then-allow", "allow-then-deny"])
def test_denied_key_delivers_nothing(order: str, labeller: Any, inbox: Inbox) -> None:
    """The labeller may publish labels but not cmd_vel, which the base does read."""
    tag = f"d-{order}:".encode()
    denied = labeller.declare_publisher(CMD_VEL, congestion_control=zenoh.CongestionControl.BLOCK)
    allowed = labeller.declare_publisher(LABELS, congestion_control=zenoh.CongestionControl.BLOCK)
    assert _wait_matching(allowed)
    batches = [(denied, _msgs(tag + b"deny", N)), (allowed, _msgs(tag + b"allow", N))]
    if order == "allow-then-deny":
        batches.reverse()
    for pub, payloads in batches:
        for payload in payloads:
            pub.put(payload)
    allowed.put(tag + b"sentinel")  # same session and priority: arrives after the denied puts
    expected = _msgs(tag + b"allow", N) + [tag + b"sentinel"]
    assert _wait_until(lambda: len(inbox.payloads(LABELS, tag)) == N + 1)
    time.sleep(GRACE_S)
    assert inbox.payloads(LABELS, tag) == expected
    assert inbox.payloads(CMD_VEL, tag) == []
    # The router does not even tell the labeller that cmd_vel has a subscriber.
    assert not denied.matching_status.matching
    denied.undeclare()
    allowed.undeclare()


def test_denied_subscription_token_and_queryable(
    labeller: Any, policy: Any, base: Any, inbox: Inbox
) -> None:
    """Outside its grant the labeller can neither read cmd_vel nor impersonate others."""
    stolen = Inbox()
    spy = labeller.declare_subscriber(CMD_VEL, stolen)
    watcher = Inbox()
    # history: a token declared before the router has the subscriber's interest would
    # otherwise be missed (a race CI once lost at 3 s on a loaded machine).
    lsub = base.liveliness().declare_subscriber("splc/health/**", watcher, history=True)
    own_token = labeller.liveliness().declare_token("splc/health/labeller")
    fake_token = labeller.liveliness().declare_token("splc/health/policy-impostor")
    own_q = labeller.declare_queryable("splc/svc/labeller/status",
                                       lambda q: q.reply(q.key_expr, b"l"))
    fake_q = labeller.declare_queryable("splc/svc/policy/fake",
                                        lambda q: q.reply(q.key_expr, b"x"))
    try:
        tag = b"spy:"
        _put_all(policy, CMD_VEL, _msgs(tag, N), matched=True)
        assert _wait_until(lambda: len(inbox.payloads(CMD_VEL, tag)) == N)
        assert _wait_until(lambda: "PUT" in watcher.kinds("splc/health/labeller"), 10.0)
        own = [r.ok.payload.to_bytes() for r in base.get("splc/svc/labeller/status", timeout=1.0)
               if r.ok is not None]
        assert own == [b"l"]
        time.sleep(GRACE_S)
        assert stolen.payloads() == []
        assert watcher.kinds("splc/health/policy-impostor") == []
        fake = [r for r in base.get("splc/svc/policy/fake", timeout=0.5) if r.ok is not None]
        assert fake == []
    finally:
        for entity in (spy, lsub, own_token, fake_token, own_q, fake_q):
            entity.undeclare()


# --------------------------------------------------------------------------------------
# (e) plain TCP to the TLS port; TLS trust and mutual TLS
# --------------------------------------------------------------------------------------


def test_plain_tcp_to_tls_port_gets_nothing(
    deployment: Deployment, policy: Any, inbox: Inbox
) -> None:
    port = deployment.endpoint.rsplit(":", 1)[1]
    cfg = {
        "mode": "client",
        "connect": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"user": "policy", "password": PASSWORDS["policy"]}}},
    }
    with pytest.raises(zs.ZenohNotConnectedError):
        zs.open_checked(cfg, timeout_s=0.5)
    rogue = _open(dict(cfg, mode="peer"))
    try:
        with pytest.raises(zs.ZenohNotConnectedError):
            zs.check_connected(rogue, timeout_s=0.3)
        tag = b"tcp:"
        _put_all(rogue, CMD_VEL, _msgs(tag, N))
        _control(policy, inbox, tag)
        assert inbox.payloads(CMD_VEL, tag) == [tag + b"control"]
    finally:
        rogue.close()


def test_client_rejects_untrusted_ca_and_wrong_name(
    deployment: Deployment, tmp_path: Path
) -> None:
    foreign = zs.generate_pki(tmp_path / "foreign")
    with pytest.raises(zs.ZenohNotConnectedError):
        zs.open_checked(zs.secure_client_config([deployment.endpoint], foreign, "policy",
                                                PASSWORDS["policy"]), timeout_s=0.5)
    # A router whose certificate does not name 127.0.0.1.
    named = zs.generate_pki(tmp_path / "named", hosts=("localhost",))
    creds = zs.write_credentials(tmp_path / "creds.txt", PASSWORDS)
    router, endpoint = _start_router(
        lambda ep: zs.secure_router_config([ep], named, creds, zs.acl_config(GRANTS)))
    try:
        cfg = zs.secure_client_config([endpoint], named, "policy", PASSWORDS["policy"])
        with pytest.raises(zs.ZenohNotConnectedError):
            zs.open_checked(cfg, timeout_s=0.5)
        cfg["transport"]["link"]["tls"]["verify_name_on_connect"] = False  # control
        zs.open_checked(cfg, timeout_s=2.0).close()
    finally:
        router.close()


def test_mtls_requires_a_client_certificate_from_the_ca(pki: zs.Pki, tmp_path: Path) -> None:
    creds = zs.write_credentials(tmp_path / "creds.txt", PASSWORDS)
    router, endpoint = _start_router(
        lambda ep: zs.secure_router_config([ep], pki, creds, zs.acl_config(GRANTS), mtls=True))
    foreign = zs.generate_pki(tmp_path / "foreign", clients=("policy",))
    try:
        for cert in (None, foreign.client("policy")):
            cfg = zs.secure_client_config([endpoint], pki, "policy", PASSWORDS["policy"],
                                          client_cert=cert)
            with pytest.raises(zs.ZenohNotConnectedError):
                zs.open_checked(cfg, timeout_s=0.5)
        cfg = zs.secure_client_config([endpoint], pki, "policy", PASSWORDS["policy"],
                                      client_cert=pki.client("policy"))
        zs.open_checked(cfg, timeout_s=2.0).close()
    finally:
        router.close()


@pytest.mark.parametrize(("capability", "pair"), [
    ("publish", ("declare_subscriber", "egress")),
    ("query", ("declare_queryable", "egress")),
])
def test_non_obvious_acl_pairs_are_needed(
    capability: str, pair: tuple[str, str], pki: zs.Pki, tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Guard for zenoh upgrades: without these egress declarations a declared
    publisher/querier never matches and delivers nothing (see ACL_FLOWS)."""
    flows = dict(zs.ACL_FLOWS)
    flows[capability] = tuple(p for p in flows[capability] if p != pair)
    monkeypatch.setattr(zs, "ACL_FLOWS", flows)
    creds = zs.write_credentials(tmp_path / "creds.txt", PASSWORDS)
    router, endpoint = _start_router(
        lambda ep: zs.secure_router_config([ep], pki, creds, zs.acl_config(GRANTS)))
    dep = Deployment(endpoint, pki, router)
    sessions = [dep.connect("policy"), dep.connect("base")]
    pol, bas = sessions
    try:
        if capability == "publish":
            box = Inbox()
            bas.declare_subscriber(CMD_VEL, box)
            pub = pol.declare_publisher(CMD_VEL)
            assert not _wait_matching(pub, 0.5)
            for payload in _msgs(b"n:", 10):
                pub.put(payload)
            time.sleep(GRACE_S)
            assert box.payloads() == []
        else:
            pol.declare_queryable("splc/svc/policy/status", lambda q: q.reply(q.key_expr, b"ok"))
            querier = bas.declare_querier("splc/svc/policy/status", timeout=0.5)
            assert not _wait_matching(querier, 0.5)
            assert [r for r in querier.get() if r.ok is not None] == []
    finally:
        for session in sessions:
            session.close()
        router.close()


# --------------------------------------------------------------------------------------
# builders
# --------------------------------------------------------------------------------------


def test_generate_pki_is_idempotent(tmp_path: Path) -> None:
    from cryptography import x509

    first = zs.generate_pki(tmp_path, clients=("tracker",))
    files = [first.ca_cert, first.ca_key, first.router_cert, first.router_key,
             first.client("tracker").cert, first.client("tracker").key]
    before = [p.read_bytes() for p in files]
    assert zs.generate_pki(tmp_path, clients=("tracker",)) == first
    assert [p.read_bytes() for p in files] == before
    for key in (first.ca_key, first.router_key, first.client("tracker").key):
        assert stat.S_IMODE(key.stat().st_mode) == 0o600
    first.router_cert.unlink()
    zs.generate_pki(tmp_path, clients=("tracker",))
    assert first.ca_cert.read_bytes() == before[0]
    cert = x509.load_pem_x509_certificate(first.router_cert.read_bytes())
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["localhost"]
    assert [str(ip) for ip in san.get_values_for_type(x509.IPAddress)] == ["127.0.0.1"]


def test_credentials_and_acl_validation(tmp_path: Path) -> None:
    path = zs.write_credentials(tmp_path / "c.txt", {"a": "p:1", "b": "q"})
    assert path.read_text() == "a:p:1\nb:q\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    for bad in ({"a:b": "p"}, {"a": ""}, {"a": "p\nb:q"}):
        with pytest.raises(ValueError):
            zs.write_credentials(tmp_path / "x.txt", bad)
    with pytest.raises(zs.AclGrantError):
        zs.acl_config({"a": zs.ServiceGrant(publish=("splc//x",))})
    with pytest.raises(zs.AclGrantError):
        zs.ServiceGrant(publish="splc/r1/cmd_vel")  # type: ignore[arg-type]
    acl = zs.acl_config({"a": zs.ServiceGrant(publish=("k/a",)), "nothing": zs.ServiceGrant()})
    assert acl["default_permission"] == "deny" and acl["enabled"] is True
    assert {s["id"] for s in acl["subjects"]} == {"user:a", "user:nothing"}
    assert [p["subjects"] for p in acl["policies"]] == [["user:a"]]
    with pytest.raises(ValueError):
        zs.secure_client_config(["tcp/127.0.0.1:1"], zs.pki_layout(tmp_path), "a", "p")


def test_example_configs_match_builders() -> None:
    pki = zs.pki_layout("/etc/splc/zenoh/pki")
    built = {
        "secure-router.json5": zs.secure_router_config(
            ["tls/0.0.0.0:7447"], pki, "/etc/splc/zenoh/credentials.txt",
            zs.acl_config(EXAMPLE_GRANTS)),
        "secure-client.json5": zs.secure_client_config(
            ["tls/router.splc.lan:7447"], pki, "policy", "<password of policy>"),
    }
    for name, cfg in built.items():
        example = zenoh.Config.from_file(str(REPO / "deploy" / "zenoh" / name))
        expected = zenoh.Config.from_json5(json.dumps(cfg))
        for key in ("mode", "listen", "connect", "scouting", "transport/link/protocols",
                    "transport/link/tls", "transport/auth", "access_control"):
            assert json.loads(example.get_json(key)) == json.loads(expected.get_json(key)), key
