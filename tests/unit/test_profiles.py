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
