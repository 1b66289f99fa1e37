"""Deploy profiles load, and bad ones fail naming the file and the field."""
from __future__ import annotations

from pathlib import Path

import pytest

from adapters.bus import BusConfig, BusConfigError
from adapters.bus.config import bus_config_from_environ
from services.launcher.profile import DEPLOY_DIR, ProfileError, load_profile

pytestmark = pytest.mark.unit


def test_every_shipped_profile_loads() -> None:
    names = [p.stem for p in (DEPLOY_DIR / "profiles").glob("*.toml")]
    assert "local" in names
    for name in names:
        profile = load_profile(name)
        assert profile.services, f"{name} starts no service"


@pytest.mark.parametrize("text, fragment", [
    ('[[service]]\nmodule = "recorder"\nrestart = "sometimes"\n', "restart"),
    ('[[service]]\nmodule = "recorder"\ncolour = 1\n', "colour"),
    ('[[service]]\nmodule = "../x"\n', "module"),
    ('[bus]\nmode = "mesh"\n[[service]]\nmodule = "recorder"\n', "bus.mode"),
    ('[[service]]\nmodule = "recorder"\n[[service]]\nmodule = "recorder"\n', "unique"),
    ('surprise = 1\n', "surprise"),
])
def test_bad_profiles_name_the_field(tmp_path: Path, text: str, fragment: str) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ProfileError, match=fragment):
        load_profile(str(p))


def test_extends_replaces_and_appends(tmp_path: Path) -> None:
    p = tmp_path / "child.toml"
    p.write_text('extends = "local"\n[[service]]\nmodule = "router"\n[service.bus]\nmode = "router"\n')
    prof = load_profile(str(p))
    names = [s.name for s in prof.services]
    assert "recorder" in names and names[-1] == "router"
    assert prof.bus_for(prof.services[-1]).mode == "router"


def test_extends_keeps_the_parents_grants_of_other_services(tmp_path: Path) -> None:
    """Issue 15, point 8: a profile granting its own service kept no grant of secure.toml's recorder, which then
    subscribed to nothing under the ACL."""
    p = tmp_path / "child.toml"
    p.write_text('extends = "secure"\n[security]\nendpoint = "tls/127.0.0.1:7999"\n'
                 '[security.grants.talker]\npublish = ["splc/x/**"]\n')
    grants = load_profile(str(p)).security["grants"]
    assert grants["recorder"] == {"subscribe": ["splc/**"]} and grants["talker"] == {"publish": ["splc/x/**"]}


def test_instanced_profile_renames_every_service_and_its_overrides() -> None:
    """Concurrent runs of one job profile (splc compare --workers) must not share health tokens or status queries."""
    from services.jobs.runner import instanced

    base = load_profile("train")
    spec, overrides = instanced(base, {"trainer": {"steps": 5}, "train-sim": {"robot": "trainc1"}}, "c1")
    assert [s.name for s in spec.services] == [f"{s.name}-c1" for s in base.services]
    assert overrides == {"trainer-c1": {"steps": 5}, "train-sim-c1": {"robot": "trainc1"}}
    assert instanced(base, {"trainer": {}}, "") == (base, {"trainer": {}})


def test_splc_hub_moves_the_embedded_hub_as_a_value(monkeypatch: pytest.MonkeyPatch) -> None:
    """The entry point reads SPLC_HUB once; the profile gets the bus it made, and nothing below reads the environment."""
    bus = bus_config_from_environ({"SPLC_HUB": "tcp/127.0.0.1:7999"})
    assert bus == BusConfig(hub="tcp/127.0.0.1:7999") and bus_config_from_environ({}) == BusConfig()
    assert load_profile("train", bus).bus.hub == "tcp/127.0.0.1:7999"
    monkeypatch.setenv("SPLC_HUB", "tcp/127.0.0.1:7998")  # not looked at below the entry points
    assert load_profile("train").bus.hub == BusConfig().hub and BusConfig().hub == "tcp/127.0.0.1:7447"
    with pytest.raises(BusConfigError, match="SPLC_HUB"):
        bus_config_from_environ({"SPLC_HUB": "not-an-endpoint"})


def test_a_profiles_own_bus_table_wins_over_the_entry_points_bus(tmp_path: Path) -> None:
    p = tmp_path / "own.toml"
    p.write_text('[bus]\nhub = "tcp/127.0.0.1:7997"\n[[service]]\nmodule = "recorder"\n')
    assert load_profile(str(p), BusConfig(hub="tcp/127.0.0.1:7999")).bus.hub == "tcp/127.0.0.1:7997"


def test_up_record_adds_a_recorder_that_starts_first_and_stops_last(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from services.launcher.profile import load_profile, with_recorder

    profile = load_profile("sim-live")
    recorded = with_recorder(profile, tmp_path / "rec")
    first = recorded.services[0]
    assert first.module == "recorder" and first.config == {"keys": ["splc/**"], "out_dir": str(tmp_path / "rec")}
    assert recorded.services[1:] == profile.services
    again = with_recorder(recorded, tmp_path / "other")  # a profile with a recorder of its own keeps it, under its name
    assert [s.name for s in again.services[:2]] == ["record", "recorder"]
