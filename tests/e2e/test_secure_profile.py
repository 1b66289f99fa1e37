"""The secured profile end to end: TLS router, per-service credentials, ACL."""
from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from adapters.bus import Bus, BusConfig
from contracts import Blob
from tests.conftest import free_port, wait_for
from tests.e2e.test_launcher import Up

pytestmark = pytest.mark.e2e


def secure_profile(tmp: Path, extra: str) -> Path:
    p = tmp / "sec.toml"
    p.write_text(f'extends = "secure"\n[security]\ndir = "{tmp / "secure"}"\nendpoint = "tls/127.0.0.1:{free_port()}"\n'
                 f'[security.grants.talker]\npublish = ["splc/x/**"]\n{extra}')
    return p


TALKER = '[[service]]\nmodule = "recorder"\nname = "talker"\n[service.config]\nkeys = ["splc/none/**"]\nout_dir = "rec"\n'


def client(tmp: Path, user: str) -> Bus:
    return Bus.open(BusConfig(mode="client", config_file=str(tmp / "secure" / f"{user}.json5"), require_peers_s=10))


def test_denied_key_delivers_nothing_while_the_granted_key_works(tmp_path: Path) -> None:
    up = Up(secure_profile(tmp_path, TALKER), tmp_path)
    up.wait_line("all 3 services healthy")
    watcher, talker, recorder_creds = client(tmp_path, "launcher"), client(tmp_path, "talker"), client(tmp_path, "recorder")
    try:
        got: dict[str, list[int]] = {"ok": [], "bad": []}
        watcher.subscribe(Blob, "splc/x/ok", lambda r: got["ok"].append(r.msg.index))
        watcher.subscribe(Blob, "splc/y/bad", lambda r: got["bad"].append(r.msg.index))
        ok = talker.publisher(Blob, "splc/x/ok")
        bad = recorder_creds.publisher(Blob, "splc/y/bad")  # the recorder may subscribe, not publish
        assert ok.wait_for_subscribers(10)
        assert not bad.wait_for_subscribers(1.0)  # the ACL hides the subscriber from a denied publisher
        for i in range(100):
            bad.publish(Blob(index=i, stamp_ns=0, data=b""))
            ok.publish(Blob(index=i, stamp_ns=0, data=b""))
        wait_for(lambda: len(got["ok"]) == 100, 10, "the granted key")
        time.sleep(0.5)
        assert got["bad"] == []
    finally:
        for b in (watcher, talker, recorder_creds):
            b.close()
        up.proc.send_signal(signal.SIGINT)
        assert up.proc.wait(timeout=60) == 0


@pytest.mark.parametrize("password_override", ['"wrong-password"', '""'])
def test_a_service_with_bad_credentials_is_reported(tmp_path: Path, password_override: str) -> None:
    rogue = TALKER.replace('name = "talker"', 'name = "talker"\n[service.bus]\noverrides = '
                           f"['transport/auth/usrpwd/password:{password_override}']")
    up = Up(secure_profile(tmp_path, rogue), tmp_path)
    assert up.proc.wait(timeout=90) == 1
    assert up.saw("talker exited with 3 before it was ready (could not join the bus (endpoint or credentials))")


def test_the_launcher_names_a_service_publishing_outside_its_grant(tmp_path: Path) -> None:
    sim = ('[[service]]\nmodule = "sim"\nname = "sim"\n[service.config]\nstepping = "realtime"\n'
           '[security.grants.sim]\npublish = ["splc/sim0/odom"]\n')
    up = Up(secure_profile(tmp_path, sim), tmp_path)
    try:
        up.wait_line("all 3 services healthy", 90)
        up.wait_line("ACL: sim publishes on splc/sim0/scan, outside its grant", 20)
        assert not up.saw("ACL: sim publishes on splc/sim0/odom,")  # granted
    finally:
        up.proc.send_signal(signal.SIGINT)
        assert up.proc.wait(timeout=60) == 0


def _without_client_certificate(cfg: dict[str, object]) -> dict[str, object]:
    tls = cfg["transport"]["link"]["tls"]  # type: ignore[index]
    for k in ("enable_mtls", "connect_certificate", "connect_private_key"):
        tls.pop(k, None)
    return cfg


def test_mutual_tls_private_files_and_the_recorder_under_the_acl(tmp_path: Path) -> None:
    """Issue 15, point 8: clients need a certificate of the deployment's CA, secrets are 0600, and the profile's
    recorder (subscribed to splc/**) records what a service is allowed to publish."""
    import json
    import stat

    from adapters import zenoh_security as zs
    from adapters.bus import BusError
    from adapters.recording import iter_contracts

    up = Up(secure_profile(tmp_path, TALKER), tmp_path)
    secure = tmp_path / "secure"
    try:
        up.wait_line("all 3 services healthy")
        secrets = [secure / "credentials.txt", *secure.glob("*.json5"), *(secure / "pki").glob("*.key")]
        assert len(secrets) >= 8
        modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in secrets}
        assert set(modes.values()) == {0o600}, modes

        talker_cfg = json.loads((secure / "talker.json5").read_text())
        assert talker_cfg["transport"]["link"]["tls"]["enable_mtls"] is True
        no_cert = tmp_path / "no-cert.json5"
        no_cert.write_text(json.dumps(_without_client_certificate(json.loads(json.dumps(talker_cfg)))))
        foreign_pki = zs.generate_pki(tmp_path / "foreign", clients=["talker"])
        foreign = json.loads(json.dumps(talker_cfg))
        foreign["transport"]["link"]["tls"]["connect_certificate"] = str(foreign_pki.client("talker").cert)
        foreign["transport"]["link"]["tls"]["connect_private_key"] = str(foreign_pki.client("talker").key)
        foreign_file = tmp_path / "foreign.json5"
        foreign_file.write_text(json.dumps(foreign))
        for bad in (no_cert, foreign_file):  # the right password, the wrong (or no) certificate
            cfg = BusConfig(mode="client", config_file=str(bad), require_peers_s=3,
                            overrides=("connect/timeout_ms:2000",))
            with pytest.raises(BusError):
                Bus.open(cfg).close()

        talker = client(tmp_path, "talker")
        try:
            pub = talker.publisher(Blob, "splc/x/cmd_vel")
            assert pub.wait_for_subscribers(10)  # the recorder on splc/** is visible to a granted publisher
            for i in range(400):
                pub.publish(Blob(index=i, stamp_ns=time.time_ns(), data=b"v"))
            time.sleep(1.0)
        finally:
            talker.close()
    finally:
        up.proc.send_signal(signal.SIGINT)
        assert up.proc.wait(timeout=60) == 0
    recorded = [m.index for r, m in iter_contracts(sorted((tmp_path / "runs" / "recordings").glob("*.mcap")), Blob)
                if r.key == "splc/x/cmd_vel"]
    assert recorded == list(range(400))
