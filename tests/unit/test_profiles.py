"""Deploy profiles load, and bad ones fail naming the file and the field."""
from __future__ import annotations

from pathlib import Path

import pytest

from services.launcher.profile import ProfileError, deploy_dir, load_profile

pytestmark = pytest.mark.unit


def test_every_shipped_profile_loads() -> None:
    names = [p.stem for p in (deploy_dir() / "profiles").glob("*.toml")]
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


def test_instanced_profile_renames_every_service_and_its_overrides() -> None:
    """Concurrent runs of one job profile (splc compare --workers) must not share health tokens or status queries."""
    from services.jobs.runner import instanced

    base = load_profile("train")
    spec, overrides = instanced(base, {"trainer": {"steps": 5}, "train-sim": {"robot": "trainc1"}}, "c1")
    assert [s.name for s in spec.services] == [f"{s.name}-c1" for s in base.services]
    assert overrides == {"trainer-c1": {"steps": 5}, "train-sim-c1": {"robot": "trainc1"}}
    assert instanced(base, {"trainer": {}}, "") == (base, {"trainer": {}})


def test_splc_hub_moves_the_embedded_hub(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SPLC_HUB", "tcp/127.0.0.1:7999")
    assert load_profile("train").bus.hub == "tcp/127.0.0.1:7999"
    monkeypatch.setenv("SPLC_HUB", "not-an-endpoint")
    with pytest.raises(ProfileError, match="SPLC_HUB"):
        load_profile("train")
